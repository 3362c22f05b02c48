/* Encoder plausibility while the power stage is on (issue 10): is the counter
 * still telling the truth about the rotor?
 *
 *   back-EMF rule   the FOC's own voltages, less the motor model's R i, L di/dt
 *                   and omega L i terms at the encoder's speed, leave the back-EMF
 *                   the rotor really makes; it must match omega_e psi at the
 *                   encoder's speed (vector difference, in the encoder's dq frame)
 *                   within window_mv + |omega_e psi| / 4, or for no longer than
 *                   time_us. A frozen counter reads omega = 0 while the rotor turns:
 *                   the whole back-EMF is left over. A held leg under load has
 *                   v = R i and no EMF; a reversal moves L di/dt, which the model
 *                   takes out, and the window time rides over the current loop's
 *                   transients (docs/reliability.md, "Encoder plausibility").
 *   jump rule       counts moved in one speed period may change from one period
 *                   to the next by at most jump_counts: more is an acceleration
 *                   the rotor cannot make (an electrical glitch or a counter jump).
 *
 * Division-free per step: sd_encp_config makes the scale factors. Units in names:
 * mV, mA, mrad/s (mechanical), counts. */
#ifndef SD_ENCPLAUS_H
#define SD_ENCPLAUS_H

#include <stdint.h>
#include "fixmath.h"

typedef struct sd_encp_cfg {
    uint32_t r_mohm;          /* phase resistance, mOhm */
    uint32_t l_uh;            /* phase inductance (Ld = Lq), uH */
    uint32_t flux_uwb;        /* permanent-magnet flux linkage psi_f, uWb (uV s per electrical rad) */
    uint32_t pole_pairs;
    uint32_t window_mv;       /* residual allowed beyond |omega_e psi| / 4; 0 disables the EMF rule */
    uint32_t time_us;         /* the residual may stay above the window this long */
    uint32_t jump_counts;     /* largest change of the counts per speed period; 0 disables */
    uint32_t dt_us;           /* speed period */
} sd_encp_cfg_t;

typedef struct sd_encp {
    fm_scale_t r_mv_per_ma;        /* R */
    fm_scale_t xl_mohm_per_mrad_s; /* omega_e L per motor speed: pole_pairs L */
    fm_scale_t mv_per_mohm_ma;     /* 1/1000 */
    fm_scale_t emf_mv_per_mrad_s;  /* pole_pairs psi */
    fm_scale_t ldidt_mv_per_ma;    /* L / dt */
    uint32_t window_mv, time_us, jump_counts, dt_us;
    int32_t  id_prev_ma, iq_prev_ma;
    int32_t  dc_prev;              /* counts moved in the previous speed period */
    uint32_t over_us;              /* time the residual has been above the window */
    int32_t  res_mv;               /* last residual (magnitude), mV */
    int32_t  res_peak_mv;          /* largest residual since sd_encp_reset */
    uint8_t  primed;               /* previous currents valid */
    uint8_t  dc_primed;            /* dc_prev valid */
} sd_encp_t;

/* What a step found (the drive latches SD_FAULT_ENCODER with cm_error for it). */
enum { SD_ENCP_OK = 0, SD_ENCP_EMF = 1, SD_ENCP_JUMP = 2 };

void sd_encp_config(sd_encp_t *p, const sd_encp_cfg_t *c);
/* Forget the history (power stage switched on, loops restarted); keeps the peak. */
void sd_encp_reset(sd_encp_t *p);
/* Jump rule, every speed period (power on or off): dc = counts moved in it. */
int  sd_encp_counts(sd_encp_t *p, int32_t dc);
/* Back-EMF rule, every speed period with the current loop closed on the encoder:
 * speed from the encoder, the currents just measured, the voltages the FOC applied
 * over the last PWM period. */
int  sd_encp_emf(sd_encp_t *p, int32_t speed_mrad_s, int32_t id_ma, int32_t iq_ma, int32_t vd_mv, int32_t vq_mv);

#endif
