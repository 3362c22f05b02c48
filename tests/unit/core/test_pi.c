#include "core_test.h"
#include "pi.h"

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

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_proportional_and_integral);
    RUN_TEST(test_zero_error_holds);
    RUN_TEST(test_output_clamp_and_antiwindup);
    RUN_TEST(test_limits_inverted_and_huge);
    RUN_TEST(test_negative_gains_rejected_to_zero_ki);
    RUN_TEST(test_slow_integration_not_lost);
    return UNITY_END();
}
