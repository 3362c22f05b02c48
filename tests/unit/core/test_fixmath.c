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

/* ---- the per-tick forms against the forms they replaced -------------------- */

static uint64_t xs64 = 88172645463325252ull;
static uint64_t next64(void)
{
    xs64 ^= xs64 << 13;
    xs64 ^= xs64 >> 7;
    xs64 ^= xs64 << 17;
    return xs64;
}

static int isqrt_ok(uint64_t x)
{
    uint32_t r = fm_isqrt64(x);
    if ((uint64_t)r * r > x) return 0;
    return r == UINT32_MAX || ((uint64_t)r + 1) * ((uint64_t)r + 1) > x;
}

static void test_isqrt64_exact_everywhere(void)
{
    /* every x below 2^20, powers of two and their neighbours, squares of
     * random roots and their neighbours at every magnitude, the top end */
    for (uint64_t x = 0; x < (1u << 20); x++) TEST_ASSERT_TRUE(isqrt_ok(x));
    for (int b = 0; b < 64; b++) {
        uint64_t p = (uint64_t)1 << b;
        TEST_ASSERT_TRUE(isqrt_ok(p));
        TEST_ASSERT_TRUE(isqrt_ok(p - 1));
        TEST_ASSERT_TRUE(isqrt_ok(p + 1));
    }
    for (int k = 0; k < 300000; k++) {
        uint64_t z = next64();
        TEST_ASSERT_TRUE(isqrt_ok(z >> (z & 63)));
        uint64_t s = (uint32_t)(z >> 32) >> (z & 31);
        uint64_t q = s * s;
        TEST_ASSERT_TRUE(isqrt_ok(q));
        TEST_ASSERT_TRUE(isqrt_ok(q - 1));
        TEST_ASSERT_TRUE(isqrt_ok(q + 1));
        TEST_ASSERT_TRUE(isqrt_ok(q + 2 * s));
    }
    for (uint64_t s = UINT32_MAX; s > UINT32_MAX - 2000ull; s--) {
        TEST_ASSERT_TRUE(isqrt_ok(s * s));
        TEST_ASSERT_TRUE(isqrt_ok(s * s - 1));
        TEST_ASSERT_TRUE(isqrt_ok(s * s + 2 * s));
    }
    TEST_ASSERT_TRUE(isqrt_ok(UINT64_MAX - 1));
}

/* fm_recip_q40 as first written, in 64-bit words */
static uint32_t ref_recip_q40(uint32_t x)
{
    if (x < 256u) x = 256u;
    unsigned n = fm_clz32(x);
    uint64_t m = (uint64_t)x << n;
    int64_t y = (int64_t)3031741621LL - (int64_t)(((uint64_t)2021161081u * m) >> 32);
    for (int k = 0; k < 3; k++) {
        int64_t fy = (int64_t)((m * (uint64_t)y) >> 32);
        int64_t e = ((int64_t)1 << 30) - fy;
        y += (y * e) >> 30;
    }
    int sh = (int)n - 22;
    uint64_t r = sh >= 0 ? (uint64_t)y << sh : (uint64_t)y >> (unsigned)(-sh);
    return r > 0xFFFFFFFFu ? 0xFFFFFFFFu : (uint32_t)r;
}

static void test_recip_matches_64bit_form(void)
{
    for (uint32_t x = 0; x < 2000000u; x++) TEST_ASSERT_EQUAL_UINT32(ref_recip_q40(x), fm_recip_q40(x));
    for (int k = 0; k < 300000; k++) {
        uint32_t x = (uint32_t)next64();
        TEST_ASSERT_EQUAL_UINT32(ref_recip_q40(x), fm_recip_q40(x));
    }
    TEST_ASSERT_EQUAL_UINT32(ref_recip_q40(UINT32_MAX), fm_recip_q40(UINT32_MAX));
    TEST_ASSERT_EQUAL_UINT32(ref_recip_q40(0x80000000u), fm_recip_q40(0x80000000u));
}

