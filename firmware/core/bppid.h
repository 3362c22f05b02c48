/* BP-PID (paper eqs. 26-43): a 3-5-3 back-propagation network tunes Kp, Ki, Kd
 * of an incremental PID online.
 *
 * Inputs O1 = [r/R_N, y/R_N, e/E_N, 1] (r, y, e motor angle in rad; R_N = 100 rad,
 * E_N = 1 rad; each clamped to +-4; the constant 1 is the bias). Hidden layer:
 * 5 tanh neurons. Output layer: 3 neurons with g(x) = (1 + tanh x)/2, scaled:
 * Kp = g(net_1) * kp_scale, Ki = g(net_2) * ki_scale, Kd = g(net_3) * kd_scale.
 * With small initial output weights the initial gains sit at half the scales
 * (g ~ 0.5); the drive's default scales (1.5, 1.5, 1 x the PID's) bound the
 * gains in a box whose corner is a stable loop (drive.c).
 *
 * Incremental PID at period T with the filtered derivative d of pid.h, written
 * so that the accumulated output stays consistent when the gains change:
 *   a_k = a_{k-1} + (Kp_k e_k - Kp_{k-1} e_{k-1}) + Ki_k T e_k + (Kd_k d_k - Kd_{k-1} d_{k-1})
 *   u_k = clamp(a_k, +-u_max)
 * With constant gains the increment is the paper's Kp de + Ki T e + Kd dd; with
 * gains that move every step, a_k stays Kp_k e_k + sum(Ki_j T e_j) + Kd_k d_k
 * (the plain form accumulates sum(Kp_j de_j), which drifts from Kp_k e_k into a
 * lasting offset). The clamp acts on the output, not on the state a (clamping
 * the state dropped integral at every saturation); anti-windup as in pid.c: the
 * Ki T e term is skipped while a is at/over the clamp in e's direction; a is
 * bounded to +-2^14 rad/s. Gain scales are clamped to [0, 4096].
 * Learning (after u_k) on the normalised error e/E_N and command u/U_N (U_N = 100
 * rad/s), E = (e/E_N)^2/2, plant sign s (see below):
 *   delta3_l = e_k/E_N * s * du/dK_l * scale_l/U_N * g'(net3_l),   g' = 2 g (1 - g)
 *   dw3_li   = alpha dw3_li + eta delta3_l O2_i
 *   delta2_i = (1 - O2_i^2) sum_l delta3_l w3_li           (old w3)
 *   dw2_ij   = alpha dw2_ij + eta delta2_i O1_j
 * (g = (1 + tanh x)/2 has g' = (1 - tanh^2)/2 = 2 g (1 - g).) Two choices, set by
 * sd_bppid_set_form (drive: 0x2002:7 and :8):
 *   gradient du/dK: SD_BP_GRAD_CONSISTENT [e_k, T e_k, d_k], the sensitivity of
 *     the implemented gain-consistent law (a_k = Kp_k e_k + sum Ki T e + Kd_k d_k);
 *     SD_BP_GRAD_PAPER [e_k - e_{k-1}, T e_k, d_k - d_{k-1}], the paper's, which
 *     belongs to the plain incremental law (u_k = u_{k-1} + Kp de + Ki T e + Kd dd).
 *   plant sign s = sgn(dy/du): SD_BP_SIGN_KNOWN +1 (the loop commands speed, so
 *     y is the integral of u: dy/du > 0 always); SD_BP_SIGN_PAPER
 *     sgn(y_k - y_{k-1}) * sgn(u_k - u_{k-1}) (eq. 39, flips every quarter wave).
 * The paper's form is PAPER + PAPER; the defaults are SD_BP_GRAD_DEFAULT and
 * SD_BP_SIGN_DEFAULT (docs/emulator.md, "BP-PID", has the measurements).
 * Network arithmetic in Q8.24 (weights clamped to +-64). Weights from a
 * xorshift32 generator seeded with bp_seed: w2 uniform in [-0.5, 0.5),
 * w3 uniform in [-0.125, 0.125). */
#ifndef SD_BPPID_H
#define SD_BPPID_H

#include <stdint.h>

#define SD_BP_NIN  4   /* r, y, e, bias */
#define SD_BP_NHID 5
#define SD_BP_NOUT 3

typedef enum sd_bp_grad { SD_BP_GRAD_CONSISTENT = 0, SD_BP_GRAD_PAPER = 1 } sd_bp_grad_t;
typedef enum sd_bp_sign { SD_BP_SIGN_KNOWN = 0, SD_BP_SIGN_PAPER = 1 } sd_bp_sign_t;
#define SD_BP_GRAD_DEFAULT SD_BP_GRAD_CONSISTENT
#define SD_BP_SIGN_DEFAULT SD_BP_SIGN_KNOWN

typedef struct sd_bppid {
    int32_t w2_q24[SD_BP_NHID][SD_BP_NIN];
    int32_t dw2_q24[SD_BP_NHID][SD_BP_NIN];
    int32_t w3_q24[SD_BP_NOUT][SD_BP_NHID];
    int32_t dw3_q24[SD_BP_NOUT][SD_BP_NHID];
    int32_t o2_q24[SD_BP_NHID];          /* last hidden outputs */
    int32_t g_q16[SD_BP_NOUT];           /* last output-layer g() values */
    int32_t k_q16[SD_BP_NOUT];           /* live Kp, Ki, Kd (Q16.16) */
    int32_t scale_q16[SD_BP_NOUT];
    int32_t scale_n_q16[SD_BP_NOUT];     /* scale / U_N, for the learning signal */
    int32_t eta_q24, alpha_q24;
    int64_t t_q32;                       /* T in s, Q32 */
    int32_t fs_q8, beta_q16;             /* derivative filter (pid.h) */
    int32_t e1_q16, d_q16, d1_q16;
    int32_t y1_q16;
    int32_t u_q16;                       /* u_{k-1} (clamped output) */
    int32_t acc_q16;                     /* accumulated incremental sum (unclamped state) */
    uint32_t seed;
    uint8_t primed;                      /* y_{k-1} valid */
    uint8_t learn;                       /* 1 = update weights (default) */
    uint8_t grad;                        /* sd_bp_grad_t */
    uint8_t sign;                        /* sd_bp_sign_t */
} sd_bppid_t;

void    sd_bppid_init(sd_bppid_t *b, const int32_t scale_q16[3], int32_t eta_q16, int32_t alpha_q16,
                      uint32_t seed, uint32_t dt_us, uint32_t d_filter_us);
/* Gradient form and plant-sign estimate (init sets the defaults); out-of-range
 * values select the default. Takes effect at the next step. */
void    sd_bppid_set_form(sd_bppid_t *b, uint8_t grad, uint8_t sign);
/* Weights back to their seeded initial values, state cleared. */
void    sd_bppid_reset(sd_bppid_t *b);
/* Clears the PID state but keeps the learned weights; the incremental form
 * continues from u0 with e_{k-1} = e0 and d_{k-1} = d0 (all 0 on enable, where
 * the reference starts at the actual position; the PID's values on a switch). */
void    sd_bppid_restart(sd_bppid_t *b, int32_t u0_q16, int32_t e0_q16, int32_t d0_q16);
/* One step: r, y in rad Q16; returns the speed reference in rad/s Q16. */
int32_t sd_bppid_step(sd_bppid_t *b, int32_t r_q16, int32_t y_q16, int32_t u_max_q16);

/* Deterministic generator used for the initial weights (exposed for the reference). */
uint32_t sd_xorshift32(uint32_t *state);

#endif
