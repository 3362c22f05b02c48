/* CiA 402 on the drive: state machine actions, CSP/CSV setpoints on SYNC,
 * actual values, drive faults -> EMCY. The communication-loss reaction
 * (0x6007), the EMCY consumer and the supervision defaults: node_superv.c. */
#include "node.h"

/* Drive fault bit -> EMCY code and error-register class. */
static const struct { uint32_t bit; uint16_t code; uint8_t cls; } fault_map[] = {
    {SD_FAULT_OVERCURRENT,  0x2310u, CO_ER_CURRENT},   /* continuous over-current */
    {SD_FAULT_OVERSPEED,    0x8400u, CO_ER_PROFILE},   /* velocity speed controller */
    {SD_FAULT_STROKE_LIMIT, 0x8612u, CO_ER_PROFILE},   /* reference / software position limit */
    {SD_FAULT_FOLLOWING,    0x8611u, CO_ER_PROFILE},   /* following error */
    {SD_FAULT_VBUS_OVER,    0x3210u, CO_ER_VOLTAGE},   /* DC link over-voltage */
    {SD_FAULT_VBUS_UNDER,   0x3220u, CO_ER_VOLTAGE},   /* DC link under-voltage */
    {SD_FAULT_CONFIG,       0x6320u, CO_ER_GENERIC},   /* parameter error */
    /* appended (commissioning) */
    {SD_FAULT_CURRENT_OFFSET, 0x5210u, CO_ER_CURRENT}, /* measurement circuit: current-sensor zero */
    {SD_FAULT_ENCODER,      0x7305u, CO_ER_PROFILE},   /* incremental sensor 1 fault */
    {SD_FAULT_BRAKE,        0x7121u, CO_ER_PROFILE},   /* motor blocked: did not follow the alignment */
    {SD_FAULT_BREAK,        0x5410u, CO_ER_CURRENT},   /* output stages: gate-driver fault (break input) */
    {SD_FAULT_HOMING,       0x8600u, CO_ER_PROFILE},   /* positioning controller: homing failed */
    {SD_FAULT_WATCHDOG,     0x6010u, CO_ER_MFR},       /* software reset (watchdog) */
    {SD_FAULT_COMMUTATION,  0x7122u, CO_ER_PROFILE},   /* commutation malfunction */
};
#define NFAULT (sizeof(fault_map) / sizeof(fault_map[0]))

static int16_t permille(int32_t ma, uint32_t rated_ma)
{
    int32_t v;
    if (rated_ma == 0u || rated_ma > 0x7FFFFFFFu) return 0;
    v = (int32_t)(((int64_t)ma * 1000) / (int64_t)rated_ma);
    if (v > 32767) v = 32767;
    if (v < -32768) v = -32768;
    return (int16_t)v;
}

void sd_node_refresh(sd_node_t *n)
{
    co_od_ram_t *r = &n->co.ram;
    uint32_t newbits;
    size_t i;
    sd_drive_signals(&n->drive, &n->sig);
    sd_drive_get_config(&n->drive, &n->cfg);
    r->position_actual = n->sig.pos_act_um;
    r->position_demand = n->sig.pos_ref_um;
    r->velocity_actual = n->sig.vel_act_um_s;
    r->following_error = n->sig.pos_ref_um - n->sig.pos_act_um;
    r->motor_rated_current = n->cfg.iq_max_ma;
    r->torque_actual = permille(n->sig.iq_ma, n->cfg.iq_max_ma);
    r->current_actual = r->torque_actual;
    r->dc_link_voltage = n->sig.vbus_mv > 0 ? (uint32_t)n->sig.vbus_mv : 0u;
    r->following_time_ms = (uint16_t)(n->cfg.following_time_us / 1000u);
    r->live_gains_kp_q16 = n->sig.kp_q16;
    r->live_gains_ki_q16 = n->sig.ki_q16;
    r->live_gains_kd_q16 = n->sig.kd_q16;
    r->live_signals_iq_ma = n->sig.iq_ma;
    r->live_signals_id_ma = n->sig.id_ma;
    r->live_signals_speed_mrad_s = n->sig.speed_act_mrad_s;
    r->live_signals_speed_ref_mrad_s = n->sig.speed_ref_mrad_s;
    r->posctrl_select = n->sig.posctrl;
    r->fault_info_faults = n->sig.faults;
    r->fault_info_comm_fault = n->last_loss;
    /* commissioning (0x2011-0x2015) */
    r->commutation_aligned = n->sig.aligned;
    r->commutation_cm_error = n->sig.cm_error;
    r->encoder_plaus_emf_res_mv = n->sig.enc_emf_res_mv;
    r->encoder_plaus_emf_peak_mv = n->sig.enc_emf_peak_mv;
    r->commutation_iq_hold_ma = n->sig.iq_hold_ma;
    r->current_zero_zero_a = n->sig.i_zero_a_q4;
    r->current_zero_zero_b = n->sig.i_zero_b_q4;
    r->brake_state = (uint8_t)(n->sig.brake_released | (n->sig.power_on << 1) | (n->sig.ready << 2) | (n->sig.seq << 4));
    r->homing_info_homed = n->sig.homed;
    r->homing_info_home_count = n->sig.home_index_count;
    r->homing_info_dist_um = n->sig.home_dist_um;
    r->node_status_store = n->store_status;
    r->node_status_reset_cause = n->reset_cause;
    /* New drive faults: one EMCY each. */
    newbits = n->sig.faults & ~n->reported_faults;
    for (i = 0; i < NFAULT; i++) {
        if (newbits & fault_map[i].bit)
            co_emcy_raise(&n->co, fault_map[i].code, fault_map[i].cls, n->sig.faults, CO_SRC_DRIVE);
    }
    n->reported_faults |= n->sig.faults;
    n->co.emcy_fault_bits = n->sig.faults;
    r->error_code = co_emcy_newest(&n->co);          /* every active error, communication included */
    n->stop_done = sd_drive_stop_done(&n->drive) ? 1u : 0u;
    sd_node_superv_refresh(n);
}

