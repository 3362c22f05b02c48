/* StillDeck HIL kernel: the 20 kHz path of the emulator in C (not firmware:
 * double precision). Six PMSM electric cylinders (dq model, eqs. 21-25), an
 * average-model inverter on a stiff or capacitive DC bus, 12-bit ADC current
 * sensing with offsets and gain errors, incremental encoders with index
 * capture, home switches, holding brakes, and the six firmware drives ticked
 * through sd_drive_tick (or held, or unpowered: fault switches in the state);
 * every plat_div ticks the rigid-body step of the top platform coupled to the
 * motor shafts (eqs. 6-20) with the closed brakes as constraints, and a check
 * that the platform is in a state the mechanism can take. The readable Python
 * reference of the same models lives in stilldeck_emu/plant.py,
 * stilldeck_emu/stewart.py and stilldeck_emu/refloop.py.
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
    /* ---- appended: the non-ideal plant (docs/emulator.md, "Plant regimes").
     * Zero everywhere is the ideal plant of the paper comparison. ---- */
    uint32_t plant_flags;          /* HIL_PLANT_* bits */
    double   adc_gain_err[12];     /* per channel (ia, ib per leg): counts = 2048 + (1 + err) i / fs * 2048 + offset */
    double   elec_phase_rad[6];    /* rotor d axis: theta_e = pole_pairs * theta + elec_phase */
    double   index_angle_rad[6];   /* motor angle (modulo 2 pi) of the encoder's index pulse */
    int32_t  encoder_dir[6];       /* -1: counts decrease as the leg extends (miswired); else +1 */
    uint32_t encoder_cpr_plant;    /* the encoder's real counts per turn (0 = encoder_cpr) */
    double   home_edge_m;          /* home (reference) switch active below this stroke */
    double   home_jitter_m;        /* each edge lies uniformly within +-home_jitter of home_edge */
    double   brake_release_s[6];   /* coil energised this long -> brake open */
    double   brake_engage_s[6];    /* coil off this long -> brake closed */
    double   brake_hold_nm[6];     /* holding torque on the motor shaft; it slips beyond */
    double   bus_c_f;              /* DC-link capacitance (HIL_PLANT_BUS_DYNAMIC) */
    double   bus_r_ohm;            /* supply impedance behind it */
    double   joint_limit_rad;      /* cone of the leg joints at base and top; beyond: invalid (0 = unchecked) */
    double   stop_overtravel_m;    /* leg beyond an end stop by more than this: invalid (0 = unchecked) */
} hil_params_t;

/* hil_params_t.plant_flags */
enum {
    HIL_PLANT_BRAKES = 1,          /* holding brakes modelled (else always open: the legacy ideal plant) */
    HIL_PLANT_BRAKE_FROM_PWM = 2,  /* the coil follows pwm_enable (transitional) instead of brake_release */
    HIL_PLANT_BUS_DYNAMIC = 4,     /* DC bus: capacitance, supply impedance, the inverters' power */
    HIL_PLANT_BUS_RECTIFIER = 8    /* the supply only feeds the bus (diode front end): regeneration charges it */
};

/* hil_state_t.enc_mode */
enum { HIL_ENC_OK = 0, HIL_ENC_FROZEN = 1, HIL_ENC_JUMPING = 2 };

/* hil_state_t.error: why hil_run stopped (it returns -2) */
enum {
    HIL_ERR_NONE = 0,
    HIL_ERR_JOINT = 1,             /* a leg's base or top joint beyond its cone (error_value: rad) */
    HIL_ERR_BRANCH = 2,            /* the leg Jacobian changed sign: the platform crossed a singularity */
    HIL_ERR_OVERTRAVEL = 3,        /* a leg beyond an end stop by more than stop_overtravel_m (error_value: m) */
    HIL_ERR_NONFINITE = 4,         /* the state is not finite */
    HIL_ERR_SOLVE = 5              /* the platform equations could not be solved */
};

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
    /* ---- appended: non-ideal plant state, fault switches, diagnostics ---- */
    double   t0_s;                 /* time at ticks = 0: t_s = t0_s + ticks * dt (a pre-roll starts below 0) */
    double   enc_origin_rad[6];    /* motor angle at which the counter read 0 (its power-up) */
    double   enc_err_counts[6];    /* counts gained or lost through an encoder fault */
    uint32_t enc_count[6];         /* counter value presented at the last tick */
    uint32_t enc_index_count[6];   /* counter latched at the last index pulse */
    uint16_t enc_index_seq[6];     /* +1 per index pulse since power-up */
    uint8_t  din[6];               /* SD_DIN_* presented at the last tick */
    uint8_t  home_on[6];
    double   home_edge_rad[6];     /* motor angle of the home switch's next edge */
    double   index_lo_rad[6];      /* motor angles of the index pulses either side of theta */
    double   index_hi_rad[6];
    uint16_t adc_last[12];         /* ia, ib counts presented at the last tick */
    uint8_t  coil[6];              /* brake coil energised (last tick) */
    uint8_t  brake_closed[6];      /* 1 = brake engaged */
    uint8_t  brake_stuck[6];       /* engaged and holding (0 while it slips) */
    uint8_t  brake_failed[6];      /* fault: the brake never opens */
    double   brake_timer_s[6];     /* time the coil has been in a state the brake has not followed yet */
    double   brake_lock_m[6];      /* leg length a holding brake keeps */
    double   brake_nm[6];          /* torque of the brake on the shaft in the last platform step */
    /* fault switches (stilldeck_emu.sim's injection API sets them) */
    uint8_t  gate_fault[6];        /* gate-driver fault: the plant turns the bridge off, SD_DIN_BREAK */
    uint8_t  stalled[6];           /* current-loop interrupt stalled: not ticked, the PWM keeps its duties,
                                    * the brake coil drops (it needs a ticking drive) */
    uint8_t  unpowered[6];         /* drive without power: not ticked, bridge off, coil off, counter dead */
    uint8_t  enc_mode[6];          /* HIL_ENC_* */
    double   enc_jump_prob[6];     /* HIL_ENC_JUMPING: probability per tick of a jump */
    uint32_t enc_jump_counts[6];   /* jump size, uniform in +-enc_jump_counts */
    uint16_t duty_held[18];        /* the last tick's PWM outputs (what a stalled drive leaves on) */
    uint8_t  pwm_held[6];
    double   vbus_v;               /* DC-bus voltage (state with HIL_PLANT_BUS_DYNAMIC) */
    double   supply_v;             /* source voltage behind bus_r_ohm */
    double   bus_power_w;          /* power the six inverters drew in the last tick */
    uint64_t rng_plant;            /* generator of the plant's random events (home jitter, encoder jumps) */
    double   det_j0;               /* the leg Jacobian's determinant at initialisation (branch reference) */
    int32_t  error;                /* HIL_ERR_*, set when hil_run returns -2 */
    int32_t  error_leg;            /* 1..6, or 0 */
    double   error_value;
    int32_t  error_rows;           /* log rows written before the stop */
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
 * relative to the base: Newton FK with continuation from the neutral pose, so
 * the solution stays on the platform's upright branch. Stores the branch
 * reference (det_j0). Returns 0, -1 if FK fails, or -2 (s->error set) if that
 * configuration is not a valid one (joint cone, end-stop overtravel). */
