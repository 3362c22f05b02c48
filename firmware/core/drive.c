/* One leg drive: ties the encoder, FOC current loop, speed loop, position
 * loop (PID or BP-PID), reference generator and protections together and
 * schedules them: FOC every tick, speed every speed_div ticks, position every
 * pos_div ticks (position first, then speed, then current, so each loop uses
 * the freshest reference). Divisions only in configuration and setpoint code.
 * sd_drive_tick does all of it in one call; the split form (sd_drive_tick_fast
 * in the current-loop interrupt, sd_drive_slow_step below it) runs the same
 * parts with the slow loops' result reaching the FOC one tick later. */
#include "drive.h"
#include "fixmath.h"

#define TWO_PI_Q32 26986075409LL     /* 2 pi * 2^32 */

size_t sd_drive_size(void)
{
    return sizeof(struct sd_drive);
}

void sd_drive_default_config(sd_drive_config_t *c)
{
    /* zero everything first so appended fields never hold garbage */
    uint8_t *p = (uint8_t *)c;
    for (size_t i = 0; i < sizeof *c; i++) p[i] = 0;
    c->current_loop_hz = 20000;
    c->speed_div = 4;                  /* 5 kHz */
    c->pos_div = 20;                   /* 1 kHz */
    c->pole_pairs = 5;
    c->encoder_cpr = 16384;
    c->elec_offset_counts = 0;
    c->i_fullscale_ma = 20000;         /* +-20 A over +-2048 counts: 9.8 mA/count */
    c->vbus_fullscale_mv = 450000;     /* 310 V reads 2822 counts */
    c->screw_lead_um = 10000;
    c->reduction_x1000 = 1500;
    c->i_limit_ma = 15000;
    c->iq_max_ma = 10000;              /* 13.7 N m, 12.9 kN of leg force */
    /* speeds from the motor's back-EMF constant (Table 1: p psi_f = 0.9135 V
     * phase peak per rad/s) and the top of the bus range (vbus_max 400 V),
     * docs/fixed-point.md "Speed limits": */
    c->speed_limit_mrad_s = 250000;    /* line-to-line EMF 400 V at 253 rad/s: the diodes feed the bus */
    c->speed_max_mrad_s = 240000;      /* the voltage circle 0.96 Vdc/sqrt3 at 400 V: 243 rad/s; 255 mm/s */
    c->stroke_min_um = -98000;         /* 2 mm inside the end stops (326 / 526 mm) */
    c->stroke_max_um = 98000;
    c->following_window_um = 20000;
    c->following_time_us = 100000;
    c->vbus_min_mv = 200000;
    c->vbus_max_mv = 400000;
    /* current PI: pole-zero cancellation at 1 kHz: kp = L wc, ki = R wc */
    c->cur_kp_q16 = 3603030;           /* 54.98 V/A */
    c->cur_ki_q16 = 749430195;         /* 11435 V/(A s) */
    /* speed PI on the motor inertia at 100 Hz: kp = J ws / Kt, ki = kp ws / 4 */
    c->spd_kp_q16 = 4688;              /* 0.0715 A/(rad/s) */
    c->spd_ki_q16 = 736384;            /* 11.24 A/rad */
    c->posctrl = SD_POSCTRL_PID;
    c->pid_kp_q16 = 14745600;          /* 225 (rad/s)/rad */
    c->pid_ki_q16 = 2457600;           /* 37.5 (rad/s)/(rad s) */
    c->pid_kd_q16 = 491520;            /* 7.5 (rad/s)/(rad/s) */
    c->bp_eta_q16 = 6554;              /* 0.1 */
    c->bp_alpha_q16 = 19661;           /* 0.3 */
    /* BP-PID output scales: the gains' box Kp <= 337.5, Ki <= 56.25, Kd <= 7.5
     * (1.5, 1.5, 1 x the PID's). The network drives Kp to its bound (the known
     * sign's gradient e*e >= 0), so the box's corner must be a stable loop: with
     * the 20 ms D filter the high-frequency gain is Kp + Kd / 0.02 s; 712 at this
     * corner is stable, 825 (Kp 450, Kd 7.5) and more limit-cycle at 50-60 Hz
     * against the 100 Hz speed loop (docs/emulator.md, "BP-PID"). */
    c->bp_kp_scale_q16 = 22118400;     /* 337.5: g = 0.5 gives 169, 2/3 the PID's 225 */
    c->bp_ki_scale_q16 = 3686400;      /* 56.25 */
    c->bp_kd_scale_q16 = 491520;       /* 7.5 */
    c->bp_seed = 1;
    c->pid_d_filter_us = 20000;        /* >= Kd_max * T keeps the discrete D loop stable */
    c->sync_stop_us = 100000;          /* synchronised stop: 100 ms (contracts.md section 2) */
    /* commissioning (docs/commissioning.md) */
    c->i_offset_max_counts = 150;      /* 1.5 A: a sensor or amplifier further off is broken */
    c->encoder_absolute = 0;           /* incremental encoder: align at the first enable */
    c->align_current_ma = 5000;
    c->align_sweep_us = 500000;
    c->brake_fitted = 1;
    c->brake_release_us = 60000;       /* brake data: opens in 40 ms +- 10 %, plus margin */
    c->brake_engage_us = 40000;        /* closes in 20 ms, plus margin */
    c->fault_reaction = 2;             /* stop, brake, power off: a leg carries load */
    c->home_method = 5;                /* cam switch active below -90 mm + index */
    c->home_offset_um = 0;
    c->home_speed_fast_um_s = 10000;
    c->home_speed_slow_um_s = 2000;
    c->home_accel_um_s2 = 100000;
    c->home_index_dist_um = 0;
    c->index_tol_counts = 4;
    c->bp_grad = SD_BP_GRAD_DEFAULT;
    c->bp_sign = SD_BP_SIGN_DEFAULT;
    c->ff_vel_q16 = 0;                 /* feed-forward off: the paper's loops */
    c->ff_acc_q16 = 0;
    c->ff_filter_us = 5000;            /* one 5 ms CSP cycle: spreads each set-point's slope change */
    /* encoder plausibility (encplaus.h, docs/reliability.md): the motor of Table 1 */
    c->motor_r_mohm = 1820;
    c->motor_l_uh = 8750;
    c->motor_flux_uwb = 182700;
    c->enc_emf_window_mv = 30000;      /* 30 V: 10 % of the bus; a frozen counter leaves the whole EMF */
    c->enc_emf_time_us = 2000;         /* 2 ms: twice the current loop's and the speed loop's transients */
    c->enc_jump_counts = 64;           /* 123 rad/s in 200 us: 7x the rotor's own full-torque acceleration */
}

