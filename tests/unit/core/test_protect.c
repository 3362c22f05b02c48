#include "core_test.h"
#include "protect.h"
#include "drive_api.h"

static void test_current(void)
{
    TEST_ASSERT_EQUAL_UINT32(0, sd_prot_current(15000, -15000, 0, 15000));
    TEST_ASSERT_EQUAL_UINT32(SD_FAULT_OVERCURRENT, sd_prot_current(15001, 0, 0, 15000));
    TEST_ASSERT_EQUAL_UINT32(SD_FAULT_OVERCURRENT, sd_prot_current(0, 0, -15001, 15000));
    TEST_ASSERT_EQUAL_UINT32(SD_FAULT_OVERCURRENT, sd_prot_current(INT32_MIN, 0, 0, 15000));
}

static void test_speed_stroke_vbus(void)
{
    TEST_ASSERT_EQUAL_UINT32(0, sd_prot_speed(-180000, 180000));
    TEST_ASSERT_EQUAL_UINT32(SD_FAULT_OVERSPEED, sd_prot_speed(-180001, 180000));
    TEST_ASSERT_EQUAL_UINT32(SD_FAULT_OVERSPEED, sd_prot_speed(INT32_MIN, 180000));
    TEST_ASSERT_EQUAL_UINT32(0, sd_prot_stroke(-100000, -100000, 100000));
    TEST_ASSERT_EQUAL_UINT32(SD_FAULT_STROKE_LIMIT, sd_prot_stroke(100001, -100000, 100000));
    TEST_ASSERT_EQUAL_UINT32(SD_FAULT_STROKE_LIMIT, sd_prot_stroke(-100001, -100000, 100000));
    TEST_ASSERT_EQUAL_UINT32(SD_FAULT_VBUS_UNDER, sd_prot_vbus(199999, 200000, 400000));
    TEST_ASSERT_EQUAL_UINT32(SD_FAULT_VBUS_UNDER, sd_prot_vbus(-1, 200000, 400000));
    TEST_ASSERT_EQUAL_UINT32(SD_FAULT_VBUS_OVER, sd_prot_vbus(400001, 200000, 400000));
    TEST_ASSERT_EQUAL_UINT32(0, sd_prot_vbus(310000, 200000, 400000));
}

static void test_following_time_window(void)
{
    sd_prot_t p;
    sd_prot_init(&p);
    for (int k = 0; k < 100; k++)                        /* exactly 100 ms: not yet */
        TEST_ASSERT_EQUAL_UINT32(0, sd_prot_following(&p, 0, 20001, 20000, 100000, 1000));
    TEST_ASSERT_EQUAL_UINT32(SD_FAULT_FOLLOWING, sd_prot_following(&p, 0, 20001, 20000, 100000, 1000));
    TEST_ASSERT_EQUAL_UINT32(0, sd_prot_following(&p, 0, -20000, 20000, 100000, 1000));  /* back in: timer resets */
    TEST_ASSERT_EQUAL_UINT32(0, p.follow_us);
    TEST_ASSERT_EQUAL_UINT32(0, sd_prot_following(&p, INT32_MIN, INT32_MAX, 0, 0, 1000)); /* window 0 = off */
    for (int k = 0; k < 10; k++) sd_prot_following(&p, INT32_MIN, INT32_MAX, 1, UINT32_MAX, UINT32_MAX);
    TEST_ASSERT_EQUAL_UINT32(UINT32_MAX, p.follow_us);  /* timer saturates */
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_current);
    RUN_TEST(test_speed_stroke_vbus);
    RUN_TEST(test_following_time_window);
    return UNITY_END();
}
