/* Public API of one leg drive: FOC current loop, speed loop, position loop
 * (PID or BP-PID) and the leg-level protections, in fixed point.
 *
 * This is the contract between the control core (firmware/core), the CANopen
 * layer (firmware/canopen, firmware/app), the target port and the emulator
 * (through cffi, which parses this file with the '#' lines stripped). Keep it
 * to fixed-width integer types, enums, structs and prototypes. Existing names,
 * fields and meanings are stable: extend by appending, never by changing.
 *
 * Units at this boundary are plain integers in named units: stroke in um from
 * mid-stroke (leg 426 mm = 0 um), stroke velocity in um/s, motor speed in
 * mrad/s (mechanical), currents in mA, voltages in mV, gains in Q16.16.
 * The full struct sd_drive is defined in drive.h; users that cannot see it
 * allocate sd_drive_size() bytes (8-byte aligned). */
#ifndef SD_DRIVE_API_H
#define SD_DRIVE_API_H

#include <stdint.h>
#include <stdbool.h>
#include <stddef.h>

typedef struct sd_drive sd_drive_t;

typedef enum sd_err {
    SD_OK = 0,
    SD_ERR_PARAM = -1,   /* argument out of range or inconsistent config */
    SD_ERR_STATE = -2,   /* not allowed in the present state (e.g. enable with a fault latched) */
    SD_ERR_RANGE = -3    /* setpoint outside the soft limits */
} sd_err_t;

typedef enum sd_posctrl {
    SD_POSCTRL_PID = 0,    /* fixed-gain PID, the paper's baseline */
    SD_POSCTRL_BPPID = 1   /* PID with gains tuned online by the 3-5-3 BP network */
} sd_posctrl_t;

typedef enum sd_mode {
    SD_MODE_POSITION = 0,  /* position loop -> speed loop -> current loop (CSP) */
    SD_MODE_VELOCITY = 1   /* velocity setpoint -> speed loop -> current loop (CSV) */
} sd_mode_t;

/* Latched fault bits: set by the protections, cleared only by sd_drive_fault_reset()
 * once the cause is gone. Any fault disables the power stage. */
typedef enum sd_fault {
    SD_FAULT_OVERCURRENT  = 1,    /* |phase current| above i_limit_ma */
    SD_FAULT_OVERSPEED    = 2,    /* |motor speed| above speed_limit_mrad_s */
    SD_FAULT_STROKE_LIMIT = 4,    /* actual stroke beyond the soft limits */
    SD_FAULT_FOLLOWING    = 8,    /* |ref - actual| above the window for longer than the time */
    SD_FAULT_VBUS_OVER    = 16,
    SD_FAULT_VBUS_UNDER   = 32,
    SD_FAULT_CONFIG       = 64    /* configuration rejected at enable */
} sd_fault_t;

