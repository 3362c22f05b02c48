/* Full definition of one leg drive (struct sd_drive), for C users that embed
 * it (the CANopen node, the target). Everyone else goes through drive_api.h
 * and sd_drive_size(). Fields are internal: read them through
 * sd_drive_signals(). */
#ifndef SD_DRIVE_H
#define SD_DRIVE_H

#include "drive_api.h"
#include "encoder.h"
#include "foc.h"
#include "speed.h"
#include "pid.h"
#include "bppid.h"
#include "ff.h"
#include "traj.h"
#include "protect.h"
#include "calib.h"
#include "align.h"
#include "homing.h"
#include "encplaus.h"
#include "fixmath.h"

/* What the FOC stage does this tick (sd_drive_t.out_mode). */
enum { SD_OUT_OFF = 0, SD_OUT_FOC = 1, SD_OUT_ZERO = 2, SD_OUT_FORCED = 3 };

struct sd_drive {
    sd_drive_config_t cfg;
    /* conversion constants, computed when the configuration is accepted */
    /* (fm_scale_t: 31-bit mantissa + shift, see fixmath.h) */
    fm_scale_t ma_per_count;        /* phase current per ADC count, mA */
    fm_scale_t mv_per_count;        /* DC bus per ADC count, mV */
    fm_scale_t rad_per_count;       /* motor angle per encoder count */
    fm_scale_t rad_per_um;          /* motor angle per um of stroke (eq. 19) */
    fm_scale_t um_per_count;        /* stroke per encoder count */
    fm_scale_t mrad_s_per_count;    /* speed per count moved in one speed period */
    fm_scale_t um_s_per_mrad_s;     /* stroke velocity per motor speed */
    fm_scale_t mrad_s_per_um_s;     /* motor speed per stroke velocity */
    uint32_t dt_us, speed_dt_us, pos_dt_us;
    /* modules */
    sd_enc_t    enc;
    sd_foc_t    foc;
    sd_speed_t  spd;
    sd_pid_t    pid;
    sd_bppid_t  bp;
    sd_ff_t     ff;                 /* position-loop feed-forward (ff.h) */
    sd_traj_t   traj;
    sd_prot_t   prot;
    sd_encp_t   encp;               /* encoder plausibility (encplaus.h) */
    /* loop state */
    uint16_t speed_cnt, pos_cnt;
    int32_t  pos_at_speed_tick;     /* counts, for the speed estimate */
    int32_t  speed_act_mrad_s;
    int32_t  speed_ref_mrad_s;
    int32_t  iq_ref_ma;
    int32_t  ia_ma, ib_ma, ic_ma;
    int32_t  vbus_mv;
    uint32_t inv_vbus_q40;
    int32_t  pos_act_um;
    int32_t  pos_ref_um;
    uint32_t faults;
    uint32_t faults_slow;           /* latched by sd_drive_slow_step, merged by the fast path */
    int32_t  slow_pos_counts;       /* encoder position at the tick the slow loops fell due */
    uint32_t tick_count;
    uint8_t  enabled, mode, posctrl, initialised;
    /* commissioning (seq.c: power-stage sequence, brake, fault reaction) */
    sd_calib_t cal;
    sd_align_t aln;
    sd_align_cfg_t aln_cfg;         /* alignment timing in ticks, from the configuration */
    sd_home_t  home;
    int32_t  ma_per_q4_q16;         /* phase current per 1/16 ADC count, mA Q16 */
    fm_scale_t counts_per_t16;      /* encoder counts per turn16 of electrical angle */
    int32_t  ia_zero_q4, ib_zero_q4;/* ADC zeros, 1/16 count (2048 * 16 until calibrated) */
    uint8_t  seq;                   /* sd_seq_t; written by the fast path and the API only */
    uint8_t  out_mode;              /* SD_OUT_* */
    uint8_t  loops;                 /* position and speed loops run */
    uint8_t  brake;                 /* brake coil command */
    uint8_t  aligned, homed, cm_err;
    uint8_t  din;                   /* SD_DIN_* of the last position-loop tick (slow step, API) */
    uint8_t  stop_req;              /* fast path -> slow step: start the fault-reaction stop */
    uint8_t  stop_done;             /* slow step -> fast path: the stop ramp reached zero */
    uint8_t  align_req;
    int8_t   oor;                   /* -1 / +1: enabled beyond a soft limit (recovery) */
    uint32_t seq_ticks;             /* ticks in the present sequence state */
    uint32_t release_ticks, engage_ticks, hold_ticks, stop_max_ticks;
    uint64_t stop_rate_q16;      /* 1 / sync_stop_us in 1/s, Q16: fault-stop deceleration per um/s */
    uint32_t faults_seen;           /* fault bits the sequence has reacted to */
    int32_t  id_ref_ma;             /* FOC d-axis reference (0 but while aligning) */
    int32_t  zero_counts;           /* encoder count of position 0 (homing) */
    int32_t  pos_hz;                /* position-loop rate */
    int32_t  oor_bound_um;          /* recovery: position not to go beyond */
    uint32_t idx_count;             /* index capture of this tick */
    uint16_t idx_seq;
    uint16_t idx_seq_seen;          /* plausibility check: last index looked at */
    int32_t  idx_ref_count;         /* first index after power-up (counts) */
    uint8_t  idx_ref_valid;
    uint16_t slow_idx_seq;          /* index snapshot for the position loop */
    uint32_t slow_idx_count;
    uint32_t idx_last_count;        /* the previous index capture looked at (counts) */
};

/* Configuration check used by init/configure (SD_OK or SD_ERR_PARAM). */
sd_err_t sd_drive_validate(const sd_drive_config_t *cfg);

/* Internal, shared by drive.c and seq.c. */
#define SD_FAULT_STAGE (SD_FAULT_OVERCURRENT | SD_FAULT_VBUS_OVER | SD_FAULT_VBUS_UNDER | SD_FAULT_CONFIG | \
    SD_FAULT_CURRENT_OFFSET | SD_FAULT_ENCODER | SD_FAULT_BRAKE | SD_FAULT_BREAK | SD_FAULT_WATCHDOG | \
    SD_FAULT_COMMUTATION)
void    sd_seq_config(sd_drive_t *d);
void    sd_seq_tick(sd_drive_t *d, const sd_tick_in_t *in);
void    sd_seq_slow(sd_drive_t *d);
void    sd_seq_check_range(sd_drive_t *d);
void    sd_drive_reset_loops(sd_drive_t *d);
int32_t sd_drive_counts_to_um(const sd_drive_t *d, int32_t counts);
/* position in counts from the home reference */
static inline int32_t sd_drive_pos_counts(const sd_drive_t *d, int32_t raw_counts)
{
    return (int32_t)((uint32_t)raw_counts - (uint32_t)d->zero_counts);
}

#endif
