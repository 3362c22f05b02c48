/* The current loop as the ADC interrupt runs it: sample -> sd_drive_tick
 * (FOC every call, speed and position loops decimated inside it by the
 * drive's speed_div / pos_div) -> PWM compare registers. */
#ifndef TGT_CONTROL_H
#define TGT_CONTROL_H

#include <stdint.h>
#include "port.h"
#include "drive_api.h"

typedef struct tgt_ctl {
    const sd_port_t *port;
    sd_drive_t *drive;
    volatile uint32_t ticks;       /* current-loop periods run */
    volatile uint32_t break_stops; /* ticks refused because the break input latched */
} tgt_ctl_t;

/* One 50 us period; called from ADC_IRQHandler (and from the bench harness). */
void tgt_ctl_step(tgt_ctl_t *c);

#endif
