/* SDO server: expedited and segmented upload/download, block download with
 * CRC-16 (CCITT, XMODEM as in CiA 301), CiA 301 abort codes, server timeout.
 * Frames with a DLC other than 8 are ignored (as CANopenNode does); a transfer
 * left hanging ends with abort 0x05040000 after CO_SDO_TIMEOUT_US. */
#include "co.h"

enum { SDO_IDLE = 0, SDO_DL_SEG, SDO_UL_SEG, SDO_BLK_DL, SDO_BLK_END };

uint16_t co_crc16(uint16_t crc, const uint8_t *p, uint32_t n)
{
    uint32_t i;
    uint8_t b;
    for (i = 0; i < n; i++) {
        crc ^= (uint16_t)((uint16_t)p[i] << 8);
        for (b = 0; b < 8u; b++)
            crc = (crc & 0x8000u) ? (uint16_t)(((uint32_t)crc << 1) ^ 0x1021u) : (uint16_t)((uint32_t)crc << 1);
    }
    return crc;
}

static void respond(co_t *co, const uint8_t d[8])
{
    co_send(co, 0x580u + co->node_id, 8, d);
}

static void send_abort(co_t *co, uint16_t index, uint8_t sub, uint32_t code)
{
    uint8_t d[8];
    d[0] = 0x80u;
    co_put_le16(&d[1], index);
    d[3] = sub;
    co_put_le32(&d[4], code);
    respond(co, d);
    co->stats.sdo_aborts++;
}

/* End the transfer in progress (if any), telling a domain sink to discard. */
static void end_transfer(co_t *co)
{
    co_sdo_t *s = &co->sdo;
    if (s->state != SDO_IDLE && s->e && s->e->type == CO_T_DOMAIN && s->state != SDO_UL_SEG && co->app.domain)
        (void)co->app.domain(co->app.ctx, s->e, CO_DOM_ABORT, s->pos, 0, 0);
    s->state = SDO_IDLE;
    s->e = 0;
}

static void abort_transfer(co_t *co, uint32_t code)
{
    co_sdo_t *s = &co->sdo;
    uint16_t idx = s->e ? s->e->index : 0u;
    uint8_t sub = s->e ? s->e->sub : 0u;
    end_transfer(co);
    send_abort(co, idx, sub, code);
}

void co_sdo_reset(co_t *co)
{
    end_transfer(co);
    co->sdo.timer_us = 0;
}

void co_sdo_process(co_t *co, uint32_t dt_us)
{
    co_sdo_t *s = &co->sdo;
    if (s->state == SDO_IDLE) return;
    s->timer_us += dt_us;
    if (s->timer_us > CO_SDO_TIMEOUT_US) abort_transfer(co, CO_AB_TIMEOUT);
}

/* Data of a download: straight to the domain sink, or into the value buffer. */
static uint32_t sink(co_t *co, const uint8_t *p, uint32_t n)
{
    co_sdo_t *s = &co->sdo;
    uint32_t i, ab = 0;
    if (n == 0u) return 0;
    if (s->e->type == CO_T_DOMAIN) {
        if (co->app.domain) ab = co->app.domain(co->app.ctx, s->e, CO_DOM_DATA, s->pos, p, n);
    } else {
        if (s->pos + n > sizeof(s->buf) || s->pos + n > s->e->size)
            return CO_AB_LEN_HIGH;
        for (i = 0; i < n; i++) s->buf[s->pos + i] = p[i];
    }
    s->pos += n;
    return ab;
}

/* Download complete: store the value (all checks) or close the domain. */
static uint32_t finish_download(co_t *co)
{
    co_sdo_t *s = &co->sdo;
    if (s->size_known && s->pos != s->size) return CO_AB_TYPE_LEN;
    if (s->e->type == CO_T_DOMAIN)
        return co->app.domain ? co->app.domain(co->app.ctx, s->e, CO_DOM_END, s->pos, 0, 0) : CO_AB_NONE;
    return co_od_write(co, s->e, s->buf, s->pos);
}

/* Common checks of a download initiate; returns an abort code. */
static uint32_t start_download(co_t *co, const co_od_entry_t *e, bool size_known, uint32_t size)
{
    co_sdo_t *s = &co->sdo;
    if (!(e->access & CO_A_W)) return CO_AB_READONLY;
    if (e->type != CO_T_DOMAIN && size_known && size > e->size) return CO_AB_LEN_HIGH;
    s->e = e;
    s->pos = 0;
    s->size = size;
    s->size_known = size_known ? 1u : 0u;
    s->toggle = 0;
    s->timer_us = 0;
    s->crc = 0;
    s->seq = 0;
    s->discard = 0;
    s->held_len = 0;
    if (e->type == CO_T_DOMAIN && co->app.domain)
        return co->app.domain(co->app.ctx, e, CO_DOM_BEGIN, 0, 0, size_known ? size : 0u);
    return CO_AB_NONE;
}

