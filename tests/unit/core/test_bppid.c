#include "core_test.h"
#include "bppid.h"
#include "pid.h"
#include <string.h>
#include <stdlib.h>
#include <stdio.h>

#define Q16(x) ((int32_t)llround((x) * 65536.0))
static const int32_t SC[3] = { 450 * 65536, 75 * 65536, 15 * 65536 };

static void init(sd_bppid_t *b, uint32_t seed)
{
    sd_bppid_init(b, SC, 6554, 19661, seed, 1000, 20000);
}

static void test_seeded_init_deterministic_and_small(void)
{
    sd_bppid_t a, b, c;
    init(&a, 7);
    init(&b, 7);
    init(&c, 8);
    TEST_ASSERT_EQUAL_MEMORY(a.w2_q24, b.w2_q24, sizeof a.w2_q24);
    TEST_ASSERT_EQUAL_MEMORY(a.w3_q24, b.w3_q24, sizeof a.w3_q24);
    TEST_ASSERT_TRUE(memcmp(a.w2_q24, c.w2_q24, sizeof a.w2_q24) != 0);
    for (int i = 0; i < SD_BP_NHID; i++) {
        for (int j = 0; j < SD_BP_NIN; j++) TEST_ASSERT_TRUE(abs(a.w2_q24[i][j]) <= (1 << 23));
        for (int l = 0; l < SD_BP_NOUT; l++) TEST_ASSERT_TRUE(abs(a.w3_q24[l][i]) <= (1 << 21));
    }
    sd_bppid_t z;
    init(&z, 0);                                         /* seed 0 must not give all-zero weights */
    int nz = 0;
    for (int i = 0; i < SD_BP_NHID; i++) nz += z.w2_q24[i][0] != 0;
    TEST_ASSERT_TRUE(nz > 0);
}

static void test_initial_gains_near_pid(void)
{
    sd_bppid_t b;
    init(&b, 1);
    sd_bppid_step(&b, 0, 0, Q16(150));
    /* g(net3) in [0.39, 0.61] for small output weights: gains within 25 % of the PID's */
    TEST_ASSERT_INT_WITHIN(Q16(225 * 0.25), Q16(225), b.k_q16[0]);
    TEST_ASSERT_INT_WITHIN(Q16(37.5 * 0.25), Q16(37.5), b.k_q16[1]);
    TEST_ASSERT_INT_WITHIN(Q16(7.5 * 0.25), Q16(7.5), b.k_q16[2]);
}

static void test_zero_error_no_learning(void)
{
    sd_bppid_t b;
    init(&b, 3);
    int32_t w0[SD_BP_NOUT][SD_BP_NHID];
    memcpy(w0, b.w3_q24, sizeof w0);
    for (int k = 0; k < 1000; k++) TEST_ASSERT_EQUAL_INT32(0, sd_bppid_step(&b, Q16(2), Q16(2), Q16(150)));
    TEST_ASSERT_EQUAL_MEMORY(w0, b.w3_q24, sizeof w0);
}

static void test_incremental_pid_form(void)
{
    sd_bppid_t b;
    init(&b, 1);
    b.learn = 0;
    /* first step from e_{k-1} = 0: u = Kp e + Ki T e + Kd (1 - beta) e / T */
    int32_t u1 = sd_bppid_step(&b, Q16(0.1), 0, Q16(150));
    double kp = b.k_q16[0] / 65536.0, ki = b.k_q16[1] / 65536.0, kd = b.k_q16[2] / 65536.0;
    TEST_ASSERT_INT_WITHIN(Q16(0.01), Q16(kp * 0.1 + ki * 0.001 * 0.1 + kd * 0.1 / 0.001 / 21.0), u1);
    /* constant e: only Ki T e plus the decaying filtered-derivative change */
    double d1 = 0.1 / 0.001 / 21.0, d2 = d1 * 20.0 / 21.0;
    int32_t u2 = sd_bppid_step(&b, Q16(0.1), 0, Q16(150));
    TEST_ASSERT_INT_WITHIN(Q16(0.01), u1 + Q16(ki * 0.001 * 0.1 + kd * (d2 - d1)), u2);
    /* restart from a handover (u, e, d kept): continues as if uninterrupted, no Kp e bump */
    sd_bppid_restart(&b, u2, Q16(0.1), b.d_q16);
    int32_t u3 = sd_bppid_step(&b, Q16(0.1), 0, Q16(150));
    double d3 = d2 * 20.0 / 21.0;
    TEST_ASSERT_INT_WITHIN(Q16(0.01), u2 + Q16(ki * 0.001 * 0.1 + kd * (d3 - d2)), u3);
}

