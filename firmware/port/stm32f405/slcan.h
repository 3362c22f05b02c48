/* SLCAN (Lawicel ASCII) framing for the debug UART: the node's CAN traffic
 * over a serial line, so a PC (python-can "slcan" interface) or the QEMU
 * tests can talk CANopen to the image without a CAN controller. Pure: no
 * registers; tested on the host. Subset: O, C, Sn, V, F, tIIILDD.., rIIIL.
 * Replies: CR = ok, BEL = error, "z" CR after an accepted frame. */
#ifndef TGT_SLCAN_H
#define TGT_SLCAN_H

#include <stdint.h>
#include <stdbool.h>
#include <stddef.h>
#include "port.h"

#define TGT_SLCAN_LINE 32u          /* longest command: t + 3 + 1 + 16 + CR = 21 */
#define TGT_SLCAN_MAX_OUT 24u       /* longest line this module writes, with CR */

typedef struct tgt_slcan {
    char    line[TGT_SLCAN_LINE];
    uint8_t len;
    uint8_t overflow;               /* line too long: discard up to the next CR */
    uint8_t open;                   /* 'O' seen (frames are refused before) */
    uint32_t errors;                /* lines answered with BEL */
} tgt_slcan_t;

void tgt_slcan_init(tgt_slcan_t *s);
/* Feed one received byte. When a line completes, *reply gets the answer
 * (NUL-terminated, possibly empty) and the return value is true if a frame
 * was decoded into *f. */
bool tgt_slcan_feed(tgt_slcan_t *s, uint8_t byte, sd_can_frame_t *f, char reply[TGT_SLCAN_MAX_OUT]);
/* "tIIILDD..\r" / "rIIIL\r" for f; returns the length (0 for an invalid frame). */
size_t tgt_slcan_format(const sd_can_frame_t *f, char out[TGT_SLCAN_MAX_OUT]);

#endif