static void initiate_download(co_t *co, const uint8_t *d, const co_od_entry_t *e)
{
    co_sdo_t *s = &co->sdo;
    uint8_t r[8] = {0x60u, d[1], d[2], d[3], 0, 0, 0, 0};
    uint32_t ab;
    if (d[0] & 0x02u) {                                   /* expedited */
        uint32_t n = (d[0] & 0x01u) ? 4u - ((d[0] >> 2) & 3u)
                   : (e->type <= CO_T_U32 ? e->size : 4u);
        ab = start_download(co, e, true, n);
        if (!ab) ab = sink(co, &d[4], n);
        if (!ab) ab = finish_download(co);
        s->state = SDO_IDLE;
        if (ab) { end_transfer(co); send_abort(co, e->index, e->sub, ab); return; }
        s->e = 0;
        respond(co, r);
        return;
    }
    ab = start_download(co, e, (d[0] & 0x01u) != 0u, co_le32(&d[4]));
    if (ab) { s->state = SDO_IDLE; s->e = 0; send_abort(co, e->index, e->sub, ab); return; }
    s->state = SDO_DL_SEG;
    respond(co, r);
}

static void download_segment(co_t *co, const uint8_t *d)
{
    co_sdo_t *s = &co->sdo;
    uint8_t r[8] = {0};
    uint32_t ab;
    if ((d[0] & 0x10u) != s->toggle) { abort_transfer(co, CO_AB_TOGGLE); return; }
    ab = sink(co, &d[1], 7u - ((d[0] >> 1) & 7u));
    if (!ab && s->size_known && s->pos > s->size) ab = CO_AB_LEN_HIGH;
    if (!ab && (d[0] & 0x01u)) ab = finish_download(co);
    if (ab) { abort_transfer(co, ab); return; }
    r[0] = (uint8_t)(0x20u | s->toggle);
    s->toggle ^= 0x10u;
    s->timer_us = 0;
    if (d[0] & 0x01u) { s->state = SDO_IDLE; s->e = 0; }
    respond(co, r);
}

static void initiate_upload(co_t *co, const uint8_t *d, const co_od_entry_t *e)
{
    co_sdo_t *s = &co->sdo;
    uint8_t r[8] = {0, d[1], d[2], d[3], 0, 0, 0, 0};
    uint32_t n, i;
    if (!(e->access & CO_A_R) || e->type == CO_T_DOMAIN) { send_abort(co, e->index, e->sub, CO_AB_WRITEONLY); return; }
    n = co_od_get(&co->od, e, s->buf, sizeof(s->buf));
    if (n >= 1u && n <= 4u) {
        r[0] = (uint8_t)(0x43u | ((4u - n) << 2));
        for (i = 0; i < n; i++) r[4 + i] = s->buf[i];
        respond(co, r);
        return;
    }
    r[0] = 0x41u;
    co_put_le32(&r[4], n);
    s->e = e;
    s->size = n;
    s->pos = 0;
    s->toggle = 0;
    s->timer_us = 0;
    s->state = SDO_UL_SEG;
    respond(co, r);
}

static void upload_segment(co_t *co, const uint8_t *d)
{
    co_sdo_t *s = &co->sdo;
    uint8_t r[8] = {0};
    uint32_t n = s->size - s->pos, i;
    if ((d[0] & 0x10u) != s->toggle) { abort_transfer(co, CO_AB_TOGGLE); return; }
    if (n > 7u) n = 7u;
    for (i = 0; i < n; i++) r[1 + i] = s->buf[s->pos + i];
    s->pos += n;
    r[0] = (uint8_t)(s->toggle | ((7u - n) << 1) | (s->pos >= s->size ? 1u : 0u));
    s->toggle ^= 0x10u;
    s->timer_us = 0;
    if (s->pos >= s->size) { s->state = SDO_IDLE; s->e = 0; }
    respond(co, r);
}

static void initiate_block_download(co_t *co, const uint8_t *d, const co_od_entry_t *e)
{
    co_sdo_t *s = &co->sdo;
    uint8_t r[8] = {0xA4u, d[1], d[2], d[3], CO_SDO_BLKSIZE, 0, 0, 0};
    uint32_t ab = start_download(co, e, (d[0] & 0x02u) != 0u, co_le32(&d[4]));
    if (ab) { s->state = SDO_IDLE; s->e = 0; send_abort(co, e->index, e->sub, ab); return; }
    s->crc_on = (d[0] & 0x04u) ? 1u : 0u;
    s->state = SDO_BLK_DL;
    respond(co, r);
}

