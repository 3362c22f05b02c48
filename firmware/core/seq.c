/* Power-stage sequence of one leg drive: what happens between "enable" and
 * set-points being accepted, between "disable" (or a fault) and the bridge
 * turning off, and the holding brake in both.
 *
 *   enable:  CALIB (zero vector, current-sensor zeros) -> ALIGN (first enable
 *            with an incremental encoder, or on request) -> HOLD (loops hold
 *            the leg, brake still closed) -> RELEASE (coil on, wait the release
 *            delay with the loops holding) -> READY
 *   disable: ENGAGE (coil off, the loops hold the position while the brake
 *            closes) -> OFF
 *   fault:   power-stage fault (or 0x605E = 0): OFF at once, coil off in the
 *            same period; otherwise STOP (the reference ramps to zero velocity
 *            in sync_stop_us, the same time on every leg, never past the soft
 *            limits) -> ENGAGE -> OFF
 * The fast path (current-loop interrupt) owns the state; it runs sd_seq_tick
 * only outside READY or when a fault bit is new. The slow step starts the
 * stop ramp (it owns the reference) and reports its end. */
#include "drive.h"

#define HOLD_US         5000u     /* loops settle before the brake coil is switched on */
#define ALIGN_RAMP_US   20000u
#define ALIGN_SETTLE_US 100000u   /* after the brake release delay */
#define ALIGN_HOLD_US   100000u
#define ALIGN_LOOP_US   150000u
#define ALIGN_MEAS_US   100000u
#define OOR_MARGIN_UM   1000      /* recovery: at most this much further out */

static uint32_t us_to_ticks(const sd_drive_t *d, uint32_t us)
{
    return (uint32_t)(((uint64_t)us * d->cfg.current_loop_hz + 999999u) / 1000000u);
}

void sd_seq_config(sd_drive_t *d)
{
    const sd_drive_config_t *c = &d->cfg;
    d->release_ticks = c->brake_fitted ? us_to_ticks(d, c->brake_release_us) : 0;
    d->engage_ticks = c->brake_fitted ? us_to_ticks(d, c->brake_engage_us) : 0;
    d->hold_ticks = us_to_ticks(d, HOLD_US);
    /* the stop ramp ends within sync_stop_us; the leg gets as long again */
    d->stop_max_ticks = us_to_ticks(d, 2u * c->sync_stop_us);
    d->stop_rate_q16 = ((uint64_t)1000000u << 16) / c->sync_stop_us;
    sd_align_cfg_t *a = &d->aln_cfg;
    a->i_align_ma = (int32_t)c->align_current_ma;
    a->counts_per_eturn = (int32_t)((c->encoder_cpr + c->pole_pairs / 2u) / c->pole_pairs);
    a->ramp_ticks = us_to_ticks(d, ALIGN_RAMP_US);
    a->settle_ticks = d->release_ticks + us_to_ticks(d, ALIGN_SETTLE_US);
    a->sweep_ticks = us_to_ticks(d, c->align_sweep_us);
    a->hold_ticks = us_to_ticks(d, ALIGN_HOLD_US);
    a->loop_settle_ticks = us_to_ticks(d, ALIGN_LOOP_US);
    a->meas_ticks = us_to_ticks(d, ALIGN_MEAS_US);
}

static void start_align(sd_drive_t *d)
{
    sd_align_start(&d->aln, &d->aln_cfg);
    d->seq = SD_SEQ_ALIGN;
    d->out_mode = SD_OUT_FORCED;
    d->loops = 0;
}

/* Loops on, reference = actual position, brake still closed. */
static void start_loops(sd_drive_t *d)
{
    sd_drive_reset_loops(d);
    d->pos_act_um = sd_drive_counts_to_um(d, sd_drive_pos_counts(d, d->enc.pos_counts));
    sd_traj_hold(&d->traj, d->pos_act_um);
    d->pos_ref_um = d->pos_act_um;
    d->pos_at_speed_tick = d->enc.pos_counts;
    d->id_ref_ma = 0;
    d->out_mode = SD_OUT_FOC;
    d->loops = 1;
    sd_seq_check_range(d);
}

static void go(sd_drive_t *d, uint8_t seq)
{
    d->seq = seq;
    d->seq_ticks = 0;
}

static void off(sd_drive_t *d)
{
    go(d, SD_SEQ_OFF);
    d->out_mode = SD_OUT_OFF;
    d->loops = 0;
    d->brake = 0;
    d->enabled = 0;
    d->id_ref_ma = 0;
    d->stop_req = 0;
    d->home.state = d->home.state == SD_HOME_BUSY ? SD_HOME_IDLE : d->home.state;
}

static void engage(sd_drive_t *d)
{
    go(d, SD_SEQ_ENGAGE);
    d->brake = 0;
}