typedef struct sd_drive_config {
    /* rates */
    uint32_t current_loop_hz;      /* current (FOC) loop rate, default 20000 */
    uint16_t speed_div;            /* speed loop runs every speed_div current ticks */
    uint16_t pos_div;              /* position loop runs every pos_div current ticks */
    /* motor and sensing */
    uint16_t pole_pairs;           /* 5 (Table 1) */
    uint32_t encoder_cpr;          /* encoder counts per motor revolution */
    int32_t  elec_offset_counts;   /* encoder count at electrical angle 0 (d axis) */
    uint32_t i_fullscale_ma;       /* phase current giving +2048 counts above midscale 2048 */
    uint32_t vbus_fullscale_mv;    /* DC-bus voltage giving 4096 counts */
    /* mechanics (eq. 19): stroke = theta * lead / (2 pi * ratio) */
    uint32_t screw_lead_um;        /* 10000 */
    uint32_t reduction_x1000;      /* 1500 for 1:1.5 */
    /* limits and protections */
    uint32_t i_limit_ma;           /* overcurrent trip */
    uint32_t iq_max_ma;            /* speed-loop output (torque) clamp */
    uint32_t speed_limit_mrad_s;   /* overspeed trip */
    uint32_t speed_max_mrad_s;     /* position-loop output clamp */
    int32_t  stroke_min_um;        /* soft limit, default -100000 (leg 326 mm) */
    int32_t  stroke_max_um;        /* soft limit, default +100000 (leg 526 mm) */
    uint32_t following_window_um;  /* following-error window */
    uint32_t following_time_us;    /* time outside the window before the fault */
    uint32_t vbus_min_mv;
    uint32_t vbus_max_mv;
    /* current loop PI (id and iq) */
    int32_t  cur_kp_q16;           /* V per A, Q16.16 */
    int32_t  cur_ki_q16;           /* V per A per s, Q16.16 */
    /* speed loop PI */
    int32_t  spd_kp_q16;           /* A per (rad/s), Q16.16 */
    int32_t  spd_ki_q16;           /* A per rad, Q16.16 */
    /* position loop: PID gains on motor angle (section 4.1: 225, 37.5, 7.5) */
    uint8_t  posctrl;              /* sd_posctrl_t */
    int32_t  pid_kp_q16;
    int32_t  pid_ki_q16;
    int32_t  pid_kd_q16;
    /* BP-PID network */
    int32_t  bp_eta_q16;           /* learning rate, default 0.1 */
    int32_t  bp_alpha_q16;         /* momentum, default 0.3 */
    int32_t  bp_kp_scale_q16;      /* Kp = g(out1) * bp_kp_scale, same for Ki, Kd */
    int32_t  bp_ki_scale_q16;
    int32_t  bp_kd_scale_q16;
    uint32_t bp_seed;              /* deterministic weight initialisation */
    /* appended (core): position-loop derivative filter time constant, us
     * (PID and BP-PID; 0 = unfiltered). Default 20000. */
    uint32_t pid_d_filter_us;
    /* appended (supervision): synchronised-stop time, us (sd_drive_sync_stop
     * with 0, quick stop, communication loss, expiring set-points). Default
     * 100000, 1000..10000000. */
    uint32_t sync_stop_us;
    /* appended (commissioning): docs/commissioning.md. Calibration, alignment,
     * brake and homing; 0x2011-0x2014, 0x605E, 0x607C, 0x6098-0x609A. */
    uint16_t i_offset_max_counts;  /* current-sensor zero must lie within 2048 +- this, default 150 */
    uint8_t  encoder_absolute;     /* 1: elec_offset_counts is valid at power-up (absolute encoder);
                                    * 0 (default): identified by the alignment at the first enable */
    uint32_t align_current_ma;     /* d-axis current of the alignment, default 5000 */
    uint32_t align_sweep_us;       /* alignment sweep: time per electrical turn, default 500000 */
    uint8_t  brake_fitted;         /* 1 (default): holding brake sequenced; 0: none */
    uint32_t brake_release_us;     /* coil on -> brake open (drive waits this), default 60000 */
    uint32_t brake_engage_us;      /* coil off -> brake holds (power stays on), default 40000 */
    int16_t  fault_reaction;       /* 0x605E: 0 brake at once and power off; 1, 2 (default) synchronised
                                    * stop, then brake, then power off (power-stage faults: always at once) */
    int8_t   home_method;          /* 0x6098: 5 (default), 6, 21, 22, 33, 34, 35/37 (docs/commissioning.md) */
    int32_t  home_offset_um;       /* 0x607C: position actual value at the home point */
    uint32_t home_speed_fast_um_s; /* 0x6099:1, search for the switch, default 10000 */
    uint32_t home_speed_slow_um_s; /* 0x6099:2, search for the index, default 1000 */
    uint32_t home_accel_um_s2;     /* 0x609A, default 100000 */
    int32_t  home_index_dist_um;   /* switch edge -> home index, learnt by the first homing (0: not yet) */
    uint16_t index_tol_counts;     /* index plausibility: the index count may move by this, default 4 */
    /* appended (BP-PID form, feed-forward; docs/emulator.md "BP-PID" and "Feed-forward") */
    uint8_t  bp_grad;              /* BP gradient du/dK: 0 = of the implemented law [e, T e, d] (default),
                                    * 1 = the paper's increments [de, T e, dd] */
    uint8_t  bp_sign;              /* BP plant sign: 0 = +1, known for a speed-commanded axis (default),
                                    * 1 = the paper's sgn(dy) sgn(du), only with bp_grad 1 (with 0 it
                                    * unlearns the gains and trips: rejected as SD_ERR_PARAM) */
    int32_t  ff_vel_q16;           /* velocity feed-forward: fraction of the reference's own slope added
                                    * to the speed reference, Q16.16 (0 = off, 65536 = 1), 0..2 */
    int32_t  ff_acc_q16;           /* acceleration feed-forward: iq in mA per rad/s^2 of the reference's
                                    * acceleration (J / Kt), Q16.16, 0 = off */
    uint32_t ff_filter_us;         /* acceleration estimate's filter time constant, us (default 5000) */
    /* appended (encoder plausibility, encplaus.h; 0x2017, 0x2018) */
    uint32_t motor_r_mohm;         /* phase resistance, mOhm (default 1820, Table 1) */
    uint32_t motor_l_uh;           /* phase inductance Ld = Lq, uH (default 8750) */
    uint32_t motor_flux_uwb;       /* magnet flux linkage psi_f, uWb (default 182700) */
    uint32_t enc_emf_window_mv;    /* back-EMF rule: residual allowed beyond a quarter of the expected
                                    * EMF, mV (default 30000; 0 = rule off) */
    uint32_t enc_emf_time_us;      /* ... for at most this long, us (default 2000) */
    uint16_t enc_jump_counts;      /* jump rule: largest change of the counts per speed period from one
                                    * period to the next (default 64; 0 = rule off) */
} sd_drive_config_t;

