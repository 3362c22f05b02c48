/* Independent watchdog on the ~32 kHz LSI. Once started it cannot be stopped;
 * the main loop kicks it every millisecond. */
#ifndef TGT_IWDG_H
#define TGT_IWDG_H

#include <stdint.h>
#include <stdbool.h>

/* timeout_ms 1..8000 (prescaler chosen to fit). Returns false if the
 * prescaler/reload update never completed (bounded wait) or the registers do
 * not read back (no watchdog: reported, the firmware runs on). */
bool tgt_iwdg_start(uint32_t timeout_ms);
void tgt_iwdg_kick(void);
/* Prescaler (PR 0..6 = /4../256) and reload (1..4095) for timeout_ms on the
 * nominal 32 kHz LSI; returns the timeout they give in ms. Pure. */
uint32_t tgt_iwdg_calc(uint32_t timeout_ms, uint32_t *pr, uint32_t *rlr);
/* The last reset was caused by the watchdog (read once at boot, then cleared). */
bool tgt_iwdg_caused_reset(void);

#endif
