/* Fixed-point helpers: saturating arithmetic, sin/cos, sqrt, tanh, the
 * BP-PID output function g(x) = (1 + tanh x)/2, and a division-free
 * reciprocal. Integer only; no state; the two tables are const (flash).
 *
 * Conventions: Qm.n means n fractional bits in an int32_t. Right shifts of
 * negative values are arithmetic (gcc/clang/arm-none-eabi-gcc guarantee it);
 * left shifts of negative values are never used (multiply instead).
 * Angles are uint16_t "turn16": 65536 = 2 pi, wrapping naturally.
 * Max errors (measured by tests/unit/core/test_fixmath.c, documented in
 * docs/fixed-point.md): sin/cos <= 2 LSB Q15, tanh <= 2 LSB Q16,
 * g <= 1.25 LSB Q16, isqrt exact floor, recip <= 1 LSB + 2^-29 relative. */
#ifndef SD_FIXMATH_H
#define SD_FIXMATH_H

#include <stdint.h>

#define FM_SIN_TAB_LEN  258
#define FM_TANH_TAB_LEN 1026
#define FM_Q15_ONE      32768
#define FM_Q16_ONE      65536
#define FM_Q24_ONE      16777216

/* Keeps a rarely taken general path out of line (a compiler hint only). */
#if defined(__GNUC__)
#define FM_NOINLINE __attribute__((noinline))
#else
#define FM_NOINLINE
#endif

extern const int16_t fm_sin_tab_q15[FM_SIN_TAB_LEN];
extern const int32_t fm_tanh_tab_q16[FM_TANH_TAB_LEN];

static inline int32_t fm_sat32(int64_t x)
{
    if (x > INT32_MAX) return INT32_MAX;
    if (x < INT32_MIN) return INT32_MIN;
    return (int32_t)x;
}

static inline int32_t fm_clamp32(int32_t x, int32_t lo, int32_t hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

static inline int64_t fm_clamp64(int64_t x, int64_t lo, int64_t hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

static inline int32_t fm_add_sat(int32_t a, int32_t b) { return fm_sat32((int64_t)a + b); }
static inline int32_t fm_sub_sat(int32_t a, int32_t b) { return fm_sat32((int64_t)a - b); }

/* Saturating |x| (|INT32_MIN| -> INT32_MAX). */
static inline int32_t fm_abs_sat(int32_t x) { return x == INT32_MIN ? INT32_MAX : (x < 0 ? -x : x); }

/* (a * b) >> n with round-half-up, saturated; n in 1..62. */
static inline int32_t fm_mul_qn(int32_t a, int32_t b, unsigned n)
{
    return fm_sat32(((int64_t)a * b + ((int64_t)1 << (n - 1))) >> n);
}

static inline int32_t fm_mul_q15(int32_t a, int32_t b) { return fm_mul_qn(a, b, 15); }
static inline int32_t fm_mul_q16(int32_t a, int32_t b) { return fm_mul_qn(a, b, 16); }
static inline int32_t fm_mul_q24(int32_t a, int32_t b) { return fm_mul_qn(a, b, 24); }

/* 64-bit x >> n with round-half-up, saturated to int32; n in 1..62. */
static inline int32_t fm_rshift_round64(int64_t x, unsigned n)
{
    /* x + half can only overflow for |x| near 2^63, far beyond any use here. */
    return fm_sat32((x + ((int64_t)1 << (n - 1))) >> n);
}

/* sin/cos of a turn16 angle, Q15 in [-32767, 32767]. */
int32_t fm_sin_q15(uint16_t angle);
int32_t fm_cos_q15(uint16_t angle);

/* tanh(x): x Q16, result Q16 in [-65536, 65536]. */
int32_t fm_tanh_q16(int32_t x_q16);
/* g(x) = (1 + tanh x)/2: x Q16, result Q16 in [0, 65536]. */
int32_t fm_g_q16(int32_t x_q16);

/* floor(sqrt(x)). */
uint32_t fm_isqrt32(uint32_t x);
uint32_t fm_isqrt64(uint64_t x);

/* Number of leading zero bits of x (32 for x = 0). */
unsigned fm_clz32(uint32_t x);

/* Division-free reciprocal: returns r with r ~= 2^40 / x for x >= 256
 * (r < 2^32). Newton-Raphson, three iterations from a linear seed. */
uint32_t fm_recip_q40(uint32_t x);

/* x mod m into [0, m) for m in 1..2^30, without division (a shift ladder). */
uint32_t fm_wrap_u(int64_t x, uint32_t m);

/* A conversion factor m / 2^sh with m normalised to [2^30, 2^31) (31-bit
 * relative precision whatever the magnitude). Built at configuration time
 * (divides), applied per tick with one multiply and a shift. */
typedef struct fm_scale {
    int64_t m;
    int32_t sh;
} fm_scale_t;

/* num / (den * 2^pre); num, den > 0 (den < 2^62). A zero num or den gives 0. */
fm_scale_t fm_scale_make(uint64_t num, uint64_t den, unsigned pre);
/* round(x * scale * 2^delta), saturated to int32 (x itself is clamped to
 * |x| < 2^32 first, so any input is defined). */
int32_t fm_scale_apply_general(int64_t x, const fm_scale_t *s, int delta);

/* fm_rshift_round64(p, n) for |p| <= 2^62, n in 1..62, on 32-bit words
 * (a general 64-bit variable shift is ~25 Thumb-2 instructions). */
static inline int32_t fm_rshift_round_s62(int64_t p, unsigned n)
{
    int32_t hi = (int32_t)(p >> 32);
    if (n >= 32) {
        /* the low word cannot change floor((p + 2^(n-1)) / 2^n) except
         * through the rounding bit at n = 32; |hi| <= 2^30: no overflow */
        if (n == 32) return hi + (int32_t)((uint32_t)p >> 31);
        return (hi + ((int32_t)1 << (n - 33))) >> (n - 32);
    }
    int64_t q = p + (int64_t)((uint32_t)1 << (n - 1));
    uint32_t lo = (uint32_t)q;
    hi = (int32_t)(q >> 32);
    uint32_t r = (lo >> n) | ((uint32_t)hi << (32 - n));
    /* fits in int32 iff the bits above 32 are the sign extension of r */
    if ((hi >> n) != ((int32_t)r >> 31)) return hi < 0 ? INT32_MIN : INT32_MAX;
    return (int32_t)r;
}

/* Inline per-tick case (x and m in int32, a right shift): one 32x32->64
 * multiply (SMULL) and the rounding shift, the same result as the general
 * function, which takes every other case. */
static inline int32_t fm_scale_apply(int64_t x, const fm_scale_t *s, int delta)
{
    int n = s->sh - delta;
    if (x == (int32_t)x && s->m == (int32_t)s->m && n > 0 && n <= 62)
        return fm_rshift_round_s62((int64_t)(int32_t)x * (int32_t)s->m, (unsigned)n);
    return fm_scale_apply_general(x, s, delta);
}

#endif
