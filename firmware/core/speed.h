/* Speed loop: PI on motor speed (mrad/s) giving the q-axis current reference
 * (mA), clamped to +-iq_max (torque limit) with anti-windup (see pi.h). Runs
 * every speed_div current ticks. */
#ifndef SD_SPEED_H
#define SD_SPEED_H

#include <stdint.h>
#include "pi.h"

typedef struct sd_speed {
    sd_pi_t pi;            /* E = mrad/s, U = mA */
    int32_t iq_ref_ma;
} sd_speed_t;

/* kp_q16: A/(rad/s) = mA/(mrad/s); ki_q16: A/rad = mA/mrad. */
void    sd_speed_init(sd_speed_t *s, int32_t kp_q16, int32_t ki_q16, uint32_t dt_us);
void    sd_speed_reset(sd_speed_t *s);
int32_t sd_speed_step(sd_speed_t *s, int32_t ref_mrad_s, int32_t act_mrad_s, int32_t iq_max_ma);

#endif