/* Inputs sampled for one current-loop period. */
typedef struct sd_tick_in {
    uint16_t adc_ia;               /* 12-bit counts, 2048 = 0 A */
    uint16_t adc_ib;
    uint16_t adc_vbus;             /* 12-bit counts, 4096 = vbus_fullscale_mv */
    uint32_t enc_count;            /* raw counter, wraps modulo 2^32; 0 = mid-stroke at power-up */
    /* appended (commissioning): index capture and digital inputs */
    uint32_t enc_index_count;      /* raw counter latched at the last index pulse (timer capture) */
    uint16_t enc_index_seq;        /* +1 at every index pulse, wraps; 0 = none since power-up */
    uint8_t  din;                  /* SD_DIN_* bits sampled this period */
} sd_tick_in_t;

typedef struct sd_tick_out {
    uint16_t duty_q15[3];          /* phase A, B, C: 0..32768 = 0..100 % high-side on time */
    uint8_t  pwm_enable;           /* 0 = all switches off */
    /* appended (commissioning) */
    uint8_t  brake_release;        /* 1 = holding-brake coil energised (brake open), 0 = brake holds */
} sd_tick_out_t;

/* Digital inputs (sd_tick_in_t.din). HOME: the leg's reference (home) switch is active.
 * BREAK: the gate driver's fault / the timer break input has turned the bridge off (hardware). */
enum { SD_DIN_HOME = 1, SD_DIN_BREAK = 2 };

