#include "foc.h"
#include "fixmath.h"

#define INV_SQRT3_Q16  37837   /* 1/sqrt(3) */
#define SQRT3_2_Q16    56756   /* sqrt(3)/2 */

void sd_foc_init(sd_foc_t *f, int32_t kp_q16, int32_t ki_q16, uint32_t dt_us)
{
    sd_pi_init(&f->pi_d, kp_q16, ki_q16, dt_us);
    sd_pi_init(&f->pi_q, kp_q16, ki_q16, dt_us);
    sd_foc_reset(f);
}

void sd_foc_reset(sd_foc_t *f)
{
    sd_pi_reset(&f->pi_d);
    sd_pi_reset(&f->pi_q);
    f->ialpha_ma = f->ibeta_ma = 0;
    f->id_ma = f->iq_ma = 0;
    f->vd_mv = f->vq_mv = 0;
    f->valpha_mv = f->vbeta_mv = 0;
    f->duty_q15[0] = f->duty_q15[1] = f->duty_q15[2] = 16384;
}

/* Inputs inside +-2^29 (all real currents and voltages, by orders of
 * magnitude) take 32-bit paths with 32x32->64 multiplies and no saturation
 * (none can occur there); anything larger takes the general 64-bit form.
 * Both give the same result wherever both are defined. */
#define FOC_FAST_LIM ((int32_t)1 << 29)
/* The general forms stay out of line: inlined, the compiler shares their
 * 64-bit operands with the fast paths and loses the 32x32->64 multiplies. */
static inline int fits29(int32_t v) { return v > -FOC_FAST_LIM && v < FOC_FAST_LIM; }

/* (p + 2^(n-1)) >> n, n in 1..31, for a result the caller knows fits in
 * int32. Assembled from the two 32-bit words so the compiler sees a plain
 * int32 (and keeps using 32x32->64 multiplies on it downstream). */
static inline int32_t rnd_shift(int64_t p, unsigned n)
{
    int64_t q = p + ((int64_t)1 << (n - 1));
    uint32_t lo = (uint32_t)q, hi = (uint32_t)(q >> 32);
    return (int32_t)((lo >> n) | (hi << (32 - n)));
}

FM_NOINLINE static int32_t clarke_beta_general(int32_t ia, int32_t ib)
{
    return fm_rshift_round64(((int64_t)ia + 2 * (int64_t)ib) * INV_SQRT3_Q16, 16);
}

static inline void clarke(int32_t ia, int32_t ib, int32_t *alpha, int32_t *beta)
{
    /* ia + ib + ic = 0: alpha = ia, beta = (ia + 2 ib)/sqrt(3) */
    *alpha = ia;
    if (fits29(ia) && fits29(ib))
        *beta = rnd_shift((int64_t)(ia + 2 * ib) * INV_SQRT3_Q16, 16);
    else
        *beta = clarke_beta_general(ia, ib);
}

void sd_clarke(int32_t ia, int32_t ib, int32_t *alpha, int32_t *beta)
{
    clarke(ia, ib, alpha, beta);
}

/* Park and inverse Park on a precomputed sin/cos pair (Q15, |s|, |c| <= 32767):
 * the FOC step evaluates the trigonometry once per tick. With both inputs
 * inside +-2^29 the sums stay below 2^45 and the results below 2^30; the
 * general forms are kept out of line so the fast ones inline. */
FM_NOINLINE static void park_general(int32_t alpha, int32_t beta, int32_t s, int32_t c, int32_t *d, int32_t *q)
{
    *d = fm_rshift_round64((int64_t)alpha * c + (int64_t)beta * s, 15);
    *q = fm_rshift_round64((int64_t)beta * c - (int64_t)alpha * s, 15);
}

FM_NOINLINE static void inv_park_general(int32_t d, int32_t q, int32_t s, int32_t c, int32_t *alpha, int32_t *beta)
{
    *alpha = fm_rshift_round64((int64_t)d * c - (int64_t)q * s, 15);
    *beta = fm_rshift_round64((int64_t)d * s + (int64_t)q * c, 15);
}