sd_err_t sd_drive_validate(const sd_drive_config_t *c)
{
    if (c == 0) return SD_ERR_PARAM;
    if (c->current_loop_hz < 1000 || c->current_loop_hz > 100000) return SD_ERR_PARAM;
    if (c->speed_div < 1 || c->speed_div > 1000 || c->pos_div < 1) return SD_ERR_PARAM;
    /* position period at most 65 ms (keeps the PID integrator arithmetic in range) */
    if ((uint64_t)c->pos_div * 1000000u > (uint64_t)65000 * c->current_loop_hz) return SD_ERR_PARAM;
    if (c->pole_pairs < 1 || c->pole_pairs > 64) return SD_ERR_PARAM;
    if (c->encoder_cpr < 4u * c->pole_pairs || c->encoder_cpr > (1u << 24)) return SD_ERR_PARAM;
    if (c->i_fullscale_ma < 1 || c->i_fullscale_ma > 1000000) return SD_ERR_PARAM;
    if (c->vbus_fullscale_mv < 1 || c->vbus_fullscale_mv > 2000000) return SD_ERR_PARAM;
    if (c->screw_lead_um < 1 || c->screw_lead_um > 100000) return SD_ERR_PARAM;
    if (c->reduction_x1000 < 1 || c->reduction_x1000 > 100000) return SD_ERR_PARAM;
    if (c->i_limit_ma < 1 || c->iq_max_ma < 1 || c->iq_max_ma > (1u << 29)) return SD_ERR_PARAM;
    if (c->speed_limit_mrad_s < 1 || c->speed_max_mrad_s < 1 || c->speed_max_mrad_s > (1u << 29)) return SD_ERR_PARAM;
    if (c->stroke_min_um >= c->stroke_max_um) return SD_ERR_PARAM;
    if (c->vbus_min_mv >= c->vbus_max_mv) return SD_ERR_PARAM;
    if (c->cur_kp_q16 < 0 || c->cur_ki_q16 < 0 || c->spd_kp_q16 < 0 || c->spd_ki_q16 < 0) return SD_ERR_PARAM;
    if (c->posctrl > SD_POSCTRL_BPPID) return SD_ERR_PARAM;
    if (c->pid_kp_q16 < 0 || c->pid_ki_q16 < 0 || c->pid_kd_q16 < 0) return SD_ERR_PARAM;
    if (c->bp_eta_q16 < 0 || c->bp_eta_q16 > 65536 || c->bp_alpha_q16 < 0 || c->bp_alpha_q16 > 65536) return SD_ERR_PARAM;
    if (c->bp_kp_scale_q16 < 0 || c->bp_ki_scale_q16 < 0 || c->bp_kd_scale_q16 < 0) return SD_ERR_PARAM;
    if (c->pid_d_filter_us > 10000000u) return SD_ERR_PARAM;
    if (c->sync_stop_us < 1000u || c->sync_stop_us > 10000000u) return SD_ERR_PARAM;
    /* limits that can never trip: the current reading ends at the ADC full
     * scale less the largest accepted sensor zero error; the bus reading at
     * 4095 counts, and one count is the smallest under-voltage it can see */
    if (c->i_offset_max_counts < 1 || c->i_offset_max_counts > 1000) return SD_ERR_PARAM;
    if ((uint64_t)c->i_limit_ma * 2048u >= (uint64_t)c->i_fullscale_ma * (2047u - c->i_offset_max_counts))
        return SD_ERR_PARAM;
    if ((uint64_t)c->vbus_max_mv * 4096u >= (uint64_t)c->vbus_fullscale_mv * 4095u) return SD_ERR_PARAM;
    if ((uint64_t)c->vbus_min_mv * 4096u < c->vbus_fullscale_mv) return SD_ERR_PARAM;
    if (c->encoder_absolute > 1 || c->brake_fitted > 1) return SD_ERR_PARAM;
    if (c->align_current_ma < 100 || c->align_current_ma >= c->i_limit_ma) return SD_ERR_PARAM;
    if (c->align_sweep_us < 50000u || c->align_sweep_us > 2000000u) return SD_ERR_PARAM;
    if (c->brake_release_us > 10000000u || c->brake_engage_us > 10000000u) return SD_ERR_PARAM;
    if (c->fault_reaction < 0 || c->fault_reaction > 2) return SD_ERR_PARAM;
    if (!sd_home_supported(c->home_method)) return SD_ERR_PARAM;
    if (c->home_speed_fast_um_s < 1 || c->home_speed_fast_um_s > 1000000u) return SD_ERR_PARAM;
    if (c->home_speed_slow_um_s < 1 || c->home_speed_slow_um_s > 1000000u) return SD_ERR_PARAM;
    if (c->home_accel_um_s2 < 1000u || c->home_accel_um_s2 > 100000000u) return SD_ERR_PARAM;
    if (c->home_offset_um < -10000000 || c->home_offset_um > 10000000) return SD_ERR_PARAM;
    if (c->index_tol_counts * 4u >= c->encoder_cpr) return SD_ERR_PARAM;
    if (c->bp_grad > SD_BP_GRAD_PAPER || c->bp_sign > SD_BP_SIGN_PAPER) return SD_ERR_PARAM;
    /* the consistent gradient with the paper's flipping sign unlearns the gains to 0 and
     * trips the legs on following error (docs/bppid-sensitivity.md): not accepted */
    if (c->bp_grad == SD_BP_GRAD_CONSISTENT && c->bp_sign == SD_BP_SIGN_PAPER) return SD_ERR_PARAM;
    if (c->ff_vel_q16 < 0 || c->ff_vel_q16 > 2 * 65536 || c->ff_acc_q16 < 0 || c->ff_filter_us > 1000000u)
        return SD_ERR_PARAM;
    if (c->motor_r_mohm > 1000000u || c->motor_l_uh > 1000000u || c->motor_flux_uwb > 10000000u) return SD_ERR_PARAM;
    if (c->enc_emf_window_mv > 1000000u || c->enc_emf_time_us > 1000000u) return SD_ERR_PARAM;
    if (c->enc_jump_counts > 0 && c->enc_jump_counts * 4u >= c->encoder_cpr) return SD_ERR_PARAM;
    return SD_OK;
}