int32_t hil_init_state(const hil_params_t *p, hil_state_t *s, const double base9[9]);

/* Power-up of leg i (0..5), as at the drive's power-up: the incremental
 * counter restarts at 0 where the leg stands, the index count and sequence
 * are cleared, the index and home-switch states follow the motor angle, the
 * brake coil is off and the brake closed (HIL_PLANT_BRAKES). Also sets the bus
 * (vbus_v, supply_v) to p->vbus_v when supply_v is still 0. */
void    hil_power_up(const hil_params_t *p, hil_state_t *s, uint32_t leg);

/* Run nticks current-loop ticks from s->t_s. drives: six sd_drive_t* (NULL =
 * that leg has no drive: zero duties, PWM off, brake coil off). deck: deck_n
 * rows of 9 doubles sampled every deck_dt_s from t = deck_t0_s (the kernel's
 * time t_s = t0_s + ticks dt), interpolated to the platform steps (nticks must
 * be a multiple of plat_div). log: rows written every log_div ticks (NULL or
 * log_div = 0: none). duty_in: if not NULL, 3*6 duties (Q15) and 6 enables
 * used instead of the drives (open-loop plant tests): enable_in[i] bit 0 =
 * pwm_enable, bit 1 = brake coil (brake_release); enable_in NULL = PWM on,
 * coil off. Returns rows written, -1 on bad arguments, or -2 when the
 * platform left its valid configurations (s->error, error_leg, error_value,
 * error_rows say why and where; the state is that of the failing step). */
int32_t hil_run(const hil_params_t *p, hil_state_t *s, void *const drives[6],
                uint32_t nticks, const double *deck, uint32_t deck_n, double deck_dt_s,
                double deck_t0_s, hil_log_row_t *log, uint32_t log_div,
                const uint16_t *duty_in, const uint8_t *enable_in);

/* The benchmark's N-leg run: legs 0..nlegs-1 ticked as in hil_run, each
 * cylinder alone (no platform) carrying m_leg_kg reflected through its screw
 * against that mass's weight; no deck, no log. Returns 0 or -1 (bad arguments). */
int32_t hil_run_legs(const hil_params_t *p, hil_state_t *s, void *const drives[6], uint32_t nlegs,
                     uint32_t nticks, double m_leg_kg);

/* One platform step on its own (for the tests against the Python reference):
 * tau = net shaft torques; base at the start and at the end of the step. The
 * brakes act as s->brake_closed says (HIL_PLANT_BRAKES); s->brake_nm gets their
 * torques. Returns 0 or -2 (s->error set). */
int32_t hil_platform_step(const hil_params_t *p, hil_state_t *s, const double base9[9],
                          const double base9_end[9], const double tau_nm[6], double dt_s);

/* The pieces of the 20 kHz path, exposed for the reference tests. */
uint16_t hil_adc_count(double i_a, double fullscale_a, double gain_err, double offset_counts, double noise_counts);
uint32_t hil_encoder_count(double theta_rad, uint32_t cpr);
/* counter of an incremental encoder: floor(dir (theta - origin) / 2 pi * cpr + err), modulo 2^32 */
uint32_t hil_encoder_raw(double theta_rad, double origin_rad, int32_t dir, double err_counts, uint32_t cpr);
void     hil_inverter_dq(const uint16_t duty_q15[3], double vbus_v, double theta_e, double *vd, double *vq);
void     hil_motor_electrical(const hil_params_t *p, double vd, double vq, double omega, double dt,
                              double *id, double *iq);
/* DC bus over dt with the inverters drawing power_w (HIL_PLANT_BUS_*): returns the new voltage */
double   hil_bus_step(const hil_params_t *p, double vbus_v, double supply_v, double power_w, double dt);

#endif
