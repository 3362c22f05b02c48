/* CANopen in the main loop: frames from bxCAN1 and from the SLCAN debug
 * port into the node, sd_node_process(), the node's frames out to bxCAN1
 * (retried while the mailboxes are full) and, when the SLCAN port is open,
 * to the debug port as well. Only sd_node_process() and sd_node_tx_pop() run
 * with the current loop masked (they reach the drive); sd_node_rx() only
 * copies into the node's ring. */
#ifndef TGT_CO_LOOP_H
#define TGT_CO_LOOP_H

#include <stdint.h>
#include <stdbool.h>
#include "node_api.h"
#include "slcan.h"

typedef struct tgt_co {
    sd_node_t *node;
    tgt_slcan_t slcan;
    sd_can_frame_t tx;          /* popped from the node, not yet in a mailbox */
    bool tx_pending;
    bool can_present;
    uint32_t slcan_rx, slcan_tx, slcan_drops;
} tgt_co_t;

void tgt_co_init(tgt_co_t *c, sd_node_t *node, bool can_present);
void tgt_co_poll(tgt_co_t *c, uint32_t dt_us);

#endif