static inline void park_sc(int32_t alpha, int32_t beta, int32_t s, int32_t c, int32_t *d, int32_t *q)
{
    if (fits29(alpha) && fits29(beta)) {
        *d = rnd_shift((int64_t)alpha * c + (int64_t)beta * s, 15);
        *q = rnd_shift((int64_t)beta * c - (int64_t)alpha * s, 15);
    } else {
        park_general(alpha, beta, s, c, d, q);
    }
}

static inline void inv_park_sc(int32_t d, int32_t q, int32_t s, int32_t c, int32_t *alpha, int32_t *beta)
{
    if (fits29(d) && fits29(q)) {
        *alpha = rnd_shift((int64_t)d * c - (int64_t)q * s, 15);
        *beta = rnd_shift((int64_t)d * s + (int64_t)q * c, 15);
    } else {
        inv_park_general(d, q, s, c, alpha, beta);
    }
}

/* sin and cos together: one quadrant decode, two table interpolations;
 * the same values as fm_sin_q15(theta) and fm_cos_q15(theta). */
static inline void sincos_q15(uint16_t theta, int32_t *s, int32_t *c)
{
    unsigned quad = (unsigned)theta >> 14;
    uint32_t x0 = (uint32_t)theta & 0x3FFFu;
    /* cos(theta) = sin(theta + 1/4 turn): the next quadrant, mirrored the other way */
    uint32_t xs = (quad & 1u) ? 0x4000u - x0 : x0;
    uint32_t xc = (quad & 1u) ? x0 : 0x4000u - x0;
    uint32_t is = xs >> 6, ic = xc >> 6;
    int32_t fs = (int32_t)(xs & 63u), fc = (int32_t)(xc & 63u);
    int32_t as = fm_sin_tab_q15[is], ac = fm_sin_tab_q15[ic];
    int32_t vs = as + (((fm_sin_tab_q15[is + 1] - as) * fs + 32) >> 6);
    int32_t vc = ac + (((fm_sin_tab_q15[ic + 1] - ac) * fc + 32) >> 6);
    *s = (quad & 2u) ? -vs : vs;
    *c = ((quad + 1u) & 2u) ? -vc : vc;
}

void sd_sincos_q15(uint16_t theta, int32_t *s, int32_t *c)
{
    sincos_q15(theta, s, c);
}

void sd_park(int32_t alpha, int32_t beta, uint16_t theta, int32_t *d, int32_t *q)
{
    int32_t s, c;
    sincos_q15(theta, &s, &c);
    park_sc(alpha, beta, s, c, d, q);
}

void sd_inv_park(int32_t d, int32_t q, uint16_t theta, int32_t *alpha, int32_t *beta)
{
    int32_t s, c;
    sincos_q15(theta, &s, &c);
    inv_park_sc(d, q, s, c, alpha, beta);
}

/* duty = 1/2 + v / vbus in Q15: v * 2^40/vbus / 2^25, clamped to [0, 32768] */
static inline uint16_t duty_of(int64_t v, uint32_t inv_vbus_q40)
{
    int64_t dq = 16384 + ((v * (int64_t)inv_vbus_q40 + ((int64_t)1 << 24)) >> 25);
    return (uint16_t)fm_clamp64(dq, 0, 32768);
}

/* The same duty for inv_vbus_q40 < 2^24 (vbus > 65.5 V) and |v| < 2^31:
 * with k = inv * 2^7, (v k + 2^31) >> 32 = (v inv + 2^24) >> 25 exactly,
 * the high word of one 32x32->64 multiply, and it fits in 32 bits. */
static inline uint16_t duty_of32(int32_t v, int32_t k)
{
    int32_t r = (int32_t)(((int64_t)v * k + 0x80000000LL) >> 32);
    if (r <= -16384) return 0;
    if (r >= 16384) return 32768;
    return (uint16_t)(16384 + r);
}