/* Fault reset: the drive clears what is gone, each cleared fault's EMCY
 * goes (error reset 0x0000 each); a communication fault stays while its
 * cause does. Fault is left only when nothing is left. */
static void fault_reset(sd_node_t *n)
{
    uint32_t left = sd_drive_fault_reset(&n->drive), gone = n->reported_faults & ~left;
    size_t i;
    n->enable_fault = 0;
    if (sd_node_comm_cause_gone(n)) n->comm_fault = 0;
    for (i = 0; i < NFAULT; i++) if (gone & fault_map[i].bit) co_emcy_clear(&n->co, fault_map[i].code);
    n->reported_faults = left;
    co_ds402_fault_reset_done(&n->ds402, left != 0u || n->comm_fault);
}

static sd_mode_t drive_mode(int8_t mode)
{
    return mode == 9 ? SD_MODE_VELOCITY : mode == 6 ? (sd_mode_t)SD_MODE_HOMING : SD_MODE_POSITION;
}

static void apply(sd_node_t *n, uint8_t act)
{
    co_od_ram_t *r = &n->co.ram;
    if (act & DS402_ACT_DISABLE) (void)sd_drive_enable(&n->drive, false);
    if (act & DS402_ACT_ENABLE) {
        (void)sd_drive_set_mode(&n->drive, drive_mode(r->modes_display));
        if (sd_drive_enable(&n->drive, true) != SD_OK) {
            n->enable_fault = 1;          /* the drive refused: Fault (transition 13) */
        } else {
            /* No jump: the next CSP target starts from here unless the master sends one. */
            r->target_position = n->sig.pos_act_um;
            r->target_velocity = 0;
            n->target_fresh = 0;
            n->pp_target_um = n->sig.pos_act_um;
            n->pp_ack = 0;
            if (r->modes_display == 9) (void)sd_drive_set_velocity_um_s(&n->drive, 0);
        }
    }
    if (act & DS402_ACT_QUICK_STOP) {                /* CiA 402 quick stop: the synchronised stop */
        n->standstill_us = 0;
        sd_drive_sync_stop(&n->drive, 0);
    }
    if (act & DS402_ACT_FAULT_REACTION) {
        /* A fault that left the power stage on (communication): stop the
         * synchronised way first; Fault (power off) follows at standstill. */
        n->standstill_us = 0;
        n->fr_stop = n->sig.enabled ? 1u : 0u;
        if (n->fr_stop) sd_drive_sync_stop(&n->drive, 0);
    }
    if (act & DS402_ACT_FAULT_RESET) fault_reset(n);
}