/* Internal signals for logging and for the CANopen actual values. */
typedef struct sd_signals {
    int32_t  pos_ref_um;           /* interpolated stroke reference */
    int32_t  pos_act_um;           /* stroke from the encoder */
    int32_t  vel_act_um_s;         /* stroke velocity */
    int32_t  speed_ref_mrad_s;     /* position-loop output (motor, mechanical) */
    int32_t  speed_act_mrad_s;
    int32_t  iq_ref_ma;
    int32_t  iq_ma;
    int32_t  id_ma;
    int32_t  vd_mv;
    int32_t  vq_mv;
    int32_t  vbus_mv;
    uint16_t duty_q15[3];
    uint16_t theta_e_q16;          /* electrical angle, 65536 = 2 pi */
    int32_t  kp_q16;               /* live position-loop gains (PID: the fixed ones) */
    int32_t  ki_q16;
    int32_t  kd_q16;
    uint32_t faults;               /* sd_fault_t bits, latched */
    uint8_t  enabled;
    uint8_t  mode;                 /* sd_mode_t */
    uint8_t  posctrl;              /* sd_posctrl_t */
    uint32_t tick_count;           /* current-loop ticks since init */
    /* appended (commissioning) */
    uint8_t  brake_released;       /* brake coil energised (the brake is open brake_release_us later) */
    uint8_t  power_on;             /* PWM outputs active */
    uint8_t  ready;                /* enable sequence complete: set-points accepted */
    uint8_t  seq;                  /* sd_seq_t: where the power-stage sequence is */
    uint8_t  aligned;              /* elec_offset_counts known (identified or absolute) */
    uint8_t  homed;                /* position referenced (homing done, or method 35/37) */
    uint8_t  home_state;           /* sd_home_state_t */
    uint8_t  cm_error;             /* sd_cm_err_t: why the last commissioning step failed */
    int32_t  i_zero_a_q4;          /* current-sensor zero minus 2048 counts, 1/16 count (calibration) */
    int32_t  i_zero_b_q4;
    int32_t  elec_offset_counts;   /* encoder count of the d axis in use */
    int32_t  iq_hold_ma;           /* holding current measured by the alignment */
    uint32_t home_index_count;     /* raw encoder count of the home index pulse */
    int32_t  home_dist_um;         /* switch edge -> home index measured at the last homing */
    uint8_t  din;                  /* SD_DIN_* at the last position-loop tick */
    int8_t   out_of_range;         /* -1 / +1: enabled beyond the lower / upper soft limit (recovery) */
    /* appended (encoder plausibility) */
    int32_t  enc_emf_res_mv;       /* back-EMF rule: last residual |e - omega_e psi|, mV */
    int32_t  enc_emf_peak_mv;      /* its largest value since the last enable, mV */
} sd_signals_t;

size_t   sd_drive_size(void);
void     sd_drive_default_config(sd_drive_config_t *cfg);
/* Initialise d (sd_drive_size() bytes); validates cfg. Starts disabled. */
sd_err_t sd_drive_init(sd_drive_t *d, const sd_drive_config_t *cfg);
/* Replace the configuration; only while disabled (SD_ERR_STATE otherwise). */
sd_err_t sd_drive_configure(sd_drive_t *d, const sd_drive_config_t *cfg);
void     sd_drive_get_config(const sd_drive_t *d, sd_drive_config_t *cfg);
/* One current-loop period: runs FOC every call and the decimated speed and
 * position loops on their ticks. Never blocks; no division on this path. */
void     sd_drive_tick(sd_drive_t *d, const sd_tick_in_t *in, sd_tick_out_t *out);
/* Power stage on/off. On enable the position reference is set to the actual
 * position (no jump) and the integrators are cleared. SD_ERR_STATE while a fault is latched. */
sd_err_t sd_drive_enable(sd_drive_t *d, bool on);
/* Decelerate to standstill at decel_um_s2 and hold; a new setpoint or mode leaves it. */
void     sd_drive_quick_stop(sd_drive_t *d, uint32_t decel_um_s2);
sd_err_t sd_drive_set_mode(sd_drive_t *d, sd_mode_t mode);
/* Stroke target with velocity feed-forward. interp_us = 0 steps the reference;
 * otherwise the reference moves linearly from where it is to target_um over
 * interp_us (CSP interpolation), plus the feed-forward. SD_ERR_RANGE outside the soft limits. */
sd_err_t sd_drive_set_position_um(sd_drive_t *d, int32_t target_um, int32_t vel_ff_um_s, uint32_t interp_us);
sd_err_t sd_drive_set_velocity_um_s(sd_drive_t *d, int32_t vel_um_s);
sd_err_t sd_drive_set_posctrl(sd_drive_t *d, sd_posctrl_t ctrl);
uint32_t sd_drive_faults(const sd_drive_t *d);
/* Clear latched faults whose cause is gone; returns the bits still latched. */
uint32_t sd_drive_fault_reset(sd_drive_t *d);
void     sd_drive_signals(const sd_drive_t *d, sd_signals_t *s);

