#include "core_test.h"
#include "pi.h"
#include "fixmath.h"

static void test_proportional_and_integral(void)
{
    sd_pi_t pi;
    sd_pi_init(&pi, 2 * 65536, 1000 * 65536, 100);     /* kp 2, ki 1000/s, T 100 us -> ki T = 0.1 */
    int32_t u = sd_pi_step(&pi, 100, -100000, 100000);
    TEST_ASSERT_EQUAL_INT32(210, u);                     /* 2*100 + 0.1*100 */
    u = sd_pi_step(&pi, 100, -100000, 100000);
    TEST_ASSERT_EQUAL_INT32(220, u);
    u = sd_pi_step(&pi, -100, -100000, 100000);
    TEST_ASSERT_EQUAL_INT32(-190, u);                    /* -200 + (20 - 10) */
}

static void test_zero_error_holds(void)
{
    sd_pi_t pi;
    sd_pi_init(&pi, 65536, 65536, 50);
    for (int k = 0; k < 1000; k++) TEST_ASSERT_EQUAL_INT32(0, sd_pi_step(&pi, 0, -10, 10));
}

static void test_output_clamp_and_antiwindup(void)
{
    sd_pi_t pi;
    sd_pi_init(&pi, 65536, 10000 * 65536, 100);          /* ki T = 1 per step */
    for (int k = 0; k < 10000; k++) {
        int32_t u = sd_pi_step(&pi, 1000, -500, 500);
        TEST_ASSERT_TRUE(u <= 500 && u >= -500);
    }
    TEST_ASSERT_TRUE(pi.saturated);
    /* integrator stays bounded by the limit: recovers within a few steps when the error reverses */
    int32_t u = 0;
    int k;
    for (k = 0; k < 5; k++) u = sd_pi_step(&pi, -1000, -500, 500);
    TEST_ASSERT_EQUAL_INT32(-500, u);
}

static void test_limits_inverted_and_huge(void)
{
    sd_pi_t pi;
    sd_pi_init(&pi, INT32_MAX, INT32_MAX, 1000000);
    int32_t u = sd_pi_step(&pi, INT32_MAX, INT32_MIN, INT32_MAX);
    TEST_ASSERT_EQUAL_INT32(SD_PI_LIMIT_MAX, u);         /* limits clamped, no overflow */
    u = sd_pi_step(&pi, INT32_MIN, INT32_MIN, INT32_MAX);
    TEST_ASSERT_TRUE(u <= SD_PI_LIMIT_MAX && u >= -SD_PI_LIMIT_MAX);
    sd_pi_reset(&pi);
    u = sd_pi_step(&pi, 5, 10, -10);                     /* lo > hi: collapses to hi */
    TEST_ASSERT_EQUAL_INT32(-10, u);
}

static void test_negative_gains_rejected_to_zero_ki(void)
{
    sd_pi_t pi;
    sd_pi_init(&pi, 0, -5, 100);
    TEST_ASSERT_EQUAL_INT64(0, pi.ki_t_q32);
    TEST_ASSERT_EQUAL_INT32(0, sd_pi_step(&pi, 1000, -10, 10));
}

static void test_slow_integration_not_lost(void)
{
    /* ki T tiny: 1e-5 per step; 1e5 steps of error 1 must integrate to ~1 */
    sd_pi_t pi;
    sd_pi_init(&pi, 0, 65536 / 10, 100);                 /* ki 0.1/s, T 100 us -> 1e-5 */
    int32_t u = 0;
    for (int k = 0; k < 200000; k++) u = sd_pi_step(&pi, 1, -100, 100);
    TEST_ASSERT_INT_WITHIN(1, 2, u);
}

/* The step as first written (64-bit clamps throughout): the optimised
 * sd_pi_step must give the same output, state and flag on every step. */
static int32_t ref_pi_step(sd_pi_t *pi, int32_t err, int32_t lo, int32_t hi)
{
    lo = fm_clamp32(lo, -SD_PI_LIMIT_MAX, SD_PI_LIMIT_MAX);
    hi = fm_clamp32(hi, -SD_PI_LIMIT_MAX, SD_PI_LIMIT_MAX);
    if (lo > hi) lo = hi;
    err = fm_clamp32(err, -SD_PI_LIMIT_MAX, SD_PI_LIMIT_MAX);
    int32_t p = fm_mul_q16(pi->kp_q16, err);
    int64_t lo_q32 = (int64_t)lo * 4294967296LL;
    int64_t hi_q32 = (int64_t)hi * 4294967296LL;
    int freeze = pi->saturated && ((pi->out >= hi && err > 0) || (pi->out <= lo && err < 0));
    if (!freeze) pi->integ_q32 = fm_clamp64(pi->integ_q32 + pi->ki_t_q32 * (int64_t)err, lo_q32, hi_q32);
    else pi->integ_q32 = fm_clamp64(pi->integ_q32, lo_q32, hi_q32);
    int64_t u = (int64_t)p + ((pi->integ_q32 + ((int64_t)1 << 31)) >> 32);
    int64_t uc = fm_clamp64(u, lo, hi);
    pi->saturated = (uc != u);
    pi->out = (int32_t)uc;
    return pi->out;
}

