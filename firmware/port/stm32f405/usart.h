/* USART1 console, TX on PB6 / RX on PB7 (AF7), 115200 8N1.
 * Text goes into a ring that tgt_usart_pump() (main loop, every ms) feeds to
 * the data register while it is empty, so a status line never blocks the
 * main loop. Only the thread context writes; never the current-loop IRQ. */
#ifndef TGT_USART_H
#define TGT_USART_H

#include <stdint.h>

void tgt_usart_init(uint32_t pclk_hz, uint32_t baud);
void tgt_usart_puts(const char *s);
/* Move queued bytes to the USART while it accepts them (non-blocking). */
void tgt_usart_pump(void);
/* Wait (bounded) until the ring is empty, e.g. after the banner. */
void tgt_usart_flush(void);
/* Minimal formatter: decimal and hex without printf (no newlib stdio). */
void tgt_usart_put_u32(uint32_t v);
void tgt_usart_put_i32(int32_t v);
void tgt_usart_put_hex(uint32_t v, uint32_t digits);

#endif
