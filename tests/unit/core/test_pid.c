#include "core_test.h"
#include "pid.h"

#define Q16(x) ((int32_t)llround((x) * 65536.0))

static void test_proportional_only(void)
{
    sd_pid_t p;
    sd_pid_init(&p, Q16(225), 0, 0, 1000, 0);
    TEST_ASSERT_EQUAL_INT32(225 * 6554, sd_pid_step(&p, 6554, Q16(150)));
    TEST_ASSERT_EQUAL_INT32(-225 * 6554, sd_pid_step(&p, -6554, Q16(150)));
    TEST_ASSERT_EQUAL_INT32(0, sd_pid_step(&p, 0, Q16(150)));
}

static void test_integral_matches_discrete_form(void)
{
    sd_pid_t p;
    sd_pid_init(&p, 0, Q16(37.5), 0, 1000, 0);
    int32_t u = 0;
    for (int k = 0; k < 1000; k++) u = sd_pid_step(&p, Q16(0.5), Q16(150));
    /* sum Ki T e over 1000 steps = 37.5 * 1 s * 0.5 = 18.75 rad/s */
    TEST_ASSERT_INT_WITHIN(Q16(0.01), Q16(18.75), u);
}

static void test_derivative_filtered_step(void)
{
    sd_pid_t p;
    sd_pid_init(&p, 0, 0, Q16(7.5), 1000, 20000);     /* beta = 20/21 */
    sd_pid_step(&p, 0, Q16(150));
    int32_t u = sd_pid_step(&p, Q16(1.0 / 64), Q16(150)); /* de/T = 15.625 rad/s, filtered by 1/21 */
    TEST_ASSERT_INT_WITHIN(Q16(0.01), Q16(7.5 * 15.625 / 21.0), u);
    /* unfiltered derivative */
    sd_pid_init(&p, 0, 0, Q16(7.5), 1000, 0);
    sd_pid_step(&p, 0, Q16(150));
    TEST_ASSERT_INT_WITHIN(Q16(0.001), Q16(7.5 * 15.625), sd_pid_step(&p, Q16(1.0 / 64), Q16(150)));
}

static void test_clamp_antiwindup_and_extremes(void)
{
    sd_pid_t p;
    sd_pid_init(&p, Q16(225), Q16(37.5), Q16(7.5), 1000, 20000);
    for (int k = 0; k < 100000; k++) TEST_ASSERT_TRUE(sd_pid_step(&p, Q16(100), Q16(150)) <= Q16(150));
    TEST_ASSERT_EQUAL_INT32(Q16(150), p.u_q16);
    int32_t u = sd_pid_step(&p, -Q16(0.5), Q16(150));
    TEST_ASSERT_TRUE(u < Q16(50));                      /* integrator held at the limit, not beyond */
    sd_pid_reset(&p);
    u = sd_pid_step(&p, INT32_MIN, INT32_MAX);
    TEST_ASSERT_TRUE(u >= -((int32_t)1 << 30));
    u = sd_pid_step(&p, INT32_MAX, INT32_MAX);           /* huge jump of e: no overflow */
    TEST_ASSERT_TRUE(u <= ((int32_t)1 << 30));
    TEST_ASSERT_EQUAL_INT32(0, sd_pid_step(&p, Q16(1), 0));   /* zero limit */
}

static void test_helpers(void)
{
    TEST_ASSERT_EQUAL_INT32(256000, sd_rate_q8(1000));
    TEST_ASSERT_EQUAL_INT32(256000000, sd_rate_q8(0));   /* guarded */
    TEST_ASSERT_EQUAL_INT32(0, sd_dfilter_beta_q16(1000, 0));
    TEST_ASSERT_EQUAL_INT32(0, sd_dfilter_beta_q16(0, 0));
    TEST_ASSERT_INT_WITHIN(1, 62415, sd_dfilter_beta_q16(1000, 20000));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_proportional_only);
    RUN_TEST(test_integral_matches_discrete_form);
    RUN_TEST(test_derivative_filtered_step);
    RUN_TEST(test_clamp_antiwindup_and_extremes);
    RUN_TEST(test_helpers);
    return UNITY_END();
}