/* The soft limits from a position outside them: recovery towards the range. */
void sd_seq_check_range(sd_drive_t *d)
{
    const sd_drive_config_t *c = &d->cfg;
    d->oor = 0;
    if (!d->homed) return;
    if (d->pos_act_um < c->stroke_min_um) { d->oor = -1; d->oor_bound_um = d->pos_act_um - OOR_MARGIN_UM; }
    if (d->pos_act_um > c->stroke_max_um) { d->oor = 1; d->oor_bound_um = d->pos_act_um + OOR_MARGIN_UM; }
}

static void ready(sd_drive_t *d)
{
    go(d, SD_SEQ_READY);
    sd_seq_check_range(d);
}

/* counts for an electrical angle in turn16 (rounded) */
static int32_t t16_to_counts(const sd_drive_t *d, int32_t t16)
{
    return fm_scale_apply(t16, &d->counts_per_t16, 0);
}

static void align_fault(sd_drive_t *d, uint8_t err)
{
    d->cm_err = err;
    if (err == SD_CM_NO_MOTION) d->faults |= SD_FAULT_BRAKE;
    else if (err == SD_CM_LOAD) d->faults |= SD_FAULT_COMMUTATION;
    else d->faults |= SD_FAULT_ENCODER;
}

static void align_tick(sd_drive_t *d)
{
    sd_align_t *a = &d->aln;
    uint8_t before = a->phase;
    sd_align_step(a, d->enc.pos_counts, d->enc.theta_e, d->foc.iq_ma);
    if (a->phase == before) return;
    switch (a->phase) {
    case SD_ALN_SETTLE:                  /* the field holds the rotor: brake coil on */
        d->brake = d->cfg.brake_fitted;
        break;
    case SD_ALN_LOOP_SETTLE:             /* sweeps done: their offset, then hold in closed loop */
        sd_enc_set_offset(&d->enc, d->enc.offset_counts - t16_to_counts(d, a->mean_e_t16));
        start_loops(d);
        break;
    case SD_ALN_DONE:
        sd_enc_set_offset(&d->enc, d->enc.offset_counts + t16_to_counts(d, a->delta_t16));
        d->cfg.elec_offset_counts = d->enc.offset_counts;
        d->aligned = 1;
        d->align_req = 0;
        ready(d);
        break;
    case SD_ALN_FAIL:
        align_fault(d, a->err);
        break;
    default:
        break;
    }
}

/* React to fault bits not seen before. */
static void react(sd_drive_t *d)
{
    uint32_t fresh = d->faults & ~d->faults_seen;
    d->faults_seen = d->faults;
    if (fresh == 0) return;
    d->enabled = 0;
    switch (d->seq) {
    case SD_SEQ_READY:
    case SD_SEQ_RELEASE:
        if ((fresh & SD_FAULT_STAGE) || d->cfg.fault_reaction == 0) { off(d); return; }
        go(d, SD_SEQ_STOP);
        d->stop_req = 1;
        d->stop_done = 0;
        return;
    case SD_SEQ_ALIGN:
        /* brake open: the field (or the loops) hold while it closes, unless the stage is gone */
        if (d->brake && !(fresh & SD_FAULT_STAGE & ~(SD_FAULT_ENCODER | SD_FAULT_BRAKE | SD_FAULT_COMMUTATION)) &&
            d->cm_err != SD_CM_ENC_EMF && d->cm_err != SD_CM_ENC_JUMP)
            engage(d);                   /* (a misread encoder cannot hold the leg: off at once) */
        else
            off(d);
        return;
    case SD_SEQ_STOP:
    case SD_SEQ_ENGAGE:
        if (fresh & SD_FAULT_STAGE) off(d);
        return;
    default:
        off(d);
        return;
    }
}

void sd_seq_tick(sd_drive_t *d, const sd_tick_in_t *in)
{
    if (d->faults != d->faults_seen) react(d);
    d->seq_ticks++;
    switch (d->seq) {
    case SD_SEQ_CALIB:
        if (sd_calib_step(&d->cal, in->adc_ia, in->adc_ib, d->cfg.i_offset_max_counts)) {
            if (d->cal.err) {
                d->cm_err = d->cal.err;
                d->faults |= SD_FAULT_CURRENT_OFFSET;
                react(d);
                return;
            }
            d->ia_zero_q4 = d->cal.zero_a_q4;
            d->ib_zero_q4 = d->cal.zero_b_q4;
            if (!d->aligned || d->align_req) {
                start_align(d);
            } else {
                start_loops(d);
                go(d, SD_SEQ_HOLD);
            }
        }
        break;
    case SD_SEQ_ALIGN:
        align_tick(d);
        if (d->faults != d->faults_seen) react(d);
        break;
    case SD_SEQ_HOLD:
        if (d->seq_ticks >= d->hold_ticks) {
            d->brake = d->cfg.brake_fitted;
            go(d, SD_SEQ_RELEASE);
        }
        break;
    case SD_SEQ_RELEASE:
        if (d->seq_ticks >= d->release_ticks) ready(d);
        break;
    case SD_SEQ_STOP:
        if (d->stop_done || d->seq_ticks >= d->stop_max_ticks) engage(d);
        break;
    case SD_SEQ_ENGAGE:
        if (d->seq_ticks >= d->engage_ticks) off(d);
        break;
    default:
        break;
    }
}