static void apply_config(sd_drive_t *d, const sd_drive_config_t *c)
{
    d->cfg = *c;
    d->dt_us = (1000000u + c->current_loop_hz / 2) / c->current_loop_hz;
    d->speed_dt_us = (uint32_t)(((uint64_t)c->speed_div * 1000000u + c->current_loop_hz / 2) / c->current_loop_hz);
    d->pos_dt_us = (uint32_t)(((uint64_t)c->pos_div * 1000000u + c->current_loop_hz / 2) / c->current_loop_hz);
    uint64_t red = c->reduction_x1000, lead = c->screw_lead_um, cpr = c->encoder_cpr;
    d->ma_per_count = fm_scale_make(c->i_fullscale_ma, 2048, 0);
    /* mA per 1/16 count in Q16: i_fullscale / 32768 * 65536 (exact for an even full scale) */
    d->ma_per_q4_q16 = (int32_t)(c->i_fullscale_ma * 2u);
    d->counts_per_t16 = fm_scale_make(cpr, (uint64_t)c->pole_pairs * 65536u, 0);
    d->pos_hz = (int32_t)((c->current_loop_hz + c->pos_div / 2u) / c->pos_div);
    d->mv_per_count = fm_scale_make(c->vbus_fullscale_mv, 4096, 0);
    d->rad_per_count = fm_scale_make((uint64_t)TWO_PI_Q32, cpr, 32);
    /* eq. 19: theta = stroke * 2 pi * ratio / lead; mrad per um = 2 pi red_x1000 / lead_um */
    d->rad_per_um = fm_scale_make((uint64_t)TWO_PI_Q32 * red, lead * 1000, 32);
    d->um_per_count = fm_scale_make(lead * 1000, cpr * red, 0);
    d->mrad_s_per_count = fm_scale_make((uint64_t)TWO_PI_Q32 * 1000 * c->current_loop_hz, cpr * c->speed_div, 32);
    d->um_s_per_mrad_s = fm_scale_make(lead << 32, (uint64_t)TWO_PI_Q32 * red, 0);
    d->mrad_s_per_um_s = fm_scale_make((uint64_t)TWO_PI_Q32 * red, lead, 32);

    sd_enc_init(&d->enc, c->encoder_cpr, c->pole_pairs, c->elec_offset_counts);
    sd_foc_init(&d->foc, c->cur_kp_q16, c->cur_ki_q16, d->dt_us);
    sd_speed_init(&d->spd, c->spd_kp_q16, c->spd_ki_q16, d->speed_dt_us);
    sd_pid_init(&d->pid, c->pid_kp_q16, c->pid_ki_q16, c->pid_kd_q16, d->pos_dt_us, c->pid_d_filter_us);
    int32_t sc[3] = { c->bp_kp_scale_q16, c->bp_ki_scale_q16, c->bp_kd_scale_q16 };
    sd_bppid_init(&d->bp, sc, c->bp_eta_q16, c->bp_alpha_q16, c->bp_seed, d->pos_dt_us, c->pid_d_filter_us);
    sd_bppid_set_form(&d->bp, c->bp_grad, c->bp_sign);
    sd_ff_init(&d->ff, c->ff_vel_q16, c->ff_acc_q16, d->pos_dt_us, c->ff_filter_us);
    sd_traj_init(&d->traj, d->pos_dt_us);
    sd_traj_set_stop(&d->traj, c->sync_stop_us, c->stroke_min_um, c->stroke_max_um);
    sd_prot_init(&d->prot);
    sd_encp_cfg_t ep = { c->motor_r_mohm, c->motor_l_uh, c->motor_flux_uwb, c->pole_pairs, c->enc_emf_window_mv,
                         c->enc_emf_time_us, c->enc_jump_counts, d->speed_dt_us };
    sd_encp_config(&d->encp, &ep);
    d->posctrl = c->posctrl;
    sd_seq_config(d);
}

sd_err_t sd_drive_init(sd_drive_t *d, const sd_drive_config_t *cfg)
{
    if (d == 0) return SD_ERR_PARAM;
    uint8_t *p = (uint8_t *)d;
    for (size_t i = 0; i < sizeof *d; i++) p[i] = 0;
    if (sd_drive_validate(cfg) != SD_OK) return SD_ERR_PARAM;
    apply_config(d, cfg);
    d->mode = SD_MODE_POSITION;
    d->ia_zero_q4 = d->ib_zero_q4 = SD_CALIB_MID_Q4;
    d->aligned = cfg->encoder_absolute;
    /* 35/37 chosen deliberately: the power-up position is home */
    d->homed = (cfg->home_method == 35 || cfg->home_method == 37);
    d->zero_counts = 0;
    d->initialised = 1;
    return SD_OK;
}

/* Fields that may change while the power stage is on (they take effect at
 * the next use): homing, brake timing, fault reaction, index tolerance. */
static void runtime_fields(sd_drive_config_t *dst, const sd_drive_config_t *src)
{
    dst->home_method = src->home_method;
    dst->home_offset_um = src->home_offset_um;
    dst->home_speed_fast_um_s = src->home_speed_fast_um_s;
    dst->home_speed_slow_um_s = src->home_speed_slow_um_s;
    dst->home_accel_um_s2 = src->home_accel_um_s2;
    dst->home_index_dist_um = src->home_index_dist_um;
    dst->brake_release_us = src->brake_release_us;
    dst->brake_engage_us = src->brake_engage_us;
    dst->fault_reaction = src->fault_reaction;
    dst->index_tol_counts = src->index_tol_counts;
}

static int same_config(const sd_drive_config_t *a, const sd_drive_config_t *b)
{
    const uint8_t *p = (const uint8_t *)a, *q = (const uint8_t *)b;
    for (size_t i = 0; i < sizeof *a; i++)
        if (p[i] != q[i]) return 0;
    return 1;
}