static uint32_t rng_state = 12345u;
static int32_t rnd_range(int32_t lo, int32_t hi)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 17;
    rng_state ^= rng_state << 5;
    return lo + (int32_t)(rng_state % (uint32_t)(hi - lo + 1));
}

static void test_matches_64bit_reference(void)
{
    /* gains from tiny to the caps, errors and limits from small to beyond
     * the clamps (so both saturation paths and the freeze are exercised) */
    static const int32_t kps[] = { 0, 4688, 3603030, 65536, INT32_MAX };
    static const int32_t kis[] = { 0, 736384, 749430195, 65536, INT32_MAX };
    for (unsigned g = 0; g < 5; g++) {
        sd_pi_t a, b;
        sd_pi_init(&a, kps[g], kis[g], g == 4 ? 1000000u : 50u);
        b = a;
        for (int k = 0; k < 40000; k++) {
            int big = (k / 2000) % 3;
            int32_t span = big == 0 ? 2000 : (big == 1 ? 400000 : INT32_MAX / 2);
            int32_t err = rnd_range(-span, span);
            int32_t hi = rnd_range(-span / 8, span);
            int32_t lo = (k & 1) ? -hi : rnd_range(-span, span / 8);
            int32_t ua = sd_pi_step(&a, err, lo, hi);
            int32_t ub = ref_pi_step(&b, err, lo, hi);
            TEST_ASSERT_EQUAL_INT32(ub, ua);
            TEST_ASSERT_EQUAL_INT64(b.integ_q32, a.integ_q32);
            TEST_ASSERT_EQUAL_UINT8(b.saturated, a.saturated);
        }
    }
}

static void test_circle_step_matches_sqrt_limits(void)
{
    /* sd_pi_step_circle(r2) == sd_pi_step(-S, S), S = isqrt(r2), on every
     * step, including the binding cases, r2 <= 0, exact squares and r2
     * beyond the fast range */
    /* the last two: u = err exactly (kp 1, no I) and I += err per step
     * exactly (ki T = 1), so the boundaries are hit on the unit */
    static const int32_t kps[] = { 3603030, 65536, 0, INT32_MAX, 65536, 0 };
    static const int32_t kis[] = { 749430195, 65536 * 50, 0, INT32_MAX, 0, 65536 };
    for (unsigned g = 0; g < 6; g++) {
        sd_pi_t a, b;
        sd_pi_init(&a, kps[g], kis[g], g >= 3 ? 1000000u : 50u);
        b = a;
        for (int k = 0; k < 60000; k++) {
            int mode = (k / 1500) % 5;
            int32_t span = g >= 4 ? 40 : (mode < 2 ? 3000 : (mode < 4 ? 300000 : INT32_MAX / 2));
            int32_t err = rnd_range(-span, span);
            int64_t r2;
            if (k & 1) {
                /* the limit right at the state: squares next to out and to
                 * the integrator's integer part, where the comparisons flip */
                int64_t o = (k & 2) ? a.out : (a.integ_q32 >> 32);
                o += rnd_range(-2, 2);
                r2 = o * o + rnd_range(-1, 1);
            } else if (mode == 0) {
                int32_t sroot = rnd_range(0, 2000);
                r2 = (int64_t)sroot * sroot + rnd_range(-1, 1);           /* on and next to squares */
            } else if (mode == 4) {
                r2 = ((int64_t)rnd_range(0, INT32_MAX / 2) << 30) | (uint32_t)rnd_range(0, INT32_MAX / 2);
            } else {
                r2 = (int64_t)rnd_range(-1000, 400000) * rnd_range(0, 400000);
            }
            int32_t s = r2 > 0 ? (int32_t)fm_isqrt64((uint64_t)r2) : 0;
            int32_t ua = sd_pi_step_circle(&a, err, r2);
            int32_t ub = sd_pi_step(&b, err, -s, s);
            TEST_ASSERT_EQUAL_INT32(ub, ua);
            TEST_ASSERT_EQUAL_INT64(b.integ_q32, a.integ_q32);
            TEST_ASSERT_EQUAL_UINT8(b.saturated, a.saturated);
        }
    }
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_proportional_and_integral);
    RUN_TEST(test_zero_error_holds);
    RUN_TEST(test_output_clamp_and_antiwindup);
    RUN_TEST(test_limits_inverted_and_huge);
    RUN_TEST(test_negative_gains_rejected_to_zero_ki);
    RUN_TEST(test_slow_integration_not_lost);
    RUN_TEST(test_matches_64bit_reference);
    RUN_TEST(test_circle_step_matches_sqrt_limits);
    return UNITY_END();
}
