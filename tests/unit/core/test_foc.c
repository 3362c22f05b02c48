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

/* ---- the 32-bit paths against the 64-bit forms they replaced --------------- */

static int32_t ref_rs(int64_t x, unsigned n) { return fm_rshift_round64(x, n); }

static void ref_svpwm(int32_t valpha_mv, int32_t vbeta_mv, uint32_t inv_vbus_q40, uint16_t duty_q15[3])
{
    int64_t va = valpha_mv;
    int64_t bb = ref_rs((int64_t)vbeta_mv * 56756, 16);
    int64_t vb = -(va >> 1) + bb;
    int64_t vc = -(va >> 1) - bb;
    int64_t mx = va > vb ? va : vb, mn = va < vb ? va : vb;
    if (vc > mx) mx = vc;
    if (vc < mn) mn = vc;
    int64_t off = -((mx + mn) >> 1);
    int64_t v[3] = { va + off, vb + off, vc + off };
    for (int k = 0; k < 3; k++) {
        int64_t dq = 16384 + ((v[k] * (int64_t)inv_vbus_q40 + ((int64_t)1 << 24)) >> 25);
        duty_q15[k] = (uint16_t)fm_clamp64(dq, 0, 32768);
    }
}

static uint32_t xs = 2463534242u;
static int32_t rnd32(void)
{
    xs ^= xs << 13;
    xs ^= xs >> 17;
    xs ^= xs << 5;
    return (int32_t)xs;
}

static void test_sincos_equals_sin_and_cos(void)
{
    for (uint32_t a = 0; a < 65536u; a++) {
        int32_t s, c;
        sd_sincos_q15((uint16_t)a, &s, &c);
        TEST_ASSERT_EQUAL_INT32(fm_sin_q15((uint16_t)a), s);
        TEST_ASSERT_EQUAL_INT32(fm_cos_q15((uint16_t)a), c);
    }
}

static void test_fast_paths_match_64bit_forms(void)
{
    for (int k = 0; k < 400000; k++) {
        /* magnitudes from a few units to the full int32 range (both paths) */
        unsigned sh = (unsigned)(k % 32);
        int32_t a = rnd32() >> sh, b = rnd32() >> sh;
        uint16_t th = (uint16_t)rnd32();
        int64_t s = fm_sin_q15(th), c = fm_cos_q15(th);
        int32_t x, y;
        sd_clarke(a, b, &x, &y);
        TEST_ASSERT_EQUAL_INT32(a, x);
        TEST_ASSERT_EQUAL_INT32(ref_rs(((int64_t)a + 2 * (int64_t)b) * 37837, 16), y);
        sd_park(a, b, th, &x, &y);
        TEST_ASSERT_EQUAL_INT32(ref_rs(a * c + b * s, 15), x);
        TEST_ASSERT_EQUAL_INT32(ref_rs(b * c - a * s, 15), y);
        sd_inv_park(a, b, th, &x, &y);
        TEST_ASSERT_EQUAL_INT32(ref_rs(a * c - b * s, 15), x);
        TEST_ASSERT_EQUAL_INT32(ref_rs(a * s + b * c, 15), y);
        /* SVPWM: |v| below 2^31/3 keeps the 64-bit form itself defined;
         * 1/vbus for vbus from 256 mV (2^32) over 65.5 V (2^24) up */
        int32_t va = a / 3, vb = b / 3;
        uint32_t inv = fm_recip_q40(256u + ((uint32_t)rnd32() >> (k % 23)));
        uint16_t d1[3], d2[3];
        sd_svpwm(va, vb, inv, d1);
        ref_svpwm(va, vb, inv, d2);
        for (int i = 0; i < 3; i++) TEST_ASSERT_EQUAL_UINT16(d2[i], d1[i]);
    }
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
    RUN_TEST(test_fast_paths_match_64bit_forms);
    RUN_TEST(test_sincos_equals_sin_and_cos);
    return UNITY_END();
}