sd_err_t sd_drive_configure(sd_drive_t *d, const sd_drive_config_t *cfg)
{
    if (d == 0 || !d->initialised) return SD_ERR_STATE;
    if (cfg == 0) return SD_ERR_PARAM;
    if (d->seq != SD_SEQ_OFF) {
        /* power on: only the fields that are read at their next use */
        sd_drive_config_t c = d->cfg;
        runtime_fields(&c, cfg);
        if (!same_config(&c, cfg)) return SD_ERR_STATE;
        if (sd_drive_validate(cfg) != SD_OK) return SD_ERR_PARAM;
        d->cfg = *cfg;
        sd_seq_config(d);
        return SD_OK;
    }
    if (sd_drive_validate(cfg) != SD_OK) return SD_ERR_PARAM;
    /* a new d-axis offset: known for an absolute encoder, to be identified otherwise */
    if (cfg->elec_offset_counts != d->cfg.elec_offset_counts || cfg->encoder_cpr != d->cfg.encoder_cpr ||
        cfg->pole_pairs != d->cfg.pole_pairs || cfg->encoder_absolute != d->cfg.encoder_absolute)
        d->aligned = cfg->encoder_absolute;
    /* keep the encoder history so the position stays continuous */
    sd_enc_t enc = d->enc;
    apply_config(d, cfg);
    if (enc.valid && enc.cpr == cfg->encoder_cpr) {
        sd_enc_init(&d->enc, cfg->encoder_cpr, cfg->pole_pairs, cfg->elec_offset_counts);
        sd_enc_update(&d->enc, enc.raw_prev);
    }
    d->speed_cnt = d->pos_cnt = 0;
    d->pos_at_speed_tick = d->enc.pos_counts;
    return SD_OK;
}

void sd_drive_get_config(const sd_drive_t *d, sd_drive_config_t *cfg)
{
    *cfg = d->cfg;
}

static int32_t counts_to_um(const sd_drive_t *d, int32_t counts)
{
    return fm_scale_apply(counts, &d->um_per_count, 0);
}

int32_t sd_drive_counts_to_um(const sd_drive_t *d, int32_t counts)
{
    return counts_to_um(d, counts);
}

static int32_t counts_to_rad_q16(const sd_drive_t *d, int32_t counts)
{
    return fm_scale_apply(counts, &d->rad_per_count, 16);
}

static int32_t um_q16_to_rad_q16(const sd_drive_t *d, int64_t um_q16)
{
    /* the reference in um Q12 keeps |x| < 2^32 over the whole int32 um range */
    return fm_scale_apply(um_q16 >> 4, &d->rad_per_um, 4);
}

static int32_t um_s_to_mrad_s(const sd_drive_t *d, int32_t v_um_s)
{
    return fm_scale_apply(v_um_s, &d->mrad_s_per_um_s, 0);
}

/* acc is d->faults, or d->faults_slow in the split slow step (sd_drive_slow_step
 * runs preemptible by the fast path, so it never read-modify-writes d->faults).
 * The power-stage sequence (seq.c) reacts to the new bits in the fast path. */
static void latch(sd_drive_t *d, uint32_t *acc, uint32_t bits)
{
    (void)d;
    *acc |= bits;
}

void sd_drive_reset_loops(sd_drive_t *d)
{
    sd_foc_reset(&d->foc);
    sd_speed_reset(&d->spd);
    sd_pid_reset(&d->pid);
    sd_bppid_restart(&d->bp, 0, 0, 0);
    sd_ff_reset(&d->ff);
    sd_prot_init(&d->prot);
    sd_encp_reset(&d->encp);
    d->speed_ref_mrad_s = 0;
    d->iq_ref_ma = 0;
}

/* Index plausibility: every index pulse at the count of the first one,
 * modulo a revolution, within index_tol_counts; and no further from the
 * previous capture than one turn per index pulse seen in between (a counter
 * that lost or gained whole turns passes the modulo test). A frozen counter
 * whose index still pulses captures the same count each time, which a
 * reversal at the index also does: that is the back-EMF rule's (encplaus.h). */
static void index_check(sd_drive_t *d, uint32_t *faults)
{
    if (d->slow_idx_seq == d->idx_seq_seen) return;
    uint32_t pulses = (uint16_t)(d->slow_idx_seq - d->idx_seq_seen);
    d->idx_seq_seen = d->slow_idx_seq;
    uint32_t last = d->idx_last_count;
    d->idx_last_count = d->slow_idx_count;
    if (!d->idx_ref_valid) {
        d->idx_ref_count = (int32_t)d->slow_idx_count;
        d->idx_ref_valid = 1;
        return;
    }
    int32_t dev = (int32_t)sd_enc_mod(&d->enc, (int64_t)(int32_t)d->slow_idx_count - d->idx_ref_count);
    if (dev > (int32_t)(d->enc.cpr / 2u)) dev -= (int32_t)d->enc.cpr;
    if (dev > (int32_t)d->cfg.index_tol_counts || dev < -(int32_t)d->cfg.index_tol_counts) {
        d->cm_err = SD_CM_INDEX_DRIFT;
        latch(d, faults, SD_FAULT_ENCODER);
        return;
    }
    int64_t turn = (int64_t)(int32_t)(d->slow_idx_count - last);
    if (turn < 0) turn = -turn;
    if (turn > (int64_t)pulses * d->enc.cpr + d->cfg.index_tol_counts) {
        d->cm_err = SD_CM_INDEX_TURNS;
        latch(d, faults, SD_FAULT_ENCODER);
    }
}

/* Encoder plausibility (encplaus.h) at the speed tick: jumps whenever the
 * stage is on, the back-EMF rule while the current loop runs on the encoder. */
static void encoder_check(sd_drive_t *d, int32_t dc, uint32_t *faults)
{
    int r = sd_encp_counts(&d->encp, dc);
    if (d->out_mode == SD_OUT_OFF) return;
    if (r == SD_ENCP_OK && d->out_mode == SD_OUT_FOC && d->loops)
        r = sd_encp_emf(&d->encp, d->speed_act_mrad_s, d->foc.id_ma, d->foc.iq_ma, d->foc.vd_mv, d->foc.vq_mv);
    if (r == SD_ENCP_OK) return;
    d->cm_err = r == SD_ENCP_JUMP ? SD_CM_ENC_JUMP : SD_CM_ENC_EMF;
    latch(d, faults, SD_FAULT_ENCODER);
}