static void statusword(sd_node_t *n)
{
    co_od_ram_t *r = &n->co.ram;
    uint16_t sw = co_ds402_statusword(&n->ds402);
    bool oe = n->ds402.state == DS402_OPERATION_ENABLED;
    /* commissioning: Switched On until the drive's enable sequence (current
     * zeros, alignment, brake release) is done; Fault Reaction Active while
     * the drive still stops and brakes */
    if (oe && !n->sig.ready) { sw = (uint16_t)((sw & ~0x006Fu) | 0x0023u); oe = false; }
    if (n->ds402.state == DS402_FAULT && n->sig.power_on) sw = (uint16_t)((sw & ~0x004Fu) | 0x000Fu);
    if (n->sig.vbus_mv >= 0 && (uint32_t)n->sig.vbus_mv >= n->cfg.vbus_min_mv) sw |= 0x0010u;  /* voltage enabled */
    sw |= 0x0200u;                                                   /* remote: controlword in effect */
    if (n->limit_active) sw |= 0x0800u;                              /* internal limit active */
    if (r->modes_display == 1) {
        int32_t e = n->sig.pos_act_um - n->pp_target_um;
        if (oe && n->sig.pos_ref_um == n->pp_target_um && e <= (int32_t)r->position_window
            && -e <= (int32_t)r->position_window) sw |= 0x0400u;     /* target reached */
        if (n->pp_ack) sw |= 0x1000u;                                /* set-point acknowledge */
    } else if (r->modes_display == 6) {
        sw |= sd_node_homing_sw(n);                                  /* bits 10, 12, 13 */
    } else if (oe && (n->sig.homed || r->modes_display == 9)) {
        sw |= 0x1000u;                                               /* CSP/CSV: drive follows the command */
    }
    if (n->sig.faults & SD_FAULT_FOLLOWING) sw |= 0x2000u;          /* following error */
    r->statusword = sw;
}

void sd_node_update(sd_node_t *n)
{
    co_ds402_in_t in;
    uint8_t before, act, guard = 4;
    if (n->in_update) return;
    n->in_update = 1;
    do {                                   /* chained transitions (3 then 4) settle at once */
        before = n->ds402.state;
        in.controlword = n->co.ram.controlword;
        in.quick_stop_option = n->qs_comm ? (int16_t)2 : n->co.ram.quick_stop_option;
        in.fault = n->sig.faults != 0u || n->comm_fault || n->enable_fault;
        in.standstill = n->standstill_us >= SD_NODE_STANDSTILL_US;
        in.reaction_done = !n->sig.enabled || (n->fr_stop && in.standstill);
        act = co_ds402_step(&n->ds402, &in);
        if ((n->ds402.state == DS402_FAULT_REACTION_ACTIVE || n->ds402.state == DS402_FAULT)
            && before != DS402_FAULT_REACTION_ACTIVE && before != DS402_FAULT) {
            n->co.ram.fault_info_faults_at_trip = n->sig.faults;
            n->co.ram.fault_info_trip_count++;
        }
        apply(n, act);
        if (n->ds402.state != DS402_QUICK_STOP_ACTIVE) n->qs_comm = 0;
        if (n->ds402.state != DS402_FAULT_REACTION_ACTIVE) n->fr_stop = 0;
        sd_drive_signals(&n->drive, &n->sig);
    } while (n->ds402.state != before && --guard);
    statusword(n);
    n->in_update = 0;
}

/* Largest stroke speed the drive can follow: speed_max_mrad_s through the
 * screw (eq. 19), um/s. Velocity set-points from the bus are clamped to it so a
 * garbage feed-forward or CSV target cannot run the reference away. */
static int32_t v_max_um_s(const sd_node_t *n)
{
    uint64_t den = (uint64_t)6283u * n->cfg.reduction_x1000;      /* 2 pi * ratio, x 10^6 */
    uint64_t v = den ? (uint64_t)n->cfg.speed_max_mrad_s * n->cfg.screw_lead_um * 1000u / den : 0u;
    return v > SD_NODE_V_MAX_UM_S ? SD_NODE_V_MAX_UM_S : (int32_t)v;
}

int32_t sd_node_clamp_velocity(const sd_node_t *n, int32_t v)
{
    int32_t m = v_max_um_s(n);
    return v > m ? m : (v < -m ? -m : v);
}

/* Time to move the reference by dist_um at the drive's top speed: interpolation
 * periods are never shorter, so the reference (and a quick stop started from
 * it) never moves faster than the leg can. */
static uint32_t min_move_us(const sd_node_t *n, int64_t dist_um)
{
    int32_t vmax = v_max_um_s(n);
    uint64_t us;
    if (dist_um < 0) dist_um = -dist_um;
    if (vmax <= 0) return 0;
    us = (uint64_t)dist_um * 1000000u / (uint32_t)vmax;
    return us > 0xFFFFFFFFu ? 0xFFFFFFFFu : (uint32_t)us;
}