FM_NOINLINE static void svpwm_general(int32_t valpha_mv, int32_t vbeta_mv, uint32_t inv_vbus_q40, uint16_t duty_q15[3])
{
    int64_t va = valpha_mv;
    int64_t bb = fm_rshift_round64((int64_t)vbeta_mv * SQRT3_2_Q16, 16);
    int64_t vb = -(va >> 1) + bb;
    int64_t vc = -(va >> 1) - bb;
    int64_t mx = va > vb ? va : vb, mn = va < vb ? va : vb;
    if (vc > mx) mx = vc;
    if (vc < mn) mn = vc;
    int64_t off = -((mx + mn) >> 1);
    duty_q15[0] = duty_of(va + off, inv_vbus_q40);
    duty_q15[1] = duty_of(vb + off, inv_vbus_q40);
    duty_q15[2] = duty_of(vc + off, inv_vbus_q40);
}

void sd_svpwm(int32_t valpha_mv, int32_t vbeta_mv, uint32_t inv_vbus_q40, uint16_t duty_q15[3])
{
    if (fits29(valpha_mv) && fits29(vbeta_mv) && inv_vbus_q40 < (1u << 24)) {
        /* |va|, |vb|, |vc| < 1.5 * 2^29 and the offset below that: 32 bits */
        int32_t va = valpha_mv;
        int32_t bb = rnd_shift((int64_t)vbeta_mv * SQRT3_2_Q16, 16);
        int32_t vb = -(va >> 1) + bb;
        int32_t vc = -(va >> 1) - bb;
        int32_t mx = va > vb ? va : vb, mn = va < vb ? va : vb;
        if (vc > mx) mx = vc;
        if (vc < mn) mn = vc;
        int32_t off = -((mx + mn) >> 1);    /* zero-sequence injection centres the vector */
        int32_t k = (int32_t)(inv_vbus_q40 << 7);
        duty_q15[0] = duty_of32(va + off, k);
        duty_q15[1] = duty_of32(vb + off, k);
        duty_q15[2] = duty_of32(vc + off, k);
        return;
    }
    svpwm_general(valpha_mv, vbeta_mv, inv_vbus_q40, duty_q15);
}

void sd_circle_limits(int32_t vd_mv, int32_t vmax_mv, int32_t *vq_max_mv)
{
    int64_t r2 = (int64_t)vmax_mv * vmax_mv - (int64_t)vd_mv * vd_mv;
    *vq_max_mv = r2 > 0 ? (int32_t)fm_isqrt64((uint64_t)r2) : 0;
}

void sd_foc_step(sd_foc_t *f, int32_t ia_ma, int32_t ib_ma, uint16_t theta_e,
                 int32_t vbus_mv, uint32_t inv_vbus_q40,
                 int32_t id_ref_ma, int32_t iq_ref_ma)
{
    int32_t s, c;
    sincos_q15(theta_e, &s, &c);
    clarke(ia_ma, ib_ma, &f->ialpha_ma, &f->ibeta_ma);
    park_sc(f->ialpha_ma, f->ibeta_ma, s, c, &f->id_ma, &f->iq_ma);

    int32_t vmax = vbus_mv > 0 ? fm_mul_q16(vbus_mv, SD_FOC_VMAX_PER_VBUS_Q16) : 0;
    f->vd_mv = sd_pi_step(&f->pi_d, fm_sub_sat(id_ref_ma, f->id_ma), -vmax, vmax);
    /* q axis inside the circle: |vq| <= floor(sqrt(vmax^2 - vd^2)), the same
     * limit as sd_circle_limits, compared on squares unless it binds */
    int64_t r2 = (int64_t)vmax * vmax - (int64_t)f->vd_mv * f->vd_mv;
    f->vq_mv = sd_pi_step_circle(&f->pi_q, fm_sub_sat(iq_ref_ma, f->iq_ma), r2);

    inv_park_sc(f->vd_mv, f->vq_mv, s, c, &f->valpha_mv, &f->vbeta_mv);
    sd_svpwm(f->valpha_mv, f->vbeta_mv, inv_vbus_q40, f->duty_q15);
}
