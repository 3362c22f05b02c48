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

uint32_t fm_isqrt64(uint64_t x)
{
    uint64_t res = 0;
    if (x == 0) return 0;
    /* start at the highest power of 4 <= x (saves the empty iterations) */
    uint32_t hi = (uint32_t)(x >> 32);
    unsigned lz = hi ? fm_clz32(hi) : 32 + fm_clz32((uint32_t)x);
    uint64_t bit = (uint64_t)1 << ((63 - lz) & ~1u);
    while (bit != 0) {
        if (x >= res + bit) {
            x -= res + bit;
            res = (res >> 1) + bit;
        } else {
            res >>= 1;
        }
        bit >>= 2;
    }
    return (uint32_t)res;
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
    unsigned n = 0;
    if (x == 0) return 32;
    if (!(x & 0xFFFF0000u)) { n += 16; x <<= 16; }
    if (!(x & 0xFF000000u)) { n += 8;  x <<= 8; }
    if (!(x & 0xF0000000u)) { n += 4;  x <<= 4; }
    if (!(x & 0xC0000000u)) { n += 2;  x <<= 2; }
    if (!(x & 0x80000000u)) { n += 1; }
    return n;
}

uint32_t fm_recip_q40(uint32_t x)
{
    if (x < 256u) x = 256u;                          /* keeps the result below 2^32 */
    unsigned n = fm_clz32(x);
    /* m = x * 2^n in [2^31, 2^32): the fraction m/2^32 in [0.5, 1) */
    uint64_t m = (uint64_t)x << n;
    /* y ~= 2^62 / m, i.e. 1/(m/2^32) in Q30, range (2^30, 2^31]. Seed 48/17 - 32/17 f. */
    int64_t y = (int64_t)3031741621LL - (int64_t)(((uint64_t)2021161081u * m) >> 32);
    for (int k = 0; k < 3; k++) {
        /* e = 1 - f*y in Q30; y += y*e */
        int64_t fy = (int64_t)((m * (uint64_t)y) >> 32);          /* Q30 */
        int64_t e = ((int64_t)1 << 30) - fy;
        y += (y * e) >> 30;
    }
    /* 2^40/x = y * 2^(n + 40 - 32 - 30) = y * 2^(n - 22) */
    int sh = (int)n - 22;
    uint64_t r = sh >= 0 ? (uint64_t)y << sh : (uint64_t)y >> (unsigned)(-sh);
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

int32_t fm_scale_apply(int64_t x, const fm_scale_t *s, int delta)
{
    /* Callers keep |x| < 2^32; clamp anyway so no input can overflow the
     * product (m < 2^31): the result then saturates like any other. */
    const int64_t xmax = ((int64_t)1 << 32) - 1;
    if (x > xmax) x = xmax;
    if (x < -xmax) x = -xmax;
    int64_t p = x * s->m;
    int n = s->sh - delta;
    if (n <= 0) {
        /* a scale above 2^31 x 2^delta would be needed: saturate */
        int64_t lim = INT32_MAX;
        if (n < -31 || p > (lim >> -n) || p < -(lim >> -n)) return p >= 0 ? INT32_MAX : INT32_MIN;
        return (int32_t)(p * ((int64_t)1 << -n));
    }
    if (n > 62) return 0;
    return fm_rshift_round64(p, (unsigned)n);
}