/* ---- appended (core) ---- */
/* Freeze (0) or resume (1) the BP network's weight updates (BP-PID only). */
void     sd_drive_set_bp_learning(sd_drive_t *d, bool on);
/* The BP network's weights, for logging and tests: w2 5x4 then w3 3x5, Q8.24,
 * row-major; n must be >= 35. Returns the count written. */
uint32_t sd_drive_bp_weights(const sd_drive_t *d, int32_t *w_q24, uint32_t n);

/* Split tick for a target that runs the slow loops outside the current-loop
 * interrupt (docs/host-api.md, "Split tick"). sd_drive_tick_fast: samples,
 * protections, decimation counters and FOC with the iq reference the slow
 * loops last produced; returns the SD_SLOW_* bits of the loops now due.
 * sd_drive_slow_step(due): runs those loops (position before speed) on the
 * encoder position of the tick they fell due; it must finish before the next
 * non-zero due. Their result reaches the FOC one tick later than in
 * sd_drive_tick. Use one form or the other on a drive, not both. */
enum { SD_SLOW_SPEED = 1, SD_SLOW_POSITION = 2 };
uint32_t sd_drive_tick_fast(sd_drive_t *d, const sd_tick_in_t *in, sd_tick_out_t *out);
void     sd_drive_slow_step(sd_drive_t *d, uint32_t due);

/* ---- appended (supervision) ---- */
/* Synchronised stop: the stroke reference's velocity ramps linearly from its present value to zero
 * over stop_us (0 = the configured default), the path unchanged; then the reference holds. Legs given
 * the same stop_us stop at the same instant, so the top platform stays on its commanded path.
 * Works in CSP and CSV; new set-points are ignored until sd_drive_set_mode() or a re-enable. */
void     sd_drive_sync_stop(sd_drive_t *d, uint32_t stop_us);
/* true while a stop (sync or quick) is running or holding at standstill */
bool     sd_drive_stopping(const sd_drive_t *d);
/* true once that stop's ramp has reached zero velocity (the reference holds) */
bool     sd_drive_stop_done(const sd_drive_t *d);
/* As sd_drive_set_position_um, for cyclic set-points (CSP, one per SYNC):
 * when they stop coming the reference goes on along the last segment for up
 * to 5 segments (at most 50 ms), then ramps to rest over sync_stop_us; a
 * set-point of sd_drive_set_position_um ends at its target (docs/canopen/README.md). */
sd_err_t sd_drive_set_position_cyclic(sd_drive_t *d, int32_t target_um, int32_t vel_ff_um_s, uint32_t interp_us);
/* ---- appended (commissioning) ---- */
/* More latched fault bits (sd_drive_faults), the same rules as sd_fault_t.
 * CURRENT_OFFSET, ENCODER, BRAKE, BREAK, WATCHDOG, COMMUTATION and the
 * original OVERCURRENT, VBUS_* and CONFIG are power-stage faults: brake and
 * power off at once. OVERSPEED, STROKE_LIMIT, FOLLOWING and HOMING leave the
 * stage usable: stop, brake, power off (fault_reaction, 0x605E). */
enum {
    SD_FAULT_CURRENT_OFFSET = 128,   /* current-sensor zero outside i_offset_max_counts at power-on */
    SD_FAULT_ENCODER        = 256,   /* encoder direction or counts per electrical turn wrong at the
                                      * alignment, the index moved, or the encoder implausible while
                                      * the power stage is on (cm_error says which) */
    SD_FAULT_BRAKE          = 512,   /* the rotor did not follow the alignment: brake closed or blocked */
    SD_FAULT_BREAK          = 1024,  /* hardware break input (gate-driver fault): bridge forced off */
    SD_FAULT_HOMING         = 2048,  /* homing failed: switch or index not found within the search */
    SD_FAULT_WATCHDOG       = 4096,  /* the last reset was the control-loop watchdog (sd_drive_note_reset) */
    SD_FAULT_COMMUTATION    = 8192   /* alignment not possible: load above what the alignment current holds */
};

