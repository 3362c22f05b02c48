/* Leg-level protections. Each check latches its sd_fault_t bit (drive_api.h)
 * into *faults; nothing here clears a bit (sd_drive_fault_reset does, once the
 * cause is gone). */
#ifndef SD_PROTECT_H
#define SD_PROTECT_H

#include <stdint.h>

typedef struct sd_prot {
    uint32_t follow_us;         /* time spent outside the following window */
} sd_prot_t;

void     sd_prot_init(sd_prot_t *p);
/* |ia|, |ib|, |ic| against the trip level (every current tick). */
uint32_t sd_prot_current(int32_t ia_ma, int32_t ib_ma, int32_t ic_ma, uint32_t limit_ma);
uint32_t sd_prot_speed(int32_t speed_mrad_s, uint32_t limit_mrad_s);
uint32_t sd_prot_stroke(int32_t pos_um, int32_t min_um, int32_t max_um);
uint32_t sd_prot_vbus(int32_t vbus_mv, uint32_t min_mv, uint32_t max_mv);
/* Following error: latches after more than time_us outside +-window_um
 * (window 0 disables the check). */
uint32_t sd_prot_following(sd_prot_t *p, int32_t ref_um, int32_t act_um,
                           uint32_t window_um, uint32_t time_us, uint32_t dt_us);

#endif