/* Homing found its point and stopped: position 0x607C there from now on. */
FM_NOINLINE static void home_apply(sd_drive_t *d)
{
    const sd_drive_config_t *c = &d->cfg;
    /* home offset in counts: um * cpr * reduction / (lead * 1000), rounded */
    int64_t num = (int64_t)c->home_offset_um * c->encoder_cpr * c->reduction_x1000;
    int64_t den = (int64_t)c->screw_lead_um * 1000;
    int64_t off = (num >= 0 ? num + den / 2 : num - den / 2) / den;
    d->zero_counts = (int32_t)((uint32_t)d->home.home_raw - (uint32_t)(int32_t)off);
    d->homed = 1;
    if (c->home_method == 5 || c->home_method == 6)
        d->cfg.home_index_dist_um = d->home.dist_um != 0 ? d->home.dist_um : 1;
    d->pos_act_um = counts_to_um(d, sd_drive_pos_counts(d, d->enc.pos_counts));
    sd_traj_hold(&d->traj, d->pos_act_um);
    d->pos_ref_um = d->pos_act_um;
    sd_pid_reset(&d->pid);
    sd_bppid_restart(&d->bp, d->bp.u_q16, 0, 0);
    sd_seq_check_range(d);
}

/* Stroke limits once homed (before, the origin is where the leg powered up);
 * from outside them (recovery) only motion back towards the range. */
static void stroke_check(sd_drive_t *d, uint32_t *faults)
{
    const sd_drive_config_t *c = &d->cfg;
    int32_t x = d->pos_act_um;
    if (!d->homed) return;
    if (d->oor == 0) {
        latch(d, faults, sd_prot_stroke(x, c->stroke_min_um, c->stroke_max_um));
        return;
    }
    if (x >= c->stroke_min_um && x <= c->stroke_max_um) { d->oor = 0; return; }
    if (d->oor < 0) {
        if (x < d->oor_bound_um) latch(d, faults, SD_FAULT_STROKE_LIMIT);
        else if (x - 1000 > d->oor_bound_um) d->oor_bound_um = x - 1000;
    } else {
        if (x > d->oor_bound_um) latch(d, faults, SD_FAULT_STROKE_LIMIT);
        else if (x + 1000 < d->oor_bound_um) d->oor_bound_um = x + 1000;
    }
}

/* pos_counts: the encoder position at the tick the loop was due (the split
 * runs this later, from a snapshot) */
static void position_tick(sd_drive_t *d, int32_t raw_counts, uint32_t *faults)
{
    const sd_drive_config_t *c = &d->cfg;
    int32_t pos_counts = sd_drive_pos_counts(d, raw_counts);
    if (d->stop_req || d->seq == SD_SEQ_STOP) sd_seq_slow(d);
    index_check(d, faults);
    d->pos_act_um = counts_to_um(d, pos_counts);
    if (!d->loops) {
        sd_traj_hold(&d->traj, d->pos_act_um);
        d->pos_ref_um = d->pos_act_um;
        return;
    }
    int homing = d->mode == SD_MODE_HOMING && d->home.state == SD_HOME_BUSY;
    if (!homing) stroke_check(d, faults);
    int64_t ref_q16;
    int32_t ff_um_s;
    if (homing) {
        int32_t idx_um = counts_to_um(d, sd_drive_pos_counts(d, (int32_t)d->slow_idx_count));
        sd_home_step(&d->home, d->pos_act_um, (uint32_t)raw_counts, d->din & SD_DIN_HOME,
                     d->slow_idx_seq, idx_um, d->slow_idx_count);
        if (d->home.state == SD_HOME_DONE) { home_apply(d); return; }
        if (d->home.state == SD_HOME_ERROR) {
            d->cm_err = d->home.err;
            latch(d, faults, SD_FAULT_HOMING);
        }
        if (d->home.state != SD_HOME_BUSY) sd_traj_hold(&d->traj, sd_home_ref_um(&d->home));
        ref_q16 = d->home.ref_q16;
        ff_um_s = sd_home_vel_um_s(&d->home);
        d->pos_ref_um = sd_home_ref_um(&d->home);
    } else if (d->mode == SD_MODE_VELOCITY && !d->traj.qs_active) {
        /* reference follows the actual position so a switch to CSP is bumpless */
        int32_t v = sd_traj_vel_um_s(&d->traj, 1);
        if ((d->oor < 0 && v < 0) || (d->oor > 0 && v > 0)) v = 0;   /* recovery: only back */
        d->traj.ref_um_q16 = (int64_t)d->pos_act_um * 65536;
        d->pos_ref_um = d->pos_act_um;
        d->speed_ref_mrad_s = fm_clamp32(um_s_to_mrad_s(d, v), -(int32_t)c->speed_max_mrad_s,
                                         (int32_t)c->speed_max_mrad_s);
        return;
    } else {
        sd_traj_step(&d->traj);
        d->pos_ref_um = sd_traj_ref_um(&d->traj);
        ref_q16 = d->traj.ref_um_q16;
        ff_um_s = sd_traj_vel_um_s(&d->traj, d->mode == SD_MODE_VELOCITY);
    }
    int32_t r = um_q16_to_rad_q16(d, ref_q16);
    int32_t y = counts_to_rad_q16(d, pos_counts);
    /* output clamp in rad/s Q16: speed_max mrad/s * 65536 / 1000 */
    int32_t umax_q16 = fm_sat32(((int64_t)c->speed_max_mrad_s * 4294967) >> 16);
    int32_t u_q16 = (d->posctrl == SD_POSCTRL_BPPID) ? sd_bppid_step(&d->bp, r, y, umax_q16)
                                                     : sd_pid_step(&d->pid, fm_sub_sat(r, y), umax_q16);
    int32_t u_mrad_s = fm_sat32(((int64_t)u_q16 * 1000 + 32768) >> 16);
    int32_t ff = um_s_to_mrad_s(d, ff_um_s);
    /* plus the feed-forward from the reference itself (ff.h; 0 unless configured) */
    ff = fm_add_sat(ff, sd_ff_step(&d->ff, r));
    d->speed_ref_mrad_s = fm_clamp32(fm_add_sat(u_mrad_s, ff), -(int32_t)c->speed_max_mrad_s,
                                     (int32_t)c->speed_max_mrad_s);
    latch(d, faults, sd_prot_following(&d->prot, d->pos_ref_um, d->pos_act_um, c->following_window_um,
                               c->following_time_us, d->pos_dt_us));
}

