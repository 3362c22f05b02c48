/* Debug UART: USART3, TX PB10 / RX PB11 (AF7), 460800 8N1 (APB1 42 MHz,
 * BRR 91: 0.16 % fast). Receive by interrupt into a ring, transmit from a
 * ring the main loop drains. Carries SLCAN (slcan.h). QEMU connects it to
 * the third -serial. */
#ifndef TGT_DBG_UART_H
#define TGT_DBG_UART_H

#include <stdint.h>
#include <stdbool.h>

#define TGT_DBG_BAUD 460800u

void tgt_dbg_init(void);
bool tgt_dbg_getc(uint8_t *c);
/* Queue len bytes; false (nothing queued) when the ring lacks the room. */
bool tgt_dbg_write(const char *s, uint32_t len);
void tgt_dbg_pump(void);
uint32_t tgt_dbg_rx_overruns(void);

#endif