/* Why a commissioning step failed (sd_signals_t.cm_error, 0x2011:7). */
typedef enum sd_cm_err {
    SD_CM_OK = 0,
    SD_CM_OFFSET_A = 1,        /* phase A current-sensor zero out of the window */
    SD_CM_OFFSET_B = 2,
    SD_CM_ENC_DIRECTION = 3,   /* the encoder counted backwards while the field turned forwards */
    SD_CM_ENC_CPR = 4,         /* counts per electrical turn differ from encoder_cpr / pole_pairs */
    SD_CM_NO_MOTION = 5,       /* the rotor did not move at the alignment (brake or blocked) */
    SD_CM_LOAD = 6,            /* holding current above 70 % of the alignment current */
    SD_CM_INDEX_DRIFT = 7,     /* the index came back at another count */
    SD_CM_HOME_NO_SWITCH = 8,  /* the home switch did not change within the search distance */
    SD_CM_HOME_NO_INDEX = 9,   /* no index pulse within 1.5 turns after the switch edge */
    SD_CM_HOME_METHOD = 10,    /* 0x6098 method not supported */
    /* appended (encoder plausibility, encplaus.h) */
    SD_CM_ENC_EMF = 11,        /* the back-EMF the voltages leave disagrees with the encoder's speed
                                * (frozen or slipping counter) */
    SD_CM_ENC_JUMP = 12,       /* the counts jumped: an acceleration no rotor makes */
    SD_CM_INDEX_TURNS = 13     /* the index came back more turns away than index pulses were seen */
} sd_cm_err_t;

/* Power-stage sequence (sd_signals_t.seq). */
typedef enum sd_seq {
    SD_SEQ_OFF = 0,        /* PWM off, brake holds */
    SD_SEQ_CALIB = 1,      /* zero-vector PWM, current-sensor zeros averaged, brake holds */
    SD_SEQ_ALIGN = 2,      /* rotor alignment (d-axis current sweep, then the holding current) */
    SD_SEQ_HOLD = 3,       /* current, speed and position loops hold the leg, brake still closed */
    SD_SEQ_RELEASE = 4,    /* brake coil on, waiting brake_release_us with the loops holding */
    SD_SEQ_READY = 5,      /* enabled: set-points accepted */
    SD_SEQ_STOP = 6,       /* fault reaction: stop ramp (all legs stop in the same time) */
    SD_SEQ_ENGAGE = 7      /* brake coil off, waiting brake_engage_us with the loops holding */
} sd_seq_t;

/* Homing (mode SD_MODE_HOMING, sd_signals_t.home_state). */
enum { SD_MODE_HOMING = 2 };
typedef enum sd_home_state {
    SD_HOME_IDLE = 0,          /* not started (or interrupted: homed stays as it was) */
    SD_HOME_BUSY = 1,
    SD_HOME_DONE = 2,          /* home found, leg stopped */
    SD_HOME_ERROR = 3
} sd_home_state_t;

/* Reset causes for sd_drive_note_reset. */
enum { SD_RESET_POWER_ON = 0, SD_RESET_WATCHDOG = 1 };

/* Start homing with the configured 0x6098 method (mode SD_MODE_HOMING, drive
 * ready): SD_ERR_STATE otherwise, SD_ERR_PARAM for an unsupported method. */
sd_err_t sd_drive_home_start(sd_drive_t *d);
/* Interrupt homing (halt): ramps down and holds; homed stays as it was. */
void     sd_drive_home_halt(sd_drive_t *d);
/* Identify the electrical offset again at the next enable (also for an absolute encoder). */
void     sd_drive_request_align(sd_drive_t *d);
/* Tell a freshly initialised drive why the MCU restarted: SD_RESET_WATCHDOG
 * latches SD_FAULT_WATCHDOG (reported over CAN, cleared by a fault reset). */
void     sd_drive_note_reset(sd_drive_t *d, uint32_t cause);

#endif