static void speed_tick(sd_drive_t *d, int32_t pos_counts, uint32_t *faults)
{
    int32_t dc = (int32_t)((uint32_t)pos_counts - (uint32_t)d->pos_at_speed_tick);
    d->pos_at_speed_tick = pos_counts;
    d->speed_act_mrad_s = fm_scale_apply(dc, &d->mrad_s_per_count, 0);
    encoder_check(d, dc, faults);
    if (d->out_mode == SD_OUT_OFF) return;
    latch(d, faults, sd_prot_speed(d->speed_act_mrad_s, d->cfg.speed_limit_mrad_s));
    if (!d->loops) return;
    int32_t iq_max = (int32_t)d->cfg.iq_max_ma;
    int32_t iq = sd_speed_step(&d->spd, d->speed_ref_mrad_s, d->speed_act_mrad_s, iq_max);
    /* acceleration feed-forward (ff.h), only in position mode where the position loop sets it */
    int32_t iq_ff = d->mode == SD_MODE_POSITION ? d->ff.iq_ff_ma : 0;
    d->iq_ref_ma = fm_clamp32(fm_add_sat(iq, iq_ff), -iq_max, iq_max);
}

/* Tick part 1: encoder and ADC samples into engineering units (currents
 * from the calibrated zeros, in 1/16 count). */
static void measure(sd_drive_t *d, const sd_tick_in_t *in)
{
    d->tick_count++;
    sd_enc_update(&d->enc, in->enc_count);
    /* |x| <= 65535, k <= 2e6: one 32x32->64 multiply, rounded */
    int32_t k = d->ma_per_q4_q16;
    d->ia_ma = (int32_t)(((int64_t)((int32_t)in->adc_ia * 16 - d->ia_zero_q4) * k + 32768) >> 16);
    d->ib_ma = (int32_t)(((int64_t)((int32_t)in->adc_ib * 16 - d->ib_zero_q4) * k + 32768) >> 16);
    d->ic_ma = -d->ia_ma - d->ib_ma;
    d->vbus_mv = fm_scale_apply(in->adc_vbus, &d->mv_per_count, 0);
}

static uint32_t inv_vbus(const sd_drive_t *d)
{
    return fm_recip_q40(d->vbus_mv > 1000 ? (uint32_t)d->vbus_mv : 1000u);
}

/* Tick part 2: break input, current and bus protections, then the decimation
 * counters: which slow loops are due this tick (SD_SLOW_* bits), with the
 * inputs they will run on. */
static uint32_t protect_and_count(sd_drive_t *d, const sd_tick_in_t *in)
{
    const sd_drive_config_t *c = &d->cfg;
    if (in->din & SD_DIN_BREAK) d->faults |= SD_FAULT_BREAK;
    if (d->out_mode != SD_OUT_OFF) {
        latch(d, &d->faults, sd_prot_current(d->ia_ma, d->ib_ma, d->ic_ma, c->i_limit_ma));
        latch(d, &d->faults, sd_prot_vbus(d->vbus_mv, c->vbus_min_mv, c->vbus_max_mv));
    }
    uint32_t due = 0;
    if (++d->pos_cnt >= c->pos_div) { d->pos_cnt = 0; due |= SD_SLOW_POSITION; }
    if (++d->speed_cnt >= c->speed_div) { d->speed_cnt = 0; due |= SD_SLOW_SPEED; }
    if (due) {
        d->slow_pos_counts = d->enc.pos_counts;
        if (due & SD_SLOW_POSITION) {          /* what only the position loop reads */
            d->din = in->din;
            d->slow_idx_seq = in->enc_index_seq;
            d->slow_idx_count = in->enc_index_count;
        }
    }
    return due;
}

/* Tick part 4: the power stage: FOC on the iq reference the slow loops last
 * produced, or the zero vector (calibration), or a commanded field (alignment). */
static void foc_out(sd_drive_t *d, sd_tick_out_t *out)
{
    uint8_t m = d->out_mode;
    if (m == SD_OUT_FOC) {
        sd_foc_step(&d->foc, d->ia_ma, d->ib_ma, d->enc.theta_e, d->vbus_mv, d->inv_vbus_q40, d->id_ref_ma,
                    d->iq_ref_ma);
    } else if (m == SD_OUT_FORCED) {
        sd_foc_step(&d->foc, d->ia_ma, d->ib_ma, sd_align_theta(&d->aln), d->vbus_mv, d->inv_vbus_q40,
                    sd_align_id_ma(&d->aln), 0);
    } else {
        /* measurements still shown while off */
        sd_clarke(d->ia_ma, d->ib_ma, &d->foc.ialpha_ma, &d->foc.ibeta_ma);
        sd_park(d->foc.ialpha_ma, d->foc.ibeta_ma, d->enc.theta_e, &d->foc.id_ma, &d->foc.iq_ma);
        d->foc.vd_mv = d->foc.vq_mv = 0;
        uint16_t z = m == SD_OUT_ZERO ? 16384u : 0u;    /* zero vector: every leg at 50 % */
        for (int k = 0; k < 3; k++) { out->duty_q15[k] = z; d->foc.duty_q15[k] = z; }
        out->pwm_enable = m == SD_OUT_ZERO;
        out->brake_release = d->brake;
        return;
    }
    for (int k = 0; k < 3; k++) out->duty_q15[k] = d->foc.duty_q15[k];
    out->pwm_enable = 1;
    out->brake_release = d->brake;
}

void sd_drive_tick(sd_drive_t *d, const sd_tick_in_t *in, sd_tick_out_t *out)
{
    measure(d, in);
    d->inv_vbus_q40 = inv_vbus(d);
    uint32_t due = protect_and_count(d, in);
    /* tick part 3: the due slow loops, so this tick's FOC uses their result */
    if (due & SD_SLOW_POSITION) position_tick(d, d->enc.pos_counts, &d->faults);
    if (due & SD_SLOW_SPEED) speed_tick(d, d->enc.pos_counts, &d->faults);
    if (d->seq != SD_SEQ_READY || d->faults != d->faults_seen) sd_seq_tick(d, in);
    foc_out(d, out);
}

uint32_t sd_drive_tick_fast(sd_drive_t *d, const sd_tick_in_t *in, sd_tick_out_t *out)
{
    measure(d, in);
    /* faults the slow step latched since the last tick (it never writes d->faults) */
    uint32_t fs = d->faults_slow;
    if (fs) { d->faults |= fs; d->faults_slow = 0; }
    uint32_t due = protect_and_count(d, in);
    /* 1/vbus once per speed period (the bus moves far slower than 200 us; the
     * reciprocal costs ~50 Cortex-M4 instructions); sd_drive_enable sets it
     * from the last measured bus; 0 = never set (enabled before any tick) */
    if ((due & SD_SLOW_SPEED) || (d->out_mode != SD_OUT_OFF && d->inv_vbus_q40 == 0)) d->inv_vbus_q40 = inv_vbus(d);
    /* the sequence runs outside READY and on a new fault bit (one branch) */
    if (((uint32_t)d->seq ^ SD_SEQ_READY) | (d->faults ^ d->faults_seen)) sd_seq_tick(d, in);
    foc_out(d, out);
    return due;
}

