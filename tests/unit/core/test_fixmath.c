#include "core_test.h"
#include "fixmath.h"
#include <stdio.h>

static void test_saturating_add_sub(void)
{
    TEST_ASSERT_EQUAL_INT32(INT32_MAX, fm_add_sat(INT32_MAX, 1));
    TEST_ASSERT_EQUAL_INT32(INT32_MIN, fm_add_sat(INT32_MIN, -1));
    TEST_ASSERT_EQUAL_INT32(INT32_MAX, fm_sub_sat(INT32_MAX, -5));
    TEST_ASSERT_EQUAL_INT32(INT32_MIN, fm_sub_sat(INT32_MIN, 5));
    TEST_ASSERT_EQUAL_INT32(-3, fm_add_sat(-1, -2));
    TEST_ASSERT_EQUAL_INT32(0, fm_sub_sat(7, 7));
    TEST_ASSERT_EQUAL_INT32(INT32_MAX, fm_abs_sat(INT32_MIN));
    TEST_ASSERT_EQUAL_INT32(5, fm_abs_sat(-5));
}

static void test_saturating_mul(void)
{
    TEST_ASSERT_EQUAL_INT32(3 * 65536, fm_mul_q16(65536 * 3 / 2, 2 * 65536));
    TEST_ASSERT_EQUAL_INT32(-3 * 65536, fm_mul_q16(-65536 * 3 / 2, 2 * 65536));
    TEST_ASSERT_EQUAL_INT32(INT32_MAX, fm_mul_q16(INT32_MAX, INT32_MAX));
    TEST_ASSERT_EQUAL_INT32(INT32_MIN, fm_mul_q16(INT32_MAX, INT32_MIN));
    TEST_ASSERT_EQUAL_INT32(INT32_MAX, fm_mul_q16(INT32_MIN, INT32_MIN));
    TEST_ASSERT_EQUAL_INT32(0, fm_mul_q16(0, INT32_MIN));
    TEST_ASSERT_EQUAL_INT32(1, fm_mul_q15(1, 16384));    /* 0.5 LSB rounds up */
    TEST_ASSERT_EQUAL_INT32(16384, fm_mul_q15(32768, 16384));
    TEST_ASSERT_EQUAL_INT32(INT32_MAX, fm_sat32((int64_t)1 << 40));
    TEST_ASSERT_EQUAL_INT32(INT32_MIN, fm_sat32(-((int64_t)1 << 40)));
}

static void test_sin_cos_error_and_symmetry(void)
{
    double worst = 0;
    for (uint32_t a = 0; a < 65536; a++) {
        double ang = a * 2 * PI_D / 65536;
        double es = fabs(fm_sin_q15((uint16_t)a) / 32768.0 - sin(ang));
        double ec = fabs(fm_cos_q15((uint16_t)a) / 32768.0 - cos(ang));
        if (es > worst) worst = es;
        if (ec > worst) worst = ec;
    }
    printf("fixmath: sin/cos max error %.3g (%.2f LSB Q15)\n", worst, worst * 32768);
    TEST_ASSERT_TRUE(worst <= 2.0 / 32768);                 /* stated: <= 2 LSB */
    TEST_ASSERT_EQUAL_INT32(0, fm_sin_q15(0));
    TEST_ASSERT_EQUAL_INT32(32767, fm_sin_q15(16384));
    TEST_ASSERT_EQUAL_INT32(0, fm_sin_q15(32768));
    TEST_ASSERT_EQUAL_INT32(-32767, fm_sin_q15(49152));
    TEST_ASSERT_EQUAL_INT32(32767, fm_cos_q15(0));
    /* wrap: angle 65535 is just below 2 pi */
    TEST_ASSERT_INT_WITHIN(2, -6, fm_sin_q15(65535) * 2);
    for (uint32_t a = 1; a < 32768; a += 97)
        TEST_ASSERT_EQUAL_INT32(-fm_sin_q15((uint16_t)a), fm_sin_q15((uint16_t)(65536 - a)));
}