/* Slow step side (position-loop period): start the stop ramp, see it end. */
void sd_seq_slow(sd_drive_t *d)
{
    if (d->stop_req) {
        d->stop_req = 0;
        if (d->mode == SD_MODE_HOMING && d->home.state == SD_HOME_BUSY) {
            sd_home_halt(&d->home);
        } else {
            /* velocity ramps from its present value to zero in sync_stop_us
             * (the synchronised stop's time: the node's stops use it too) */
            const sd_traj_t *t = &d->traj;
            int64_t v = d->mode == SD_MODE_VELOCITY ? (int64_t)t->vel_sp_um_s
                      : (t->ticks_left ? (t->step_um_q16 * d->pos_hz) >> 16 : 0) + t->ff_um_s;
            if (d->mode == SD_MODE_VELOCITY && ((d->oor < 0 && v < 0) || (d->oor > 0 && v > 0))) v = 0;
            if (t->qs_active) v = t->qs_vel_um_s_q16 >> 16;
            if (v < 0) v = -v;
            uint64_t dec = ((uint64_t)v * d->stop_rate_q16) >> 16;   /* |v| < 2^31, rate < 2^26 */
            if (dec > 0xFFFFFFFFu) dec = 0xFFFFFFFFu;
            sd_drive_quick_stop(d, dec ? (uint32_t)dec : 1u);
        }
        return;
    }
    if (d->seq == SD_SEQ_STOP && !d->stop_done) {
        if (d->mode == SD_MODE_HOMING && d->home.state != SD_HOME_BUSY) d->stop_done = 1;
        else if (d->mode != SD_MODE_HOMING && d->traj.qs_active && d->traj.qs_vel_um_s_q16 == 0) d->stop_done = 1;
    }
}

sd_err_t sd_drive_enable(sd_drive_t *d, bool on)
{
    if (d == 0 || !d->initialised) return SD_ERR_STATE;
    if (!on) {
        d->enabled = 0;
        switch (d->seq) {
        case SD_SEQ_CALIB:
        case SD_SEQ_HOLD:
            off(d);
            break;
        case SD_SEQ_ALIGN:
            if (d->brake) engage(d); else off(d);
            break;
        case SD_SEQ_RELEASE:
        case SD_SEQ_READY:
            /* hold where the reference is while the brake closes */
            if (d->mode == SD_MODE_HOMING && d->home.state == SD_HOME_BUSY) d->home.state = SD_HOME_IDLE;
            sd_traj_hold(&d->traj, d->pos_ref_um);
            engage(d);
            break;
        default:                         /* OFF, or STOP/ENGAGE already on the way */
            break;
        }
        return SD_OK;
    }
    if (d->faults | d->faults_slow) return SD_ERR_STATE;
    if (d->seq == SD_SEQ_STOP) return SD_ERR_STATE;      /* a fault reaction is still running */
    switch (d->seq) {
    case SD_SEQ_OFF:
        d->enabled = 1;
        d->cm_err = SD_CM_OK;
        d->faults_seen = 0;
        d->stop_done = 0;
        d->encp.res_peak_mv = 0;
        /* for the split fast path, once the bus has been measured (sd_drive_tick
         * recomputes it every tick anyway) */
        if (d->tick_count) d->inv_vbus_q40 = fm_recip_q40(d->vbus_mv > 1000 ? (uint32_t)d->vbus_mv : 1000u);
        sd_drive_reset_loops(d);
        d->pos_act_um = sd_drive_counts_to_um(d, sd_drive_pos_counts(d, d->enc.pos_counts));
        sd_traj_hold(&d->traj, d->pos_act_um);
        d->pos_ref_um = d->pos_act_um;
        sd_calib_start(&d->cal);
        go(d, SD_SEQ_CALIB);
        d->out_mode = SD_OUT_ZERO;
        d->loops = 0;
        d->brake = 0;
        return SD_OK;
    case SD_SEQ_ENGAGE:                  /* disabled a moment ago: open the brake again */
        if (!d->loops) {                 /* interrupted alignment: from the start */
            off(d);
            return sd_drive_enable(d, true);
        }
        d->enabled = 1;
        d->brake = d->cfg.brake_fitted;
        go(d, SD_SEQ_RELEASE);
        return SD_OK;
    default:                             /* on the way up, or ready */
        d->enabled = 1;
        return SD_OK;
    }
}