static void test_frozen_network_equals_positional_pid(void)
{
    /* w3 = 0 -> g = 0.5 -> K = scale/2 = the PID's gains; without learning and
     * below the output clamp the incremental form must reproduce the positional
     * PID from the first step on (a dropped first error would leave a permanent
     * Kp e offset; a truncated T e term a drifting one) */
    sd_bppid_t b;
    sd_pid_t p;
    init(&b, 9);
    b.learn = 0;
    memset(b.w3_q24, 0, sizeof b.w3_q24);
    sd_pid_init(&p, 225 * 65536, (int32_t)(37.5 * 65536), (int32_t)(7.5 * 65536), 1000, 20000);
    uint32_t st = 77;
    int32_t y = 0, worst = 0;
    for (int k = 0; k < 5000; k++) {
        int32_t r = (int32_t)(sin(k * 0.002) * 20 * 65536);
        st ^= st << 13; st ^= st >> 17; st ^= st << 5;
        y = r - (int32_t)(st % 1311) + 655 + (k < 10 ? 3000 : 0);   /* stays unsaturated */
        int32_t ub = sd_bppid_step(&b, r, y, Q16(150));
        int32_t up = sd_pid_step(&p, r - y, Q16(150));
        if (abs(ub - up) > worst) worst = abs(ub - up);
    }
    TEST_ASSERT_TRUE(worst <= Q16(0.002));
}

static void test_output_clamp_and_weights_bounded(void)
{
    sd_bppid_t b;
    init(&b, 5);
    uint32_t st = 12345;
    for (int k = 0; k < 20000; k++) {
        int32_t r = (int32_t)(sd_xorshift32(&st) % (200u << 16)) - (100 << 16);
        int32_t y = (int32_t)(sd_xorshift32(&st) % (200u << 16)) - (100 << 16);
        int32_t u = sd_bppid_step(&b, r, y, Q16(150));
        TEST_ASSERT_TRUE(u <= Q16(150) && u >= -Q16(150));
        for (int l = 0; l < 3; l++) TEST_ASSERT_TRUE(b.k_q16[l] >= 0 && b.k_q16[l] <= SC[l]);
    }
    for (int i = 0; i < SD_BP_NHID; i++)
        for (int j = 0; j < SD_BP_NIN; j++) TEST_ASSERT_TRUE(abs(b.w2_q24[i][j]) <= 64 << 24);
    /* extremes: no overflow (UBSan) */
    sd_bppid_step(&b, INT32_MAX, INT32_MIN, INT32_MAX);
    sd_bppid_step(&b, INT32_MIN, INT32_MAX, INT32_MAX);
    sd_bppid_step(&b, 0, 0, 0);
}

static void test_learning_moves_gains(void)
{
    sd_bppid_t b;
    init(&b, 1);
    int32_t k0 = 0;
    double y = 0, w = 2 * PI_D * 0.2;
    for (int k = 0; k < 5000; k++) {
        double r = 50.0 * sin(w * k * 1e-3);
        int32_t u = sd_bppid_step(&b, Q16(r), Q16(y), Q16(150));
        y += u / 65536.0 * 1e-3 * 0.9;                   /* integrating plant, gain error */
        if (k == 0) k0 = b.k_q16[0];
    }
    TEST_ASSERT_TRUE(abs(b.k_q16[0] - k0) > Q16(0.5));
    sd_bppid_reset(&b);                                  /* back to the seeded weights */
    sd_bppid_t c;
    init(&c, 1);
    TEST_ASSERT_EQUAL_MEMORY(c.w2_q24, b.w2_q24, sizeof c.w2_q24);
}

static void test_xorshift_known_sequence(void)
{
    uint32_t s = 1;
    TEST_ASSERT_EQUAL_HEX32(270369u, sd_xorshift32(&s));
    TEST_ASSERT_EQUAL_HEX32(67634689u, sd_xorshift32(&s));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_seeded_init_deterministic_and_small);
    RUN_TEST(test_initial_gains_near_pid);
    RUN_TEST(test_zero_error_no_learning);
    RUN_TEST(test_incremental_pid_form);
    RUN_TEST(test_frozen_network_equals_positional_pid);
    RUN_TEST(test_output_clamp_and_weights_bounded);
    RUN_TEST(test_learning_moves_gains);
    RUN_TEST(test_xorshift_known_sequence);
    return UNITY_END();
}
