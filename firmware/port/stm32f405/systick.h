/* SysTick at 1 kHz from the 168 MHz core clock: millisecond counter for the
 * main loop and a microsecond clock (ms * 1000 + sub-ms from the counter). */
#ifndef TGT_SYSTICK_H
#define TGT_SYSTICK_H

#include <stdint.h>

void tgt_systick_init(uint32_t core_hz);
uint32_t tgt_millis(void);
uint32_t tgt_micros(void);

#endif