/* Profile position (mode 1): a rising edge of controlword bit 4 takes 0x607A
 * (bit 6: relative to the last target) and moves there at 0x6081 in a straight
 * line (the drive's linear interpolation, no acceleration phase); bit 8 (halt)
 * ramps down with 0x6085. Bit 12 of the statusword acknowledges the set-point
 * until bit 4 goes low; bit 10 is set once the move is done and the actual
 * position is within 0x6067. */
void sd_node_pp_step(sd_node_t *n)
{
    co_od_ram_t *r = &n->co.ram;
    uint16_t cw = r->controlword;
    uint8_t now = (uint8_t)(((cw >> 4) & 1u) | ((cw >> 7) & 2u));   /* bit0 = new set-point, bit1 = halt */
    uint8_t rise = (uint8_t)(now & ~n->pp_cw_prev);
    n->pp_cw_prev = now;
    if (!(now & 1u)) n->pp_ack = 0;
    if (r->modes_display != 1 || n->ds402.state != DS402_OPERATION_ENABLED) return;
    if (rise & 2u) sd_drive_quick_stop(&n->drive, r->quick_stop_decel);
    if ((rise & 1u) && !(now & 2u)) {
        int64_t t = (cw & 0x40u) ? (int64_t)n->pp_target_um + r->target_position : (int64_t)r->target_position;
        int64_t dist;
        uint64_t us;
        n->limit_active = 0;
        if (t > n->cfg.stroke_max_um) { t = n->cfg.stroke_max_um; n->limit_active = 1; }
        if (t < n->cfg.stroke_min_um) { t = n->cfg.stroke_min_um; n->limit_active = 1; }
        dist = t - n->sig.pos_ref_um;
        if (dist < 0) dist = -dist;
        us = ((uint64_t)dist * 1000000u) / (r->profile_velocity ? r->profile_velocity : 1u);
        if (us > 0xFFFFFFFFu) us = 0xFFFFFFFFu;
        if (us < min_move_us(n, dist)) us = min_move_us(n, dist);
        n->pp_target_um = (int32_t)t;
        (void)sd_drive_set_position_um(&n->drive, (int32_t)t, 0, (uint32_t)us);
        n->pp_ack = 1;
    }
    statusword(n);
}

/* Interpolation period from 0x60C2, else 0x1006, else the measured SYNC interval. */
uint32_t sd_node_interp_us(const sd_node_t *n, uint32_t measured_us)
{
    static const uint32_t scale[6] = {1u, 10u, 100u, 1000u, 10000u, 100000u};  /* 10^-6 .. 10^-1 s */
    const co_od_ram_t *r = &n->co.ram;
    int8_t ix = r->interp_period_index;
    if (r->interp_period_value != 0u && ix >= -6 && ix <= -1)
        return r->interp_period_value * scale[ix + 6];
    if (r->comm_cycle_us != 0u) return r->comm_cycle_us;
    return measured_us > 1000000u ? 0u : measured_us;
}

void sd_node_on_sync(void *ctx, uint32_t period_us)
{
    sd_node_t *n = (sd_node_t *)ctx;
    co_od_ram_t *r = &n->co.ram;
    sd_node_update(n);
    if (n->ds402.state == DS402_OPERATION_ENABLED) {
        /* CSP takes a target only if one came since the last SYNC: without
         * one (a lost RPDO, a master gone) the drive goes on along its last
         * segment and then comes to rest (traj.h), never re-aims at a stale one */
        if (r->modes_display == 8 && n->target_fresh) {
            int32_t t = r->target_position;
            n->limit_active = 0;
            if (t > n->cfg.stroke_max_um) { t = n->cfg.stroke_max_um; n->limit_active = 1; }
            if (t < n->cfg.stroke_min_um) { t = n->cfg.stroke_min_um; n->limit_active = 1; }
            uint32_t ip = sd_node_interp_us(n, period_us), lim = min_move_us(n, (int64_t)t - n->sig.pos_ref_um);
            int32_t ff = sd_node_clamp_velocity(n, r->velocity_offset);
            /* a stream the drive may extrapolate: the master declared its cycle
             * (0x60C2 or 0x1006) and the target is one cycle's move, not a jump
             * the top speed stretches; else a single set-point, held at */
            if ((r->interp_period_value != 0u || r->comm_cycle_us != 0u) && ip >= lim)
                (void)sd_drive_set_position_cyclic(&n->drive, t, ff, ip);
            else
                (void)sd_drive_set_position_um(&n->drive, t, ff, ip > lim ? ip : lim);
        } else if (r->modes_display == 9) {
            (void)sd_drive_set_velocity_um_s(&n->drive, sd_node_clamp_velocity(n, r->target_velocity));
        }
    }
    n->target_fresh = 0;
    sd_node_refresh(n);
    statusword(n);
}
