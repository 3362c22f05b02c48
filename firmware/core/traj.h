/* Position reference generator at the position-loop rate: step or CSP linear
 * interpolation to a stroke target, velocity feed-forward, quick stop ramp.
 * Stroke in um from mid-stroke; internal reference in um Q16 (int64). The
 * divisions happen when a setpoint is accepted (sd_traj_set_*), never per tick. */
#ifndef SD_TRAJ_H
#define SD_TRAJ_H

#include <stdint.h>

typedef struct sd_traj {
    uint32_t dt_us;             /* position-loop period */
    int64_t  dt_q32;            /* the same in s, Q32 */
    int64_t  ref_um_q16;        /* position reference */
    int64_t  step_um_q16;       /* increment per tick while interpolating */
    uint32_t ticks_left;
    int32_t  target_um;
    int32_t  ff_um_s;           /* velocity feed-forward (position mode) */
    int32_t  vel_sp_um_s;       /* velocity setpoint (velocity mode) */
    int64_t  qs_vel_um_s_q16;   /* quick-stop ramp velocity */
    int64_t  qs_dec_q16;        /* velocity decrement per tick, um/s Q16 */
    uint8_t  qs_active;
} sd_traj_t;

void    sd_traj_init(sd_traj_t *t, uint32_t dt_us);
/* Reference jumps to pos_um, everything else cleared (enable, mode change). */
void    sd_traj_hold(sd_traj_t *t, int32_t pos_um);
void    sd_traj_set_position(sd_traj_t *t, int32_t target_um, int32_t ff_um_s, uint32_t interp_us);
void    sd_traj_set_velocity(sd_traj_t *t, int32_t vel_um_s);
/* Start a quick stop from the present reference velocity (position mode: the
 * interpolation slope + feed-forward; velocity mode: the setpoint). */
void    sd_traj_quick_stop(sd_traj_t *t, uint32_t decel_um_s2, uint8_t velocity_mode);
/* Advance one position tick. */
void    sd_traj_step(sd_traj_t *t);
int32_t sd_traj_ref_um(const sd_traj_t *t);
/* Velocity command: feed-forward (position mode) or setpoint (velocity mode), um/s. */
int32_t sd_traj_vel_um_s(const sd_traj_t *t, uint8_t velocity_mode);

#endif
