#include "core_test.h"
#include "speed.h"

static void test_iq_limit_both_signs(void)
{
    sd_speed_t s;
    sd_speed_init(&s, 4688, 736384, 200);
    for (int k = 0; k < 5000; k++) sd_speed_step(&s, 150000, 0, 10000);
    TEST_ASSERT_EQUAL_INT32(10000, s.iq_ref_ma);
    for (int k = 0; k < 5000; k++) sd_speed_step(&s, -150000, 0, 10000);
    TEST_ASSERT_EQUAL_INT32(-10000, s.iq_ref_ma);
}

static void test_antiwindup_recovery(void)
{
    sd_speed_t s;
    sd_speed_init(&s, 4688, 736384, 200);
    for (int k = 0; k < 100000; k++) sd_speed_step(&s, 150000, 0, 10000);   /* 20 s saturated */
    /* error reverses: the output must leave +iq_max at once (no stored windup) */
    int32_t iq = sd_speed_step(&s, 0, 1000, 10000);
    TEST_ASSERT_TRUE(iq < 10000);
}

static void test_zero_and_negative_limit(void)
{
    sd_speed_t s;
    sd_speed_init(&s, 4688, 736384, 200);
    TEST_ASSERT_EQUAL_INT32(0, sd_speed_step(&s, 1000, 0, 0));
    TEST_ASSERT_EQUAL_INT32(0, sd_speed_step(&s, 1000, 0, -5));
    TEST_ASSERT_EQUAL_INT32(0, sd_speed_step(&s, INT32_MAX, INT32_MIN, 0));   /* no overflow */
}

static void test_closed_loop_first_order_plant(void)
{
    /* J dw/dt = Kt iq: the PI must bring the speed to the reference without steady error */
    sd_speed_t s;
    sd_speed_init(&s, 4688, 736384, 200);
    double w = 0, J = 1.56e-4, Kt = 1.37025;
    for (int k = 0; k < 5000; k++) {                     /* 1 s at 5 kHz */
        int32_t iq = sd_speed_step(&s, 50000, (int32_t)lround(w * 1000), 10000);
        w += Kt * iq / 1000.0 / J * 200e-6;
    }
    TEST_ASSERT_FLOAT_WITHIN(0.05, 50.0, w);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_iq_limit_both_signs);
    RUN_TEST(test_antiwindup_recovery);
    RUN_TEST(test_zero_and_negative_limit);
    RUN_TEST(test_closed_loop_first_order_plant);
    return UNITY_END();
}
