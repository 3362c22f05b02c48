/* NMT slave: boot-up, state changes, reset node / reset communication. */
#include "co.h"

void co_nmt_set(co_t *co, uint8_t state)
{
    uint8_t from = co->nmt;
    if (from == state) return;
    co->nmt = state;
    if (state == CO_NMT_OPERATIONAL) co_pdo_configure_all(co);  /* fresh timers, counters */
    if (state != CO_NMT_OPERATIONAL) co->sync_lost = 0;
    if (co->app.nmt) co->app.nmt(co->app.ctx, from, state);
}

void co_nmt_reset(co_t *co, uint8_t what)
{
    uint8_t zero = 0;
    uint8_t from = co->nmt;
    co->nmt = CO_NMT_INIT;
    co_sdo_reset(co);
    /* Reset communication restores 0x1000-0x1FFF; reset node also the profile
     * and manufacturer areas (the application re-applies its drive config). */
    co_od_defaults(&co->od, 0x1000u, 0x1FFFu, co->node_id);
    if (what == CO_RESET_NODE) co_od_defaults(&co->od, 0x2000u, 0xFFFFu, co->node_id);
    co->emcy_n = 0;
    co->ram.error_register = 0;
    co->hb_prod_us = 0;
    co->hb_cons_us = 0;
    co->hb_cons_active = 0;
    co->hb_lost = 0;
    co->sync_since_us = 0;
    co->sync_seen = 0;
    co->sync_lost = 0;
    co_pdo_configure_all(co);
    if (co->app.reset) co->app.reset(co->app.ctx, what);
    co_send(co, 0x700u + co->node_id, 1, &zero);          /* boot-up */
    co->nmt = from;
    co_nmt_set(co, CO_NMT_PREOP);
}

void co_nmt_rx(co_t *co, const sd_can_frame_t *f)
{
    if (f->dlc != 2u || f->rtr) { co->stats.ignored++; return; }
    if (f->data[1] != 0u && f->data[1] != co->node_id) return;
    switch (f->data[0]) {
    case 0x01u: co_nmt_set(co, CO_NMT_OPERATIONAL); break;
    case 0x02u: co_nmt_set(co, CO_NMT_STOPPED); break;
    case 0x80u: co_nmt_set(co, CO_NMT_PREOP); break;
    case 0x81u: co_nmt_reset(co, CO_RESET_NODE); break;
    case 0x82u: co_nmt_reset(co, CO_RESET_COMM); break;
    default: co->stats.ignored++; break;
    }
}