void sd_drive_slow_step(sd_drive_t *d, uint32_t due)
{
    int32_t pos = d->slow_pos_counts;
    if (due & SD_SLOW_POSITION) position_tick(d, pos, &d->faults_slow);
    if (due & SD_SLOW_SPEED) speed_tick(d, pos, &d->faults_slow);
}

void sd_drive_quick_stop(sd_drive_t *d, uint32_t decel_um_s2)
{
    if (d == 0 || !d->initialised) return;
    if (d->mode == SD_MODE_HOMING) { sd_home_halt(&d->home); return; }
    if (d->mode == SD_MODE_VELOCITY && !d->traj.qs_active) {
        /* the position loop takes over from a reference at the actual position:
         * start it without stale history (no derivative kick) */
        sd_pid_reset(&d->pid);
        sd_bppid_restart(&d->bp, 0, 0, 0);
        /* recovery: an outward set-point was held at zero, the ramp starts there */
        int32_t v = d->traj.vel_sp_um_s;
        if ((d->oor < 0 && v < 0) || (d->oor > 0 && v > 0)) sd_traj_set_velocity(&d->traj, 0);
        sd_ff_reset(&d->ff);
    }
    sd_traj_quick_stop(&d->traj, decel_um_s2, d->mode == SD_MODE_VELOCITY);
}

sd_err_t sd_drive_set_mode(sd_drive_t *d, sd_mode_t mode)
{
    if (d == 0 || !d->initialised) return SD_ERR_STATE;
    if (mode != SD_MODE_POSITION && mode != SD_MODE_VELOCITY && mode != (sd_mode_t)SD_MODE_HOMING)
        return SD_ERR_PARAM;
    if (d->seq == SD_SEQ_STOP || d->seq == SD_SEQ_ENGAGE) return SD_ERR_STATE;   /* stopping */
    if ((uint8_t)mode != d->mode) {
        if (d->home.state == SD_HOME_BUSY) d->home.state = SD_HOME_IDLE;
        if (d->mode == SD_MODE_HOMING && d->loops) d->pos_act_um = d->pos_ref_um;
        else d->pos_act_um = counts_to_um(d, sd_drive_pos_counts(d, d->enc.pos_counts));
        d->mode = (uint8_t)mode;
        sd_traj_hold(&d->traj, d->pos_act_um);
        sd_pid_reset(&d->pid);
        sd_bppid_restart(&d->bp, 0, 0, 0);
        sd_ff_reset(&d->ff);
    } else {
        d->traj.qs_active = 0;
    }
    return SD_OK;
}

sd_err_t sd_drive_set_position_um(sd_drive_t *d, int32_t target_um, int32_t vel_ff_um_s, uint32_t interp_us)
{
    if (d == 0 || !d->initialised) return SD_ERR_STATE;
    if (d->seq != SD_SEQ_READY || d->mode == SD_MODE_HOMING || !d->homed) return SD_ERR_STATE;
    if (target_um < d->cfg.stroke_min_um || target_um > d->cfg.stroke_max_um) {
        /* recovery from outside the limits: towards the range only */
        int back = (d->oor < 0 && target_um < d->cfg.stroke_min_um && target_um >= d->pos_ref_um) ||
                   (d->oor > 0 && target_um > d->cfg.stroke_max_um && target_um <= d->pos_ref_um);
        if (!back) return SD_ERR_RANGE;
    }
    sd_traj_set_position(&d->traj, target_um, vel_ff_um_s, interp_us);
    return SD_OK;
}

sd_err_t sd_drive_set_velocity_um_s(sd_drive_t *d, int32_t vel_um_s)
{
    if (d == 0 || !d->initialised) return SD_ERR_STATE;
    if (d->seq != SD_SEQ_READY || d->mode == SD_MODE_HOMING) return SD_ERR_STATE;
    sd_traj_set_velocity(&d->traj, vel_um_s);
    return SD_OK;
}

sd_err_t sd_drive_set_posctrl(sd_drive_t *d, sd_posctrl_t ctrl)
{
    if (d == 0 || !d->initialised) return SD_ERR_STATE;
    if (ctrl != SD_POSCTRL_PID && ctrl != SD_POSCTRL_BPPID) return SD_ERR_PARAM;
    if ((uint8_t)ctrl == d->posctrl) return SD_OK;
    /* bumpless: the new controller starts from the present speed command */
    if (ctrl == SD_POSCTRL_BPPID) {
        sd_bppid_restart(&d->bp, d->pid.u_q16, d->pid.e1_q16, d->pid.d_q16);
    } else {
        /* PID integral := BP output minus the PID's own P and D terms */
        int64_t pd = (((int64_t)d->pid.kp_q16 * d->bp.e1_q16) >> 16) + (((int64_t)d->pid.kd_q16 * d->bp.d_q16) >> 16);
        sd_pid_reset(&d->pid);
        d->pid.integ_q32 = ((int64_t)d->bp.u_q16 - pd) * 65536;
        d->pid.e1_q16 = d->bp.e1_q16;
        d->pid.d_q16 = d->bp.d_q16;
        d->pid.primed = 1;
    }
    d->posctrl = (uint8_t)ctrl;
    d->cfg.posctrl = (uint8_t)ctrl;
    return SD_OK;
}

uint32_t sd_drive_faults(const sd_drive_t *d)
{
    return d->faults | d->faults_slow;
}