static void block_ack(co_t *co)
{
    uint8_t r[8] = {0xA2u, co->sdo.seq, CO_SDO_BLKSIZE, 0, 0, 0, 0, 0};
    respond(co, r);
}

static void block_segment(co_t *co, const uint8_t *d)
{
    co_sdo_t *s = &co->sdo;
    uint8_t seq = d[0] & 0x7Fu, i;
    uint32_t ab;
    s->timer_us = 0;
    if (seq != (uint8_t)(s->seq + 1u)) {
        /* Lost or repeated segment: acknowledge what we have once, then drop
         * the rest of the block until the client restarts at sequence 1. */
        if (!s->discard) { block_ack(co); s->discard = 1; s->seq = 0; }
        return;
    }
    s->discard = 0;
    s->seq = seq;
    if (d[0] & 0x80u) {                   /* last segment: its fill count comes with the end request */
        for (i = 0; i < 7u; i++) s->held[i] = d[1 + i];
        s->held_len = 7;
        block_ack(co);
        s->state = SDO_BLK_END;
        return;
    }
    if (s->crc_on) s->crc = co_crc16(s->crc, &d[1], 7);
    ab = sink(co, &d[1], 7);
    if (!ab && s->size_known && s->pos > s->size) ab = CO_AB_LEN_HIGH;
    if (ab) { abort_transfer(co, ab); return; }
    if (seq >= CO_SDO_BLKSIZE) { block_ack(co); s->seq = 0; }
}

static void block_end(co_t *co, const uint8_t *d)
{
    co_sdo_t *s = &co->sdo;
    uint8_t r[8] = {0xA1u, 0, 0, 0, 0, 0, 0, 0};
    uint32_t n = 7u - ((d[0] >> 2) & 7u), ab;
    if ((d[0] & 0xE3u) != 0xC1u) { abort_transfer(co, CO_AB_CMD); return; }
    if (s->crc_on) s->crc = co_crc16(s->crc, s->held, n);
    ab = sink(co, s->held, n);
    if (!ab && s->crc_on && co_le16(&d[1]) != s->crc) ab = CO_AB_CRC;
    if (!ab) ab = finish_download(co);
    if (ab) { abort_transfer(co, ab); return; }
    s->state = SDO_IDLE;
    s->e = 0;
    respond(co, r);
}

void co_sdo_rx(co_t *co, const sd_can_frame_t *f)
{
    co_sdo_t *s = &co->sdo;
    const uint8_t *d = f->data;
    const co_od_entry_t *e;
    uint32_t ab;
    uint8_t ccs = (uint8_t)(d[0] >> 5);
    if (f->dlc != 8u || f->rtr) { co->stats.ignored++; return; }
    if (s->state == SDO_BLK_DL) {         /* inside a sub-block every frame is a segment ... */
        if (d[0] == 0x80u) { end_transfer(co); return; }   /* ... except an abort (seq 0 is invalid) */
        block_segment(co, d);
        return;
    }
    if (s->state == SDO_BLK_END && ccs != 4u && ccs != 1u && ccs != 2u) { block_end(co, d); return; }
    switch (ccs) {
    case 0u:                               /* download segment */
        if (s->state != SDO_DL_SEG) { end_transfer(co); send_abort(co, co_le16(&d[1]), d[3], CO_AB_CMD); return; }
        download_segment(co, d);
        return;
    case 3u:                               /* upload segment */
        if (s->state != SDO_UL_SEG) { end_transfer(co); send_abort(co, co_le16(&d[1]), d[3], CO_AB_CMD); return; }
        upload_segment(co, d);
        return;
    case 4u:                               /* abort from the client: no response */
        end_transfer(co);
        return;
    case 1u: case 2u: case 6u:
        if (ccs == 6u && (d[0] & 0x01u)) { /* block end without a block */
            end_transfer(co);
            send_abort(co, co_le16(&d[1]), d[3], CO_AB_CMD);
            return;
        }
        end_transfer(co);                  /* a new initiate replaces a stale transfer */
        e = co_od_find(&co->od, co_le16(&d[1]), d[3], &ab);
        if (!e) { send_abort(co, co_le16(&d[1]), d[3], ab); return; }
        if (ccs == 1u) initiate_download(co, d, e);
        else if (ccs == 2u) initiate_upload(co, d, e);
        else initiate_block_download(co, d, e);
        return;
    default:                               /* 5 block upload, 7: not supported */
        end_transfer(co);
        send_abort(co, co_le16(&d[1]), d[3], CO_AB_CMD);
        return;
    }
}