static void test_tanh_g_error(void)
{
    double wt = 0, wg = 0;
    for (int64_t x = -12 * 65536; x <= 12 * 65536; x += 13) {
        double xf = x / 65536.0;
        double et = fabs(fm_tanh_q16((int32_t)x) / 65536.0 - tanh(xf));
        double eg = fabs(fm_g_q16((int32_t)x) / 65536.0 - 0.5 * (1 + tanh(xf)));
        if (et > wt) wt = et;
        if (eg > wg) wg = eg;
    }
    printf("fixmath: tanh max error %.3g (%.2f LSB Q16), g max error %.3g (%.2f LSB)\n",
           wt, wt * 65536, wg, wg * 65536);
    TEST_ASSERT_TRUE(wt <= 2.0 / 65536);
    TEST_ASSERT_TRUE(wg <= 1.25 / 65536);
    TEST_ASSERT_EQUAL_INT32(0, fm_tanh_q16(0));
    TEST_ASSERT_EQUAL_INT32(65536, fm_tanh_q16(INT32_MAX));
    TEST_ASSERT_EQUAL_INT32(-65536, fm_tanh_q16(INT32_MIN));   /* no overflow on negation */
    TEST_ASSERT_EQUAL_INT32(32768, fm_g_q16(0));
    TEST_ASSERT_EQUAL_INT32(65536, fm_g_q16(INT32_MAX));
    TEST_ASSERT_EQUAL_INT32(0, fm_g_q16(INT32_MIN));
    TEST_ASSERT_EQUAL_INT32(-fm_tanh_q16(12345), fm_tanh_q16(-12345));
}

static void test_isqrt(void)
{
    TEST_ASSERT_EQUAL_UINT32(0, fm_isqrt32(0));
    TEST_ASSERT_EQUAL_UINT32(1, fm_isqrt32(3));
    TEST_ASSERT_EQUAL_UINT32(2, fm_isqrt32(4));
    TEST_ASSERT_EQUAL_UINT32(65535, fm_isqrt32(UINT32_MAX));
    TEST_ASSERT_EQUAL_UINT32(UINT32_MAX, fm_isqrt64(UINT64_MAX));
    TEST_ASSERT_EQUAL_UINT32(0, fm_isqrt64(0));
    uint64_t x = 12345678901ull;
    for (int k = 0; k < 2000; k++) {
        uint32_t r = fm_isqrt64(x);
        TEST_ASSERT_TRUE((uint64_t)r * r <= x);
        TEST_ASSERT_TRUE(((uint64_t)r + 1) * ((uint64_t)r + 1) > x);
        x = x * 6364136223846793005ull + 1442695040888963407ull;
    }
    for (uint32_t v = 0; v < 70000; v++) {
        uint32_t r = fm_isqrt32(v);
        TEST_ASSERT_TRUE(r * r <= v && (r + 1) * (r + 1) > v);
    }
}

static void test_recip(void)
{
    double worst = 0;
    for (uint32_t x = 256; x < 100000000u; x += x / 97 + 1) {
        double exact = 1099511627776.0 / x;
        double e = fabs((double)fm_recip_q40(x) - exact);
        TEST_ASSERT_TRUE(e <= 1.0 + exact * (1.0 / 536870912.0));   /* 1 LSB + 2^-29 relative */
        if (e > worst) worst = e;
    }
    printf("fixmath: recip_q40 max abs error %.3g LSB\n", worst);
    TEST_ASSERT_EQUAL_UINT32(fm_recip_q40(256), fm_recip_q40(0));     /* clamped, no overflow */
    TEST_ASSERT_UINT32_WITHIN(1, 3546812u, fm_recip_q40(310000));
}

static void test_wrap(void)
{
    TEST_ASSERT_EQUAL_UINT32(16383, fm_wrap_u(-1, 16384));
    TEST_ASSERT_EQUAL_UINT32(3, fm_wrap_u(16384 * 5 + 3, 16384));
    TEST_ASSERT_EQUAL_UINT32(0, fm_wrap_u(0, 16384));
    TEST_ASSERT_EQUAL_UINT32(0, fm_wrap_u(-((int64_t)1 << 40), 16384));
    TEST_ASSERT_EQUAL_UINT32(((int64_t)1 << 40) % 1000, fm_wrap_u((int64_t)1 << 40, 1000));
    TEST_ASSERT_EQUAL_UINT32(999 - (((int64_t)1 << 35) - 1) % 1000, fm_wrap_u(-((int64_t)1 << 35), 1000));
    TEST_ASSERT_EQUAL_UINT32(0, fm_wrap_u(12345, 1));
    TEST_ASSERT_EQUAL_UINT32(0, fm_wrap_u(12345, 0));
    for (int64_t v = -50000; v < 50000; v += 37)
        TEST_ASSERT_EQUAL_UINT32((uint32_t)(((v % 12000) + 12000) % 12000), fm_wrap_u(v, 12000));
}

