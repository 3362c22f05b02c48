#include "core_test.h"
#include "traj.h"

static void test_step_and_interpolation(void)
{
    sd_traj_t t;
    sd_traj_init(&t, 1000);
    sd_traj_set_position(&t, 5000, 0, 0);
    TEST_ASSERT_EQUAL_INT32(5000, sd_traj_ref_um(&t));
    sd_traj_set_position(&t, 6000, 0, 5000);             /* 5 ticks of 200 um */
    for (int k = 1; k <= 5; k++) {
        sd_traj_step(&t);
        TEST_ASSERT_EQUAL_INT32(5000 + 200 * k, sd_traj_ref_um(&t));
    }
    sd_traj_step(&t);
    TEST_ASSERT_EQUAL_INT32(6000, sd_traj_ref_um(&t));   /* holds at the target */
    sd_traj_set_position(&t, -6000, 0, 300);             /* shorter than a tick: one tick */
    sd_traj_step(&t);
    TEST_ASSERT_EQUAL_INT32(-6000, sd_traj_ref_um(&t));
}

static void test_negative_and_exact_endpoint(void)
{
    sd_traj_t t;
    sd_traj_init(&t, 1000);
    sd_traj_hold(&t, -100000);
    sd_traj_set_position(&t, 100000, 0, 7000);           /* 200000 / 7 not integral */
    for (int k = 0; k < 7; k++) sd_traj_step(&t);
    TEST_ASSERT_EQUAL_INT32(100000, sd_traj_ref_um(&t));
}

static void test_feedforward_and_velocity(void)
{
    sd_traj_t t;
    sd_traj_init(&t, 1000);
    sd_traj_set_position(&t, 0, 1234, 5000);
    TEST_ASSERT_EQUAL_INT32(1234, sd_traj_vel_um_s(&t, 0));
    sd_traj_set_velocity(&t, -777);
    TEST_ASSERT_EQUAL_INT32(-777, sd_traj_vel_um_s(&t, 1));
}

static void test_quick_stop_ramp(void)
{
    sd_traj_t t;
    sd_traj_init(&t, 1000);
    sd_traj_set_velocity(&t, 10000);                     /* 10 mm/s */
    sd_traj_quick_stop(&t, 100000, 1);                   /* 0.1 m/s^2: 100 ms to stop */
    int32_t start = sd_traj_ref_um(&t);
    for (int k = 0; k < 50; k++) sd_traj_step(&t);
    TEST_ASSERT_INT_WITHIN(2, 5000, sd_traj_vel_um_s(&t, 1));
    for (int k = 0; k < 100; k++) sd_traj_step(&t);
    TEST_ASSERT_EQUAL_INT32(0, sd_traj_vel_um_s(&t, 1));
    /* distance v^2 / 2a = 500 um */
    TEST_ASSERT_INT_WITHIN(15, start + 500, sd_traj_ref_um(&t));
    int32_t held = sd_traj_ref_um(&t);
    for (int k = 0; k < 100; k++) sd_traj_step(&t);
    TEST_ASSERT_EQUAL_INT32(held, sd_traj_ref_um(&t));
    /* position mode, decel 0 = stop at once; a new setpoint leaves the stop */
    sd_traj_set_position(&t, 0, 0, 10000);
    sd_traj_step(&t);
    sd_traj_quick_stop(&t, 0, 0);
    int32_t at = sd_traj_ref_um(&t);
    sd_traj_step(&t);
    TEST_ASSERT_EQUAL_INT32(at, sd_traj_ref_um(&t));
    sd_traj_set_position(&t, 100, 0, 0);
    TEST_ASSERT_EQUAL_UINT8(0, t.qs_active);
    TEST_ASSERT_EQUAL_INT32(100, sd_traj_ref_um(&t));
}

static void test_quick_stop_from_interpolation_negative(void)
{
    sd_traj_t t;
    sd_traj_init(&t, 1000);
    sd_traj_set_position(&t, -10000, 0, 1000000);        /* -10 mm/s */
    sd_traj_step(&t);
    sd_traj_quick_stop(&t, 1000000, 0);
    TEST_ASSERT_INT_WITHIN(2, -10000, sd_traj_vel_um_s(&t, 0));
    for (int k = 0; k < 20; k++) sd_traj_step(&t);
    TEST_ASSERT_EQUAL_INT32(0, sd_traj_vel_um_s(&t, 0));
}

/* Extreme arguments through the API at the slowest loop period: defined
 * (UBSan aborts this binary on any overflow) and still a stop. */
static void test_extremes_are_defined(void)
{
    sd_traj_t t;
    sd_traj_init(&t, 65000);
    sd_traj_set_velocity(&t, INT32_MAX);
    sd_traj_quick_stop(&t, UINT32_MAX, 1);
    for (int k = 0; k < 10; k++) sd_traj_step(&t);
    TEST_ASSERT_EQUAL_INT32(0, sd_traj_vel_um_s(&t, 1));
    sd_traj_hold(&t, -2000000000);
    sd_traj_set_position(&t, 2000000000, INT32_MIN, 65000);    /* a 4e9 um jump in one tick */
    sd_traj_quick_stop(&t, UINT32_MAX, 0);
    for (int k = 0; k < 10; k++) sd_traj_step(&t);
    TEST_ASSERT_EQUAL_INT32(0, sd_traj_vel_um_s(&t, 0));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_step_and_interpolation);
    RUN_TEST(test_negative_and_exact_endpoint);
    RUN_TEST(test_feedforward_and_velocity);
    RUN_TEST(test_quick_stop_ramp);
    RUN_TEST(test_quick_stop_from_interpolation_negative);
    RUN_TEST(test_extremes_are_defined);
    return UNITY_END();
}
