#include "pid.h"
#include "fixmath.h"

int32_t sd_rate_q8(uint32_t dt_us)
{
    if (dt_us == 0) dt_us = 1;
    return (int32_t)(((uint64_t)1000000u * 256u + dt_us / 2) / dt_us);
}

int32_t sd_dfilter_beta_q16(uint32_t dt_us, uint32_t d_filter_us)
{
    uint64_t den = (uint64_t)d_filter_us + dt_us;
    if (den == 0) return 0;
    return (int32_t)(((uint64_t)d_filter_us * 65536u + den / 2) / den);
}

int32_t sd_dfilter_step(int32_t d_q16, int32_t de_q16, int32_t fs_q8, int32_t beta_q16)
{
    int64_t raw = ((int64_t)de_q16 * fs_q8) >> 8;                    /* de/T, rad/s Q16 */
    int64_t d = ((int64_t)beta_q16 * d_q16 + (int64_t)(65536 - beta_q16) * raw + 32768) >> 16;
    return fm_sat32(d);
}

void sd_pid_init(sd_pid_t *p, int32_t kp_q16, int32_t ki_q16, int32_t kd_q16,
                 uint32_t dt_us, uint32_t d_filter_us)
{
    p->kp_q16 = kp_q16;
    p->ki_q16 = ki_q16;
    p->kd_q16 = kd_q16;
    p->t_q32 = (int64_t)(((uint64_t)dt_us << 32) / 1000000u);
    p->fs_q8 = sd_rate_q8(dt_us);
    p->beta_q16 = sd_dfilter_beta_q16(dt_us, d_filter_us);
    sd_pid_reset(p);
}

void sd_pid_reset(sd_pid_t *p)
{
    p->e1_q16 = 0;
    p->d_q16 = 0;
    p->integ_q32 = 0;
    p->u_q16 = 0;
    p->saturated = 0;
    p->primed = 0;
}

int32_t sd_pid_step(sd_pid_t *p, int32_t e_q16, int32_t u_max_q16)
{
    int32_t umax = fm_clamp32(u_max_q16, 0, (int32_t)1 << 30);
    e_q16 = fm_clamp32(e_q16, -((int32_t)1 << 30), (int32_t)1 << 30);
    /* e_{k-1} starts at 0 (reset) or at the handed-over error (drive.c), the
     * same convention as BP-PID so both forms agree from the first step */
    p->primed = 1;

    int32_t de = fm_sub_sat(e_q16, p->e1_q16);
    p->e1_q16 = e_q16;
    p->d_q16 = sd_dfilter_step(p->d_q16, de, p->fs_q8, p->beta_q16);

    int64_t lim_q32 = (int64_t)umax * 65536;           /* Q16 -> Q32 */
    int freeze = p->saturated && ((p->u_q16 >= umax && e_q16 > 0) || (p->u_q16 <= -umax && e_q16 < 0));
    if (!freeze) {
        /* Ki T e: Q16 * Q32 * Q16 -> keep Q32: (ki*e >> 16) * T >> 16 */
        int64_t kie_q16 = ((int64_t)p->ki_q16 * e_q16) >> 16;          /* |.| < 2^46 */
        int64_t inc_q32 = (kie_q16 * (p->t_q32 >> 8)) >> 8;              /* T < 2^32 */
        p->integ_q32 = fm_clamp64(p->integ_q32 + inc_q32, -lim_q32, lim_q32);
    }
    int64_t u = (((int64_t)p->kp_q16 * e_q16) >> 16)
              + (p->integ_q32 >> 16)
              + (((int64_t)p->kd_q16 * p->d_q16) >> 16);
    int64_t uc = fm_clamp64(u, -umax, umax);
    p->saturated = (uc != u);
    p->u_q16 = (int32_t)uc;
    return p->u_q16;
}