static void test_clz(void)
{
    TEST_ASSERT_EQUAL_UINT(32, fm_clz32(0));
    TEST_ASSERT_EQUAL_UINT(31, fm_clz32(1));
    TEST_ASSERT_EQUAL_UINT(0, fm_clz32(0x80000000u));
    TEST_ASSERT_EQUAL_UINT(13, fm_clz32(310000));
}

static void test_scale(void)
{
    /* 2 pi / 16384 (with 2 pi = 26986075409 / 2^32): x counts -> rad Q16 */
    fm_scale_t k = fm_scale_make(26986075409ull, 16384, 32);
    TEST_ASSERT_TRUE(k.m >= (1 << 30) && k.m < ((int64_t)1 << 31));
    TEST_ASSERT_INT_WITHIN(1, (int32_t)llround(245760 * 2 * PI_D / 16384 * 65536), fm_scale_apply(245760, &k, 16));
    TEST_ASSERT_INT_WITHIN(1, (int32_t)llround(-245760 * 2 * PI_D / 16384 * 65536), fm_scale_apply(-245760, &k, 16));
    /* large factor (1917 mrad/s per count) and small factor (1/2048) */
    fm_scale_t big = fm_scale_make(26986075409ull * 1000 * 20000, 16384 * 4, 32);
    TEST_ASSERT_INT_WITHIN(1, (int32_t)llround(300 * 2 * PI_D / 16384 / 200e-6 * 1000), fm_scale_apply(300, &big, 0));
    fm_scale_t small = fm_scale_make(1, 2048, 0);
    TEST_ASSERT_EQUAL_INT32(1, fm_scale_apply(2048, &small, 0));
    TEST_ASSERT_EQUAL_INT32(1, fm_scale_apply(1024, &small, 0));      /* rounds half up */
    TEST_ASSERT_EQUAL_INT32(0, fm_scale_apply(1023, &small, 0));
    /* exact integers stay exact */
    fm_scale_t three = fm_scale_make(3, 1, 0);
    TEST_ASSERT_EQUAL_INT32(-3000, fm_scale_apply(-1000, &three, 0));
    TEST_ASSERT_EQUAL_INT32(INT32_MAX, fm_scale_apply(((int64_t)1 << 32) - 1, &three, 0));   /* saturates */
    TEST_ASSERT_EQUAL_INT32(INT32_MIN, fm_scale_apply(-((int64_t)1 << 32) + 1, &three, 0));
    /* far outside the documented range: still defined, still saturated */
    TEST_ASSERT_EQUAL_INT32(INT32_MAX, fm_scale_apply(INT64_MAX, &three, 0));
    TEST_ASSERT_EQUAL_INT32(INT32_MIN, fm_scale_apply(INT64_MIN, &three, 0));
    TEST_ASSERT_EQUAL_INT32(INT32_MAX, fm_scale_apply((int64_t)8145683582LL, &big, 0));
    TEST_ASSERT_EQUAL_INT32(INT32_MAX, fm_scale_apply(1, &three, 40));                     /* huge delta */
    /* degenerate inputs give a zero scale */
    fm_scale_t z = fm_scale_make(0, 5, 0);
    TEST_ASSERT_EQUAL_INT32(0, fm_scale_apply(123456, &z, 0));
    z = fm_scale_make(5, 0, 0);
    TEST_ASSERT_EQUAL_INT32(0, fm_scale_apply(123456, &z, 0));
    /* relative precision ~2^-30 over many ratios */
    uint64_t n = 1;
    for (int i = 0; i < 500; i++) {
        n = n * 6364136223846793005ull + 1442695040888963407ull;
        uint64_t num = (n >> 20) + 1, den = (n & 0xFFFFFF) + 1;
        fm_scale_t f = fm_scale_make(num, den, 20);
        double want = (double)num / (double)den / 1048576.0;
        double got = (double)f.m / ldexp(1.0, f.sh);
        TEST_ASSERT_TRUE(fabs(got - want) <= want * 2e-9);
    }
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_saturating_add_sub);
    RUN_TEST(test_saturating_mul);
    RUN_TEST(test_sin_cos_error_and_symmetry);
    RUN_TEST(test_tanh_g_error);
    RUN_TEST(test_isqrt);
    RUN_TEST(test_recip);
    RUN_TEST(test_wrap);
    RUN_TEST(test_clz);
    RUN_TEST(test_scale);
    return UNITY_END();
}
