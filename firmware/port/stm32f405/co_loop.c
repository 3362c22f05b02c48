#include "co_loop.h"
#include "can.h"
#include "crit.h"
#include "dbg_uart.h"

void tgt_co_init(tgt_co_t *c, sd_node_t *node, bool can_present)
{
    c->node = node;
    tgt_slcan_init(&c->slcan);
    c->tx_pending = false;
    c->can_present = can_present;
    c->slcan_rx = c->slcan_tx = c->slcan_drops = 0u;
}

static uint32_t slen(const char *s)
{
    uint32_t n = 0;
    while (s[n]) n++;
    return n;
}

void tgt_co_poll(tgt_co_t *c, uint32_t dt_us)
{
    sd_can_frame_t f;
    char reply[TGT_SLCAN_MAX_OUT];
    while (tgt_can_pop(&f)) (void)sd_node_rx(c->node, &f);   /* a full node ring counts the drop */
    uint8_t b;
    uint32_t budget = 512u;   /* bytes per pass: a flooding PC cannot starve the loop */
    while (budget-- && tgt_dbg_getc(&b)) {
        if (tgt_slcan_feed(&c->slcan, b, &f, reply)) {
            c->slcan_rx++;
            if (!sd_node_rx(c->node, &f)) reply[0] = '\a', reply[1] = '\0';
        }
        if (reply[0] && !tgt_dbg_write(reply, slen(reply))) c->slcan_drops++;
    }

    uint32_t k = tgt_crit_enter();
    sd_node_process(c->node, dt_us);
    tgt_crit_exit(k);

    for (;;) {
        if (!c->tx_pending) {
            k = tgt_crit_enter();
            bool got = sd_node_tx_pop(c->node, &c->tx);
            tgt_crit_exit(k);
            if (!got) break;
            c->tx_pending = true;
            if (c->slcan.open) {
                char line[TGT_SLCAN_MAX_OUT];
                uint32_t n = (uint32_t)tgt_slcan_format(&c->tx, line);
                if (n && tgt_dbg_write(line, n)) c->slcan_tx++;
                else c->slcan_drops++;
            }
        }
        if (!c->can_present) {
            c->tx_pending = false;          /* no controller: the debug port was the only way out */
            continue;
        }
        if (!tgt_can_send(&c->tx)) break;  /* mailboxes full: retry on the next pass */
        c->tx_pending = false;
    }
    tgt_dbg_pump();
}
