/* SYNC consumer (0x1005, 0x1006): actuates synchronous RPDOs, lets the
 * application latch CSP targets, sends synchronous TPDOs, and supervises the
 * SYNC period (loss after 1.5 x 0x1006 while operational). */
#include "co.h"

void co_sync_rx(co_t *co, const sd_can_frame_t *f)
{
    uint32_t period;
    if (f->dlc > 1u || f->rtr) { co->stats.ignored++; return; }
    period = co->sync_seen ? co->sync_since_us : 0u;
    co->sync_period_us = period;
    co->sync_since_us = 0;
    co->sync_seen = 1;
    co->stats.sync_count++;
    if (co->sync_lost) {
        co->sync_lost = 0;
        if (!co->hb_lost) co_emcy_clear(co, 0x8130u);   /* shared with heartbeat loss */
    }
    if (co->nmt != CO_NMT_OPERATIONAL) return;
    co_pdo_sync(co);
}

void co_sync_process(co_t *co, uint32_t dt_us)
{
    uint32_t per = co->ram.comm_cycle_us;
    if (co->sync_since_us < 0x80000000u) co->sync_since_us += dt_us;
    if (per == 0u || co->nmt != CO_NMT_OPERATIONAL || !co->sync_seen || co->sync_lost) return;
    if (co->sync_since_us > per + per / 2u) {
        co->sync_lost = 1;
        co_emcy_raise(co, 0x8130u, CO_ER_COMM, 0, CO_SRC_SYNC);
        if (co->app.comm_loss) co->app.comm_loss(co->app.ctx, CO_SRC_SYNC);
    }
}
