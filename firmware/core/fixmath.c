#include "fixmath.h"

int32_t fm_sin_q15(uint16_t angle)
{
    unsigned quad = (unsigned)angle >> 14;
    uint32_t x = (uint32_t)angle & 0x3FFFu;          /* position in the quarter, 14 bits */
    if (quad & 1u) x = 0x4000u - x;                  /* falling quarters mirror: 0..16384 */
    uint32_t i = x >> 6;                             /* 256 intervals of 64 */
    int32_t f = (int32_t)(x & 63u);
    int32_t a = fm_sin_tab_q15[i];
    int32_t b = fm_sin_tab_q15[i + 1];               /* guard entry covers i = 256 */
    int32_t v = a + (((b - a) * f + 32) >> 6);
    return (quad & 2u) ? -v : v;
}

int32_t fm_cos_q15(uint16_t angle)
{
    return fm_sin_q15((uint16_t)(angle + 16384u));
}

int32_t fm_tanh_q16(int32_t x_q16)
{
    uint32_t ax = x_q16 < 0 ? (uint32_t)0 - (uint32_t)x_q16 : (uint32_t)x_q16;
    int32_t v;
    if (ax >= (8u << 16)) {
        v = FM_Q16_ONE;                              /* tanh(8) = 1 - 2.3e-7 */
    } else {
        uint32_t i = ax >> 9;                        /* 1024 intervals of 1/128 */
        int32_t f = (int32_t)(ax & 511u);
        int32_t a = fm_tanh_tab_q16[i];
        int32_t b = fm_tanh_tab_q16[i + 1];
        v = a + (int32_t)((((int64_t)(b - a) * f) + 256) >> 9);
    }
    return x_q16 < 0 ? -v : v;
}

int32_t fm_g_q16(int32_t x_q16)
{
    return (FM_Q16_ONE + fm_tanh_q16(x_q16) + 1) >> 1;
}

/* 1/sqrt(f) seeds, Q15, for f = t/2^32 in the 48 buckets [i/64, (i+1)/64),
 * i = 16..63 (harmonic mean of the bucket's end values: <= 0.8 % off). */
static const uint16_t fm_rsqrt_seed_q15[48] = {
    64543, 62671, 60953, 59369, 57902, 56539, 55268, 54079, 52964, 51915,
    50926, 49991, 49106, 48266, 47468, 46709, 45984, 45293, 44632, 43998,
    43391, 42809, 42249, 41711, 41193, 40693, 40212, 39747, 39298, 38863,
    38443, 38036, 37642, 37260, 36889, 36529, 36180, 35840, 35510, 35188,
    34875, 34571, 34274, 33985, 33703, 33428, 33159, 32897
};

uint32_t fm_isqrt64(uint64_t x)
{
    /* Division-free and exact: normalise x to m = x * 4^k in [2^62, 2^64),
     * take y ~= 1/sqrt(f) for f = (m >> 32)/2^32 from a seed table and two
     * Newton steps y *= (3 - f y^2)/2 (32x32->64 multiplies, ~2e-7 relative),
     * s = f y ~= sqrt(m) / 2^32, one residual step s += (m - s^2) / (2 s)
     * (the 1/s is y again), scale back by 2^k and fix the last unit by
     * comparing squares. ~60 instructions on a Cortex-M4 instead of ~320
     * for the bit-serial loop. */
    if (x == 0) return 0;
    uint32_t hi = (uint32_t)(x >> 32);
    unsigned lz = hi ? fm_clz32(hi) : 32 + fm_clz32((uint32_t)x);
    unsigned sh = lz & ~1u;                          /* even: sqrt(x) = sqrt(m) / 2^(sh/2) */
    uint64_t m = x << sh;
    uint32_t t = (uint32_t)(m >> 32);                /* [2^30, 2^32) */
    uint32_t y = (uint32_t)fm_rsqrt_seed_q15[(t >> 26) - 16] << 15;   /* Q30 */
    for (int k = 0; k < 2; k++) {
        uint32_t fy = (uint32_t)(((uint64_t)t * y) >> 32);            /* f y, Q30 */
        uint32_t fyy = (uint32_t)(((uint64_t)fy * y) >> 30);          /* f y^2, Q30 */
        y = (uint32_t)(((uint64_t)y * (3u * (1u << 30) - fyy)) >> 31);
    }
    int64_t s0 = (int64_t)(((uint64_t)t * y) >> 30); /* ~sqrt(m), < 2^32 */
    int64_t r = (int64_t)(m - (uint64_t)s0 * (uint64_t)s0);          /* |r| < 2^45 */
    int64_t sm = s0 + (((r >> 16) * (int64_t)y) >> 47);
    if (sm < 0) sm = 0;
    if (sm > (int64_t)UINT32_MAX) sm = UINT32_MAX;
    uint32_t res = (uint32_t)((uint64_t)sm >> (sh >> 1));
    while ((uint64_t)res * res > x) res--;
    while (res < UINT32_MAX && ((uint64_t)res + 1) * ((uint64_t)res + 1) <= x) res++;
    return res;
}

