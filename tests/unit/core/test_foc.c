#include "core_test.h"
#include "foc.h"
#include "fixmath.h"

static uint16_t turn16(double rad) { return (uint16_t)(int64_t)llround(rad / (2 * PI_D) * 65536.0); }

static void test_clarke_park_roundtrip(void)
{
    /* balanced currents of amplitude 10 A at angle th: id = 10 cos(phi), iq = 10 sin(phi) */
    for (int k = 0; k < 360; k += 7) {
        double th = k * PI_D / 180, phi = 0.3;
        double ia = 10000 * cos(th + phi), ib = 10000 * cos(th + phi - 2 * PI_D / 3);
        int32_t al, be, d, q;
        sd_clarke((int32_t)lround(ia), (int32_t)lround(ib), &al, &be);
        sd_park(al, be, turn16(th), &d, &q);
        TEST_ASSERT_INT_WITHIN(8, (int32_t)lround(10000 * cos(phi)), d);
        TEST_ASSERT_INT_WITHIN(8, (int32_t)lround(10000 * sin(phi)), q);
        int32_t a2, b2;
        sd_inv_park(d, q, turn16(th), &a2, &b2);
        TEST_ASSERT_INT_WITHIN(8, al, a2);
        TEST_ASSERT_INT_WITHIN(8, be, b2);
    }
}

static void test_clarke_extremes(void)
{
    int32_t al, be;
    sd_clarke(INT32_MAX, INT32_MAX, &al, &be);
    TEST_ASSERT_EQUAL_INT32(INT32_MAX, al);
    TEST_ASSERT_EQUAL_INT32(INT32_MAX, be);              /* saturates, no overflow */
    sd_clarke(0, 0, &al, &be);
    TEST_ASSERT_EQUAL_INT32(0, be);
}

static void test_svpwm_centre_and_linear_range(void)
{
    uint32_t inv = fm_recip_q40(310000);
    uint16_t d[3];
    sd_svpwm(0, 0, inv, d);
    TEST_ASSERT_EQUAL_UINT16(16384, d[0]);
    TEST_ASSERT_EQUAL_UINT16(16384, d[1]);
    TEST_ASSERT_EQUAL_UINT16(16384, d[2]);
    /* |v| = vbus/sqrt(3) is the inscribed circle of the hexagon: the duty span
     * stays within 100 % everywhere and touches it at the sector middles */
    double vmax = 310000 / sqrt(3.0);
    int span_max = 0;
    for (int k = 0; k < 360; k += 5) {
        double th = k * PI_D / 180;
        sd_svpwm((int32_t)(vmax * cos(th)), (int32_t)(vmax * sin(th)), inv, d);
        uint16_t mx = d[0], mn = d[0];
        for (int j = 1; j < 3; j++) { if (d[j] > mx) mx = d[j]; if (d[j] < mn) mn = d[j]; }
        TEST_ASSERT_TRUE(mx - mn <= 32768 + 3);
        TEST_ASSERT_INT_WITHIN(3, 32768 - mx, mn);         /* centred */
        if (mx - mn > span_max) span_max = mx - mn;
        /* line-to-line voltages reproduce the vector: (da - db) vbus = va - vb */
        double vab = (d[0] - (double)d[1]) / 32768 * 310000;
        double exp = vmax * cos(th) - (-0.5 * vmax * cos(th) + sqrt(3) / 2 * vmax * sin(th));
        TEST_ASSERT_TRUE(fabs(vab - exp) < 30.0);
    }
    TEST_ASSERT_INT_WITHIN(3, 32768, span_max);
    /* overmodulation clamps into [0, 32768] */
    sd_svpwm(INT32_MAX / 2, -INT32_MAX / 2, inv, d);
    for (int j = 0; j < 3; j++) TEST_ASSERT_TRUE(d[j] <= 32768);
}

static void test_circle_limits(void)
{
    int32_t vq;
    sd_circle_limits(0, 100000, &vq);
    TEST_ASSERT_EQUAL_INT32(100000, vq);
    sd_circle_limits(60000, 100000, &vq);
    TEST_ASSERT_EQUAL_INT32(80000, vq);
    sd_circle_limits(-100000, 100000, &vq);
    TEST_ASSERT_EQUAL_INT32(0, vq);
    sd_circle_limits(200000, 100000, &vq);               /* vd beyond the circle: no q voltage */
    TEST_ASSERT_EQUAL_INT32(0, vq);
}

static void test_step_stays_in_circle(void)
{
    sd_foc_t f;
    sd_foc_init(&f, 3603030, 749430195, 50);
    uint32_t inv = fm_recip_q40(310000);
    int32_t vmax = fm_mul_q16(310000, SD_FOC_VMAX_PER_VBUS_Q16);
    for (int k = 0; k < 2000; k++) {
        /* huge demand on both axes: output must stay on/inside the circle */
        sd_foc_step(&f, 0, 0, (uint16_t)(k * 97), 310000, inv, 50000, -50000);
        double r = sqrt((double)f.vd_mv * f.vd_mv + (double)f.vq_mv * f.vq_mv);
        TEST_ASSERT_TRUE(r <= vmax + 2);
    }
    TEST_ASSERT_EQUAL_INT32(vmax, f.vd_mv);              /* d axis has priority */
    TEST_ASSERT_EQUAL_INT32(0, f.vq_mv);
    /* anti-windup: with the demand gone the output leaves the limit within a few steps */
    for (int k = 0; k < 20; k++) sd_foc_step(&f, 0, 0, 0, 310000, inv, -1000, 0);
    TEST_ASSERT_TRUE(f.vd_mv < 0);
}

static void test_zero_vbus_safe(void)
{
    sd_foc_t f;
    sd_foc_init(&f, 3603030, 749430195, 50);
    sd_foc_step(&f, 1000, -500, 1234, 0, fm_recip_q40(1000), 0, 5000);
    TEST_ASSERT_EQUAL_INT32(0, f.vd_mv);
    TEST_ASSERT_EQUAL_INT32(0, f.vq_mv);
    sd_foc_step(&f, 1000, -500, 1234, -5, fm_recip_q40(1000), 0, 5000);
    TEST_ASSERT_EQUAL_INT32(0, f.vq_mv);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_clarke_park_roundtrip);
    RUN_TEST(test_clarke_extremes);
    RUN_TEST(test_svpwm_centre_and_linear_range);
    RUN_TEST(test_circle_limits);
    RUN_TEST(test_step_stays_in_circle);
    RUN_TEST(test_zero_vbus_safe);
    return UNITY_END();
}