static void test_clz_all_bits(void)
{
    for (unsigned b = 0; b < 32; b++) {
        TEST_ASSERT_EQUAL_UINT(31 - b, fm_clz32((uint32_t)1 << b));
        TEST_ASSERT_EQUAL_UINT(31 - b, fm_clz32(((uint32_t)1 << b) | 1u));
        TEST_ASSERT_EQUAL_UINT(31 - b, fm_clz32((uint32_t)0xFFFFFFFFu >> (31 - b)));
    }
}

static void test_scale_fast_path_matches_general(void)
{
    /* the inline SMULL path against the general 64-bit function, for the
     * drive's scales, random scales with shifts 1..62 and edge inputs */
    fm_scale_t sc[40];
    int nsc = 0;
    sc[nsc++] = fm_scale_make(20000, 2048, 0);
    sc[nsc++] = fm_scale_make(450000, 4096, 0);
    sc[nsc++] = fm_scale_make(26986075409ull, 16384, 32);
    sc[nsc++] = fm_scale_make(26986075409ull * 1000 * 20000, 16384 * 4, 32);
    sc[nsc++] = fm_scale_make(1, 2048, 0);
    sc[nsc++] = fm_scale_make(3, 1, 0);
    while (nsc < 40) {
        uint64_t z = next64();
        sc[nsc++] = fm_scale_make((z >> 24) + 1, ((z & 0xFFFFFF) + 1) << (z % 30), (unsigned)(z >> 58));
    }
    static const int64_t edge[] = { 0, 1, -1, 2, -2, INT32_MAX, INT32_MIN, INT32_MAX - 1, INT32_MIN + 1,
                                    1 << 30, -(1 << 30), 65535, -65536 };
    for (int i = 0; i < nsc; i++) {
        for (int delta = -8; delta <= 40; delta++) {
            for (unsigned e = 0; e < sizeof edge / sizeof edge[0]; e++)
                TEST_ASSERT_EQUAL_INT32(fm_scale_apply_general(edge[e], &sc[i], delta), fm_scale_apply(edge[e], &sc[i], delta));
            for (int k = 0; k < 300; k++) {
                uint64_t z = next64();
                int64_t x = (int32_t)(uint32_t)z >> (z >> 59);
                TEST_ASSERT_EQUAL_INT32(fm_scale_apply_general(x, &sc[i], delta), fm_scale_apply(x, &sc[i], delta));
            }
        }
    }
}

static void test_rshift_round_s62(void)
{
    for (int k = 0; k < 200000; k++) {
        uint64_t z = next64();
        int64_t p = (int64_t)(int32_t)(uint32_t)z * (int32_t)(uint32_t)(z >> 32);
        unsigned n = 1 + (unsigned)((z >> 26) % 62);
        TEST_ASSERT_EQUAL_INT32(fm_rshift_round64(p, n), fm_rshift_round_s62(p, n));
    }
    TEST_ASSERT_EQUAL_INT32(fm_rshift_round64((int64_t)1 << 62, 31), fm_rshift_round_s62((int64_t)1 << 62, 31));
    TEST_ASSERT_EQUAL_INT32(fm_rshift_round64(-((int64_t)1 << 62), 1), fm_rshift_round_s62(-((int64_t)1 << 62), 1));
    TEST_ASSERT_EQUAL_INT32(fm_rshift_round64(((int64_t)1 << 31) - 1, 32), fm_rshift_round_s62(((int64_t)1 << 31) - 1, 32));
    TEST_ASSERT_EQUAL_INT32(fm_rshift_round64((int64_t)1 << 31, 32), fm_rshift_round_s62((int64_t)1 << 31, 32));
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
    RUN_TEST(test_isqrt64_exact_everywhere);
    RUN_TEST(test_recip_matches_64bit_form);
    RUN_TEST(test_clz_all_bits);
    RUN_TEST(test_scale_fast_path_matches_general);
    RUN_TEST(test_rshift_round_s62);
    return UNITY_END();
}
