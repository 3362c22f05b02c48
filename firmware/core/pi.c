#include "pi.h"
#include "fixmath.h"

void sd_pi_init(sd_pi_t *pi, int32_t kp_q16, int32_t ki_q16, uint32_t dt_us)
{
    pi->kp_q16 = kp_q16;
    /* ki*T in Q32 = ki_q16 * 2^16 * dt_us / 1e6 (config time, division allowed).
     * Split so no intermediate overflows; capped below 2^33 (ki*T < 2 U/E
     * per step) so the step arithmetic cannot overflow. */
    if (ki_q16 < 0) ki_q16 = 0;
    if (dt_us > (1u << 26)) dt_us = 1u << 26;
    int64_t t = (int64_t)ki_q16 * (int64_t)dt_us;
    int64_t k = (t / 1000000) * 65536 + ((t % 1000000) * 65536) / 1000000;
    pi->ki_t_q32 = k > SD_PI_KIT_MAX ? SD_PI_KIT_MAX : k;
    sd_pi_reset(pi);
}

void sd_pi_reset(sd_pi_t *pi)
{
    pi->integ_q32 = 0;
    pi->out = 0;
    pi->saturated = 0;
}

int32_t sd_pi_step(sd_pi_t *pi, int32_t err, int32_t lo, int32_t hi)
{
    lo = fm_clamp32(lo, -SD_PI_LIMIT_MAX, SD_PI_LIMIT_MAX);
    hi = fm_clamp32(hi, -SD_PI_LIMIT_MAX, SD_PI_LIMIT_MAX);
    if (lo > hi) lo = hi;
    err = fm_clamp32(err, -SD_PI_LIMIT_MAX, SD_PI_LIMIT_MAX);
    int32_t p = fm_mul_q16(pi->kp_q16, err);
    int64_t lo_q32 = (int64_t)lo * 4294967296LL;
    int64_t hi_q32 = (int64_t)hi * 4294967296LL;
    /* Conditional integration: freeze while the last output sat at a limit
     * and the error would drive it further out. */
    int freeze = pi->saturated && ((pi->out >= hi && err > 0) || (pi->out <= lo && err < 0));
    if (!freeze) {
        /* |err| <= 2^29, ki_t_q32 < 2^33, |integ| <= 2^61: sum < 2^63 */
        int64_t inc = pi->ki_t_q32 * (int64_t)err;
        pi->integ_q32 = fm_clamp64(pi->integ_q32 + inc, lo_q32, hi_q32);
    } else {
        pi->integ_q32 = fm_clamp64(pi->integ_q32, lo_q32, hi_q32);
    }
    int64_t u = (int64_t)p + ((pi->integ_q32 + ((int64_t)1 << 31)) >> 32);
    int64_t uc = fm_clamp64(u, lo, hi);
    pi->saturated = (uc != u);
    pi->out = (int32_t)uc;
    return pi->out;
}
