/* StillDeck HIL kernel: the 20 kHz path of the emulator in C (not firmware:
 * double precision). Six PMSM electric cylinders (dq model, eqs. 21-25), an
 * average-model inverter, 12-bit ADC current sensing, incremental encoders,
 * and the six firmware drives ticked through sd_drive_tick; every plat_div
 * ticks the rigid-body step of the top platform coupled to the motor shafts
 * (eqs. 6-20). The readable Python reference of the same models lives in
 * stilldeck_emu/plant.py and stilldeck_emu/stewart.py.
 *
 * cffi parses this file (ABI mode) with '#' lines stripped: fixed-width
 * types, structs and prototypes only. Drives are passed as void pointers
 * (they are sd_drive_t*, allocated by the caller, e.g. inside CANopen nodes). */
#ifndef SD_HIL_H
#define SD_HIL_H

#include <stdint.h>

typedef struct hil_params {
    /* time */
    double   dt_s;              /* current-loop period, 1/20000 */
    uint32_t plat_div;          /* platform step every plat_div ticks (1 = every tick) */
    /* motor (Table 1) */
    double   r_ohm;
    double   l_h;
    double   psi_wb;
    double   j_kgm2;
    double   b_nms;             /* viscous damping on the shaft */
    uint32_t pole_pairs;
    double   coulomb_nm;        /* optional Coulomb friction on the shaft */
    double   coulomb_vel_rad_s; /* smoothing speed of the Coulomb term (tanh) */
    double   viscous_extra_nms; /* optional extra viscous friction (screw, seals) */
    /* power stage and sensing */
    double   vbus_v;
    double   i_fullscale_a;     /* +i_fullscale -> 4096 counts, -i_fullscale -> 0 */
    double   vbus_fullscale_v;  /* vbus_fullscale -> 4096 counts */
    double   adc_offset_counts[12]; /* per leg: ia, ib */
    double   adc_noise_counts;  /* Gaussian noise std on each current sample, counts */
    uint32_t encoder_cpr;
    /* screw (eq. 19) */
    double   lead_m;
    double   ratio;
    double   leg_neutral_m;
    /* mechanical end stops (spring-damper on the leg beyond leg_min/leg_max) */
    double   leg_min_m;
    double   leg_max_m;
    double   stop_k_n_per_m;
    double   stop_c_ns_per_m;
    /* platform */
    double   base_joints[18];   /* b_i, base frame, m */
    double   top_joints[18];    /* t_i, top frame, m */
    double   mass_kg;           /* top + payload + lumped rods */
    double   inertia_body[9];   /* about the top origin, top frame, row-major */
    double   gravity_mps2;
} hil_params_t;

typedef struct hil_state {
    double   id_a[6];
    double   iq_a[6];
    double   theta_rad[6];      /* motor mechanical angle, 0 = mid-stroke */
    double   omega_rad_s[6];
    double   te_nm[6];          /* electromagnetic torque of the last tick */
    double   pose[6];           /* top, inertial: x, y, z (above base neutral origin), roll, pitch, yaw */
    double   twist[6];          /* v, omega, inertial */
    double   leg_m[6];
    double   leg_v_mps[6];
    double   leg_force_n[6];    /* push of the leg on the top along s_i */
    double   te_acc[6];         /* torque sum over the running platform step */
    double   t_s;
    uint64_t ticks;
    uint64_t rng;               /* noise generator state (splitmix64) */
    uint32_t acc_n;
    uint32_t pwm_on[6];         /* last pwm_enable per leg */
    /* kernel-internal: the legs evaluated at the end of the last platform step */
    uint32_t legs_cache_valid;
    double   legs_cache_base[9];
    double   legs_cache[63];
} hil_state_t;

/* Log row written every log_div ticks (at the end of the tick). */
typedef struct hil_log_row {
    double t_s;
    double pose[6];
    double leg_m[6];
    double iq_a[6];
} hil_log_row_t;

/* Deck (base) sample per platform step, 9 doubles: z, roll, pitch, their
 * first derivatives zd, rolld, pitchd, and second derivatives zdd, rolldd,
 * pitchdd (m, rad, s). */

/* Put the top where the legs (from theta) and the base put it, at rest
 * relative to the base; Newton FK. Returns 0, or -1 if FK fails. */
int32_t hil_init_state(const hil_params_t *p, hil_state_t *s, const double base9[9]);

/* Run nticks current-loop ticks from s->t_s. drives: six sd_drive_t* (NULL =
 * that leg has no drive: zero duties, PWM off). deck: deck_n rows of 9 doubles
 * sampled every deck_dt_s from t = deck_t0_s, linearly interpolated to the platform
 * steps (nticks must be a multiple of plat_div). log: rows written every
 * log_div ticks (NULL or log_div = 0: none). duty_in: if not NULL, 3*6
 * duties (Q15) and 6 enables used instead of the drives (open-loop plant
 * tests). Returns rows written, or -1 on bad arguments. */
int32_t hil_run(const hil_params_t *p, hil_state_t *s, void *const drives[6],
                uint32_t nticks, const double *deck, uint32_t deck_n, double deck_dt_s,
                double deck_t0_s, hil_log_row_t *log, uint32_t log_div,
                const uint16_t *duty_in, const uint8_t *enable_in);

/* One platform step on its own (for the tests against the Python reference):
 * tau = net shaft torques; base at the start and at the end of the step. */
void hil_platform_step(const hil_params_t *p, hil_state_t *s, const double base9[9],
                       const double base9_end[9], const double tau_nm[6], double dt_s);

/* The pieces of the 20 kHz path, exposed for the reference tests. */
uint16_t hil_adc_count(double i_a, double fullscale_a, double offset_counts, double noise_counts);
uint32_t hil_encoder_count(double theta_rad, uint32_t cpr);
void     hil_inverter_dq(const uint16_t duty_q15[3], double vbus_v, double theta_e, double *vd, double *vq);
void     hil_motor_electrical(const hil_params_t *p, double vd, double vq, double omega, double dt,
                              double *id, double *iq);

#endif
