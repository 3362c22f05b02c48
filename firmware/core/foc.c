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

void sd_clarke(int32_t ia, int32_t ib, int32_t *alpha, int32_t *beta)
{
    /* ia + ib + ic = 0: alpha = ia, beta = (ia + 2 ib)/sqrt(3) */
    *alpha = ia;
    *beta = fm_rshift_round64(((int64_t)ia + 2 * (int64_t)ib) * INV_SQRT3_Q16, 16);
}

/* Park and inverse Park on a precomputed sin/cos pair (Q15): the FOC step
 * evaluates the trigonometry once per tick. */
static void park_sc(int64_t alpha, int64_t beta, int64_t s, int64_t c, int32_t *d, int32_t *q)
{
    *d = fm_rshift_round64(alpha * c + beta * s, 15);
    *q = fm_rshift_round64(beta * c - alpha * s, 15);
}

static void inv_park_sc(int64_t d, int64_t q, int64_t s, int64_t c, int32_t *alpha, int32_t *beta)
{
    *alpha = fm_rshift_round64(d * c - q * s, 15);
    *beta = fm_rshift_round64(d * s + q * c, 15);
}

void sd_park(int32_t alpha, int32_t beta, uint16_t theta, int32_t *d, int32_t *q)
{
    park_sc(alpha, beta, fm_sin_q15(theta), fm_cos_q15(theta), d, q);
}

void sd_inv_park(int32_t d, int32_t q, uint16_t theta, int32_t *alpha, int32_t *beta)
{
    inv_park_sc(d, q, fm_sin_q15(theta), fm_cos_q15(theta), alpha, beta);
}

void sd_svpwm(int32_t valpha_mv, int32_t vbeta_mv, uint32_t inv_vbus_q40, uint16_t duty_q15[3])
{
    int64_t va = valpha_mv;
    int64_t bb = fm_rshift_round64((int64_t)vbeta_mv * SQRT3_2_Q16, 16);
    int64_t vb = -(va >> 1) + bb;
    int64_t vc = -(va >> 1) - bb;
    int64_t mx = va > vb ? va : vb, mn = va < vb ? va : vb;
    if (vc > mx) mx = vc;
    if (vc < mn) mn = vc;
    int64_t off = -((mx + mn) >> 1);        /* zero-sequence injection centres the vector */
    int64_t v[3] = { va + off, vb + off, vc + off };
    for (int k = 0; k < 3; k++) {
        /* duty = 1/2 + v / vbus in Q15: v * 2^40/vbus / 2^25 */
        int64_t dq = 16384 + ((v[k] * (int64_t)inv_vbus_q40 + ((int64_t)1 << 24)) >> 25);
        duty_q15[k] = (uint16_t)fm_clamp64(dq, 0, 32768);
    }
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
    int64_t s = fm_sin_q15(theta_e), c = fm_cos_q15(theta_e);
    sd_clarke(ia_ma, ib_ma, &f->ialpha_ma, &f->ibeta_ma);
    park_sc(f->ialpha_ma, f->ibeta_ma, s, c, &f->id_ma, &f->iq_ma);

    int32_t vmax = vbus_mv > 0 ? fm_mul_q16(vbus_mv, SD_FOC_VMAX_PER_VBUS_Q16) : 0;
    f->vd_mv = sd_pi_step(&f->pi_d, fm_sub_sat(id_ref_ma, f->id_ma), -vmax, vmax);
    int32_t vq_max;
    sd_circle_limits(f->vd_mv, vmax, &vq_max);
    f->vq_mv = sd_pi_step(&f->pi_q, fm_sub_sat(iq_ref_ma, f->iq_ma), -vq_max, vq_max);

    inv_park_sc(f->vd_mv, f->vq_mv, s, c, &f->valpha_mv, &f->vbeta_mv);
    sd_svpwm(f->valpha_mv, f->vbeta_mv, inv_vbus_q40, f->duty_q15);
}
