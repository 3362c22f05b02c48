/* Heartbeat producer (0x1017) and consumer of the master (0x1016:1). */
#include "co.h"

void co_hb_rx(co_t *co, const sd_can_frame_t *f)
{
    uint32_t cfg = co->ram.hb_consumer_t1;
    uint8_t id = (uint8_t)((cfg >> 16) & 0x7Fu);
    if ((cfg & 0xFFFFu) == 0u || id == 0u || (f->id & 0x7FFu) != 0x700u + id) return;
    if (f->dlc != 1u || f->rtr) { co->stats.ignored++; return; }
    co->hb_cons_us = 0;
    co->hb_cons_active = 1;
    if (co->hb_lost) {
        co->hb_lost = 0;
        /* 0x8130 also stands for SYNC loss: clear it only when both are back */
        if (!co->sync_lost) co_emcy_clear(co, 0x8130u);
    }
}

void co_hb_process(co_t *co, uint32_t dt_us)
{
    uint32_t per_us = (uint32_t)co->ram.hb_producer_ms * 1000u;
    uint32_t cons_us = (co->ram.hb_consumer_t1 & 0xFFFFu) * 1000u;
    if (per_us) {
        co->hb_prod_us += dt_us;
        if (co->hb_prod_us >= per_us) {
            uint8_t st = co->nmt;
            /* Catch up without bursts after a long dt. */
            co->hb_prod_us = co->hb_prod_us - per_us >= per_us ? 0u : co->hb_prod_us - per_us;
            co_send(co, 0x700u + co->node_id, 1, &st);
        }
    }
    if (cons_us && co->hb_cons_active) {
        co->hb_cons_us += dt_us;
        if (co->hb_cons_us > cons_us) {
            co->hb_cons_active = 0;      /* re-armed by the next heartbeat */
            co->hb_lost = 1;
            co_emcy_raise(co, 0x8130u, CO_ER_COMM, 0, CO_SRC_HEARTBEAT);
            if (co->app.comm_loss) co->app.comm_loss(co->app.ctx, CO_SRC_HEARTBEAT);
        }
    }
}
