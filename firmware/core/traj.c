#include "traj.h"
#include "fixmath.h"

/* Bounds far beyond any leg (67 m/s, 537 m/s^2, 16 m per tick) that keep the
 * Q16 products below 2^63 for any dt_us the configuration allows. */
#define TRAJ_VEL_MAX_UM_S   ((int32_t)1 << 26)
#define TRAJ_DEC_MAX_UM_S2  ((uint32_t)1 << 29)
#define TRAJ_STEP_MAX_Q16   ((int64_t)1 << 40)

static int32_t clamp_vel(int32_t v)
{
    return v > TRAJ_VEL_MAX_UM_S ? TRAJ_VEL_MAX_UM_S : v < -TRAJ_VEL_MAX_UM_S ? -TRAJ_VEL_MAX_UM_S : v;
}

void sd_traj_init(sd_traj_t *t, uint32_t dt_us)
{
    t->dt_us = dt_us ? dt_us : 1;
    t->dt_q32 = (int64_t)(((uint64_t)t->dt_us << 32) / 1000000u);
    sd_traj_hold(t, 0);
}

void sd_traj_hold(sd_traj_t *t, int32_t pos_um)
{
    t->ref_um_q16 = (int64_t)pos_um * 65536;
    t->step_um_q16 = 0;
    t->ticks_left = 0;
    t->target_um = pos_um;
    t->ff_um_s = 0;
    t->vel_sp_um_s = 0;
    t->qs_vel_um_s_q16 = 0;
    t->qs_dec_q16 = 0;
    t->qs_active = 0;
}

void sd_traj_set_position(sd_traj_t *t, int32_t target_um, int32_t ff_um_s, uint32_t interp_us)
{
    t->qs_active = 0;
    t->target_um = target_um;
    t->ff_um_s = clamp_vel(ff_um_s);
    int64_t tgt = (int64_t)target_um * 65536;
    if (interp_us == 0) {
        t->ref_um_q16 = tgt;
        t->ticks_left = 0;
        t->step_um_q16 = 0;
        return;
    }
    uint32_t n = (uint32_t)(((uint64_t)interp_us + t->dt_us / 2) / t->dt_us);
    if (n == 0) n = 1;
    t->ticks_left = n;
    t->step_um_q16 = (tgt - t->ref_um_q16) / (int64_t)n;
}

void sd_traj_set_velocity(sd_traj_t *t, int32_t vel_um_s)
{
    t->qs_active = 0;
    t->vel_sp_um_s = clamp_vel(vel_um_s);
}

void sd_traj_quick_stop(sd_traj_t *t, uint32_t decel_um_s2, uint8_t velocity_mode)
{
    int64_t v;
    if (decel_um_s2 > TRAJ_DEC_MAX_UM_S2) decel_um_s2 = TRAJ_DEC_MAX_UM_S2;
    if (velocity_mode) {
        v = (int64_t)t->vel_sp_um_s * 65536;
    } else {
        /* step per tick -> um/s */
        int64_t step = t->step_um_q16;
        if (step > TRAJ_STEP_MAX_Q16) step = TRAJ_STEP_MAX_Q16;
        if (step < -TRAJ_STEP_MAX_Q16) step = -TRAJ_STEP_MAX_Q16;
        v = (t->ticks_left ? step * 1000000 / (int64_t)t->dt_us : 0) + (int64_t)t->ff_um_s * 65536;
    }
    t->qs_vel_um_s_q16 = v;
    t->qs_dec_q16 = (int64_t)decel_um_s2 * 65536 * t->dt_us / 1000000;
    if (decel_um_s2 == 0 || t->qs_dec_q16 == 0) t->qs_vel_um_s_q16 = 0;   /* 0 = stop at once */
    t->ticks_left = 0;
    t->step_um_q16 = 0;
    t->ff_um_s = 0;
    t->vel_sp_um_s = 0;
    t->qs_active = 1;
}

void sd_traj_step(sd_traj_t *t)
{
    if (t->qs_active) {
        int64_t v = t->qs_vel_um_s_q16, dv = t->qs_dec_q16;
        if (v > dv) v -= dv;
        else if (v < -dv) v += dv;
        else v = 0;
        t->qs_vel_um_s_q16 = v;
        /* ref += v * dt: v (um/s Q16) * dt_us / 1e6 -> multiply by dt in Q32 seconds */
        t->ref_um_q16 += ((v >> 12) * t->dt_q32) >> 20;
        return;
    }
    if (t->ticks_left > 0) {
        t->ticks_left--;
        if (t->ticks_left == 0) t->ref_um_q16 = (int64_t)t->target_um * 65536;
        else t->ref_um_q16 += t->step_um_q16;
    }
}

int32_t sd_traj_ref_um(const sd_traj_t *t)
{
    return fm_sat32((t->ref_um_q16 + 32768) >> 16);
}

int32_t sd_traj_vel_um_s(const sd_traj_t *t, uint8_t velocity_mode)
{
    if (t->qs_active) return fm_sat32(t->qs_vel_um_s_q16 >> 16);
    return velocity_mode ? t->vel_sp_um_s : t->ff_um_s;
}