uint32_t fm_isqrt32(uint32_t x)
{
    uint32_t res = 0;
    uint32_t bit = (uint32_t)1 << 30;
    while (bit > x) bit >>= 2;
    while (bit != 0) {
        if (x >= res + bit) {
            x -= res + bit;
            res = (res >> 1) + bit;
        } else {
            res >>= 1;
        }
        bit >>= 2;
    }
    return res;
}

unsigned fm_clz32(uint32_t x)
{
    if (x == 0) return 32;
#if defined(__GNUC__)
    return (unsigned)__builtin_clz(x);               /* one CLZ instruction on the M4 */
#else
    unsigned n = 0;
    if (!(x & 0xFFFF0000u)) { n += 16; x <<= 16; }
    if (!(x & 0xFF000000u)) { n += 8;  x <<= 8; }
    if (!(x & 0xF0000000u)) { n += 4;  x <<= 4; }
    if (!(x & 0xC0000000u)) { n += 2;  x <<= 2; }
    if (!(x & 0x80000000u)) { n += 1; }
    return n;
#endif
}

uint32_t fm_recip_q40(uint32_t x)
{
    if (x < 256u) x = 256u;                          /* keeps the result below 2^32 */
    unsigned n = fm_clz32(x);
    /* m = x * 2^n in [2^31, 2^32): the fraction m/2^32 in [0.5, 1) */
    uint32_t m = x << n;
    /* y ~= 2^62 / m, i.e. 1/(m/2^32) in Q30, range (2^30, 2^31]. Seed 48/17 - 32/17 f.
     * y stays in (0, 2^32) and |e| < 2^27, so 32-bit words with 32x32->64
     * multiplies give exactly the 64-bit arithmetic this was written in. */
    uint32_t y = 3031741621u - (uint32_t)(((uint64_t)2021161081u * m) >> 32);
    for (int k = 0; k < 3; k++) {
        /* e = 1 - f*y in Q30; y += y*e */
        int32_t fy = (int32_t)(((uint64_t)m * y) >> 32);           /* Q30 */
        int32_t e = ((int32_t)1 << 30) - fy;
        y = (uint32_t)((int64_t)y + (((int64_t)y * e) >> 30));
    }
    /* 2^40/x = y * 2^(n + 40 - 32 - 30) = y * 2^(n - 22) */
    int sh = (int)n - 22;
    uint64_t r = sh >= 0 ? (uint64_t)y << sh : (uint64_t)(y >> (unsigned)(-sh));
    return r > 0xFFFFFFFFu ? 0xFFFFFFFFu : (uint32_t)r;
}

uint32_t fm_wrap_u(int64_t x, uint32_t m)
{
    if (m == 0) return 0;
    /* Bring x into [0, 2^31 * m) range by adding/subtracting m * 2^k ladders. */
    int64_t mm = (int64_t)m;
    if (x < 0) {
        for (int k = 32; k >= 0; k--) {
            int64_t s = mm * ((int64_t)1 << k);
            if (x + s <= 0) x += s;
        }
        if (x < 0) x += mm;
    }
    for (int k = 32; k >= 0; k--) {
        int64_t s = mm * ((int64_t)1 << k);
        if (x >= s) x -= s;
    }
    return (uint32_t)x;
}

fm_scale_t fm_scale_make(uint64_t num, uint64_t den, unsigned pre)
{
    fm_scale_t s = { 0, 0 };
    if (num == 0 || den == 0 || den >= ((uint64_t)1 << 62)) return s;
    uint64_t q = num / den, r = num % den;
    int sh = (int)pre;
    /* too many integer bits: drop the low ones */
    while (q >= ((uint64_t)1 << 31)) { q >>= 1; sh--; r = 0; }
    /* too few: long division, one quotient bit at a time */
    while (q < ((uint64_t)1 << 30)) {
        r <<= 1;
        q <<= 1;
        if (r >= den) { r -= den; q |= 1; }
        sh++;
    }
    if (2 * r >= den) q++;                            /* round the last bit */
    if (q >= ((uint64_t)1 << 31)) { q >>= 1; sh--; }
    s.m = (int64_t)q;
    s.sh = sh;
    return s;
}

int32_t fm_scale_apply_general(int64_t x, const fm_scale_t *s, int delta)
{
    int n = s->sh - delta;
    /* Callers keep |x| < 2^32; clamp anyway so no input can overflow the
     * product (m < 2^31): the result then saturates like any other. */
    const int64_t xmax = ((int64_t)1 << 32) - 1;
    if (x > xmax) x = xmax;
    if (x < -xmax) x = -xmax;
    int64_t p = x * s->m;
    if (n <= 0) {
        /* a scale above 2^31 x 2^delta would be needed: saturate */
        int64_t lim = INT32_MAX;
        if (n < -31 || p > (lim >> -n) || p < -(lim >> -n)) return p >= 0 ? INT32_MAX : INT32_MIN;
        return (int32_t)(p * ((int64_t)1 << -n));
    }
    if (n > 62) return 0;
    return fm_rshift_round64(p, (unsigned)n);
}
