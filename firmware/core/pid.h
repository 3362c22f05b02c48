/* Position PID on motor angle (the paper's baseline, section 4.1).
 *
 * Units: e = r - y in rad, Q16.16; output speed reference in rad/s, Q16.16.
 * Discrete form at period T (positional, backward Euler, filtered derivative):
 *   d_k = beta d_{k-1} + (1 - beta) (e_k - e_{k-1}) / T,   beta = Tf / (Tf + T)
 *   I_k = I_{k-1} + Ki T e_k     (frozen while u is clamped in the same direction,
 *                                 and bounded to +-u_max)
 *   u_k = clamp(Kp e_k + I_k + Kd d_k, -u_max, u_max)
 * The derivative filter (Tf = pid_d_filter_us) keeps the loop stable at a
 * 1 kHz position rate: without it, Kd = 7.5 on a speed-commanded axis gives a
 * discrete pole near -Kd (unstable); see docs/fixed-point.md. */
#ifndef SD_PID_H
#define SD_PID_H

#include <stdint.h>

typedef struct sd_pid {
    int32_t kp_q16, ki_q16, kd_q16;  /* gains: (rad/s)/rad, (rad/s)/(rad s), (rad/s)/(rad/s) */
    int64_t t_q32;                   /* T in s, Q32 */
    int32_t fs_q8;                   /* 1/T in Hz, Q24.8 */
    int32_t beta_q16;                /* derivative filter pole */
    int32_t e1_q16;                  /* e_{k-1} */
    int32_t d_q16;                   /* filtered de/dt, rad/s Q16 */
    int64_t integ_q32;               /* I, rad/s in Q32 */
    int32_t u_q16;
    uint8_t saturated;
    uint8_t primed;                  /* stepped at least once */
} sd_pid_t;

void    sd_pid_init(sd_pid_t *p, int32_t kp_q16, int32_t ki_q16, int32_t kd_q16,
                    uint32_t dt_us, uint32_t d_filter_us);
void    sd_pid_reset(sd_pid_t *p);
int32_t sd_pid_step(sd_pid_t *p, int32_t e_q16, int32_t u_max_q16);

/* Helpers shared with bppid.c: 1/T in Q8 and the filter pole beta in Q16. */
int32_t sd_rate_q8(uint32_t dt_us);
int32_t sd_dfilter_beta_q16(uint32_t dt_us, uint32_t d_filter_us);
/* d = beta d + (1 - beta) * de * fs; returns the new d (rad/s Q16). */
int32_t sd_dfilter_step(int32_t d_q16, int32_t de_q16, int32_t fs_q8, int32_t beta_q16);

#endif
