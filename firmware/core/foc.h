/* Field-oriented current loop with id = 0 (paper eqs. 21-25): Clarke, Park,
 * PI on id and iq with anti-windup, output clamped to the voltage circle
 * (d axis first), inverse Park, space-vector PWM (min-max zero-sequence
 * injection, which gives the same duties as sector-based SVPWM).
 *
 * Units: currents mA, voltages mV, angles turn16 (65536 = 2 pi), duties Q15
 * (32768 = 100 %). Transforms are amplitude-invariant. No division. */
#ifndef SD_FOC_H
#define SD_FOC_H

#include <stdint.h>
#include "pi.h"

/* Usable voltage-vector amplitude as a fraction of vbus, Q16: 0.96/sqrt(3)
 * (the SVPWM linear range vbus/sqrt(3) less 4 % for dead time and sampling). */
#define SD_FOC_VMAX_PER_VBUS_Q16 36323

typedef struct sd_foc {
    sd_pi_t pi_d;
    sd_pi_t pi_q;
    int32_t ialpha_ma, ibeta_ma;
    int32_t id_ma, iq_ma;
    int32_t vd_mv, vq_mv;
    int32_t valpha_mv, vbeta_mv;
    uint16_t duty_q15[3];
} sd_foc_t;

void sd_foc_init(sd_foc_t *f, int32_t kp_q16, int32_t ki_q16, uint32_t dt_us);
void sd_foc_reset(sd_foc_t *f);
/* One current-loop step. inv_vbus_q40 = 2^40 / vbus_mv (fm_recip_q40). */
void sd_foc_step(sd_foc_t *f, int32_t ia_ma, int32_t ib_ma, uint16_t theta_e,
                 int32_t vbus_mv, uint32_t inv_vbus_q40,
                 int32_t id_ref_ma, int32_t iq_ref_ma);

/* The transforms, exposed for tests and the host library. */
void sd_clarke(int32_t ia, int32_t ib, int32_t *alpha, int32_t *beta);
void sd_park(int32_t alpha, int32_t beta, uint16_t theta, int32_t *d, int32_t *q);
void sd_inv_park(int32_t d, int32_t q, uint16_t theta, int32_t *alpha, int32_t *beta);
/* sin and cos of a turn16 angle in one call (Q15): equal to fm_sin_q15 and
 * fm_cos_q15, one quadrant decode instead of two calls. */
void sd_sincos_q15(uint16_t theta, int32_t *s, int32_t *c);
/* Duties Q15 in [0, 32768] from the stator voltage vector. */
void sd_svpwm(int32_t valpha_mv, int32_t vbeta_mv, uint32_t inv_vbus_q40, uint16_t duty_q15[3]);
/* Clamp (vd, vq) to the circle of radius vmax, keeping vd first. */
void sd_circle_limits(int32_t vd_mv, int32_t vmax_mv, int32_t *vq_max_mv);

#endif