uint32_t sd_drive_fault_reset(sd_drive_t *d)
{
    const sd_drive_config_t *c = &d->cfg;
    uint32_t still = 0, before = d->faults | d->faults_slow;
    /* the stroke limit clears: the drive enables beyond it in recovery (only
     * motion back); the following error goes with the reference, which enable
     * resets; the commissioning faults are tried again at the next enable */
    still |= sd_prot_current(d->ia_ma, d->ib_ma, d->ic_ma, c->i_limit_ma);
    still |= sd_prot_speed(d->speed_act_mrad_s, c->speed_limit_mrad_s);
    still |= sd_prot_vbus(d->vbus_mv, c->vbus_min_mv, c->vbus_max_mv);
    still |= (sd_drive_validate(c) == SD_OK) ? 0 : SD_FAULT_CONFIG;
    still |= (d->din & SD_DIN_BREAK) ? SD_FAULT_BREAK : 0;
    d->faults = before & still;
    d->faults_slow = 0;
    d->faults_seen &= d->faults;
    if ((before & SD_FAULT_ENCODER) && (d->cm_err == SD_CM_INDEX_DRIFT || d->cm_err == SD_CM_INDEX_TURNS ||
                                        d->cm_err == SD_CM_ENC_EMF || d->cm_err == SD_CM_ENC_JUMP)) {
        /* the encoder slipped (or stopped, or jumped): offset and home are gone with it */
        d->aligned = c->encoder_absolute;
        d->homed = (c->home_method == 35 || c->home_method == 37);
        d->idx_ref_valid = 0;
    }
    sd_prot_init(&d->prot);
    return d->faults;
}

void sd_drive_signals(const sd_drive_t *d, sd_signals_t *s)
{
    s->pos_ref_um = d->pos_ref_um;
    s->pos_act_um = d->pos_act_um;
    s->vel_act_um_s = fm_scale_apply(d->speed_act_mrad_s, &d->um_s_per_mrad_s, 0);
    s->speed_ref_mrad_s = d->speed_ref_mrad_s;
    s->speed_act_mrad_s = d->speed_act_mrad_s;
    s->iq_ref_ma = d->iq_ref_ma;
    s->iq_ma = d->foc.iq_ma;
    s->id_ma = d->foc.id_ma;
    s->vd_mv = d->foc.vd_mv;
    s->vq_mv = d->foc.vq_mv;
    s->vbus_mv = d->vbus_mv;
    for (int k = 0; k < 3; k++) s->duty_q15[k] = d->foc.duty_q15[k];
    s->theta_e_q16 = d->enc.theta_e;
    if (d->posctrl == SD_POSCTRL_BPPID) {
        s->kp_q16 = d->bp.k_q16[0];
        s->ki_q16 = d->bp.k_q16[1];
        s->kd_q16 = d->bp.k_q16[2];
    } else {
        s->kp_q16 = d->pid.kp_q16;
        s->ki_q16 = d->pid.ki_q16;
        s->kd_q16 = d->pid.kd_q16;
    }
    s->faults = d->faults | d->faults_slow;
    s->enabled = d->enabled;
    s->mode = d->mode;
    s->posctrl = d->posctrl;
    s->tick_count = d->tick_count;
    s->brake_released = d->brake;
    s->power_on = d->out_mode != SD_OUT_OFF;
    s->ready = d->seq == SD_SEQ_READY;
    s->seq = d->seq;
    s->aligned = d->aligned;
    s->homed = d->homed;
    s->home_state = d->home.state;
    s->cm_error = d->cm_err;
    s->i_zero_a_q4 = d->ia_zero_q4 - SD_CALIB_MID_Q4;
    s->i_zero_b_q4 = d->ib_zero_q4 - SD_CALIB_MID_Q4;
    s->elec_offset_counts = d->enc.offset_counts;
    s->iq_hold_ma = d->aln.iq_hold_ma;
    s->home_index_count = d->home.home_raw;
    s->home_dist_um = d->home.dist_um;
    s->din = d->din;
    s->out_of_range = d->oor;
    s->enc_emf_res_mv = d->encp.res_mv;
    s->enc_emf_peak_mv = d->encp.res_peak_mv;
}

sd_err_t sd_drive_home_start(sd_drive_t *d)
{
    if (d == 0 || !d->initialised) return SD_ERR_STATE;
    if (d->seq != SD_SEQ_READY || d->mode != SD_MODE_HOMING) return SD_ERR_STATE;
    const sd_drive_config_t *c = &d->cfg;
    if (!sd_home_supported(c->home_method)) return SD_ERR_PARAM;
    sd_home_cfg_t h;
    h.method = c->home_method;
    h.v_fast_um_s = c->home_speed_fast_um_s;
    h.v_slow_um_s = c->home_speed_slow_um_s;
    h.acc_um_s2 = c->home_accel_um_s2;
    h.dist_um = c->home_index_dist_um;
    h.turn_um = (int32_t)(((uint64_t)c->screw_lead_um * 1000u + c->reduction_x1000 / 2u) / c->reduction_x1000);
    h.search_um = (c->stroke_max_um - c->stroke_min_um) + 20000;
    h.dt_us = d->pos_dt_us;
    d->cm_err = SD_CM_OK;
    sd_home_start(&d->home, &h, d->pos_ref_um, d->pos_act_um, d->din & SD_DIN_HOME, d->idx_seq_seen,
                  (uint32_t)d->enc.pos_counts);
    /* the index seen by the homing: the latest capture, as the slow step sees it */
    d->home.seq_prev = d->slow_idx_seq;
    if (d->home.state == SD_HOME_DONE) home_apply(d);         /* 35, 37: here and now */
    return SD_OK;
}

void sd_drive_home_halt(sd_drive_t *d)
{
    if (d == 0 || !d->initialised) return;
    sd_home_halt(&d->home);
}

void sd_drive_request_align(sd_drive_t *d)
{
    if (d == 0 || !d->initialised) return;
    d->align_req = 1;
}

void sd_drive_note_reset(sd_drive_t *d, uint32_t cause)
{
    if (d == 0 || !d->initialised) return;
    if (cause == SD_RESET_WATCHDOG) d->faults |= SD_FAULT_WATCHDOG;
}

void sd_drive_set_bp_learning(sd_drive_t *d, bool on)
{
    d->bp.learn = on ? 1 : 0;
}

uint32_t sd_drive_bp_weights(const sd_drive_t *d, int32_t *w_q24, uint32_t n)
{
    uint32_t k = 0;
    for (int i = 0; i < SD_BP_NHID; i++)
        for (int j = 0; j < SD_BP_NIN; j++)
            if (k < n) w_q24[k++] = d->bp.w2_q24[i][j];
    for (int l = 0; l < SD_BP_NOUT; l++)
        for (int i = 0; i < SD_BP_NHID; i++)
            if (k < n) w_q24[k++] = d->bp.w3_q24[l][i];
    return k;
}
