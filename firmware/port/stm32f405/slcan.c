#include "slcan.h"

static int hexval(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
}

static int hexn(const char *p, unsigned n, uint32_t *out)
{
    uint32_t v = 0;
    for (unsigned i = 0; i < n; i++) {
        int h = hexval(p[i]);
        if (h < 0) return 0;
        v = (v << 4) | (uint32_t)h;
    }
    *out = v;
    return 1;
}

void tgt_slcan_init(tgt_slcan_t *s)
{
    s->len = 0;
    s->overflow = 0;
    s->open = 0;
    s->errors = 0;
}

static void put(char reply[TGT_SLCAN_MAX_OUT], const char *text)
{
    size_t i = 0;
    while (text[i] && i + 1u < TGT_SLCAN_MAX_OUT) {
        reply[i] = text[i];
        i++;
    }
    reply[i] = '\0';
}

/* A complete line (without CR). Returns true for a decoded frame. */
static bool line_done(tgt_slcan_t *s, sd_can_frame_t *f, char reply[TGT_SLCAN_MAX_OUT])
{
    const char *l = s->line;
    unsigned n = s->len;
    if (n == 0u) { put(reply, "\r"); return false; }
    switch (l[0]) {
    case 'O': if (n != 1u) break; s->open = 1; put(reply, "\r"); return false;
    case 'C': if (n != 1u) break; s->open = 0; put(reply, "\r"); return false;
    case 'S':
        if (n == 2u && l[1] >= '0' && l[1] <= '8') { put(reply, "\r"); return false; }
        break;
    case 'V': if (n != 1u) break; put(reply, "V0101\r"); return false;
    case 'F': if (n != 1u) break; put(reply, "F00\r"); return false;
    case 't':
    case 'r': {
        uint32_t id, dlc;
        if (!s->open || n < 5u || !hexn(&l[1], 3u, &id) || id > 0x7FFu || !hexn(&l[4], 1u, &dlc) || dlc > 8u) break;
        unsigned want = l[0] == 't' ? 5u + 2u * dlc : 5u;
        if (n != want) break;
        f->id = id;
        f->dlc = (uint8_t)dlc;
        f->rtr = l[0] == 'r';
        for (unsigned i = 0; i < 8u; i++) {
            uint32_t b = 0;
            if (l[0] == 't' && i < dlc && !hexn(&l[5u + 2u * i], 2u, &b)) { put(reply, "\a"); s->errors++; return false; }
            f->data[i] = (uint8_t)b;
        }
        put(reply, "z\r");
        return true;
    }
    default: break;
    }
    s->errors++;
    put(reply, "\a");
    return false;
}

bool tgt_slcan_feed(tgt_slcan_t *s, uint8_t byte, sd_can_frame_t *f, char reply[TGT_SLCAN_MAX_OUT])
{
    reply[0] = '\0';
    if (byte == '\n') return false;                 /* tolerate CR LF */
    if (byte != '\r') {
        if (s->len < TGT_SLCAN_LINE) s->line[s->len++] = (char)byte;
        else s->overflow = 1;
        return false;
    }
    bool got = false;
    if (s->overflow) {
        s->errors++;
        put(reply, "\a");
    } else {
        got = line_done(s, f, reply);
    }
    s->len = 0;
    s->overflow = 0;
    return got;
}

size_t tgt_slcan_format(const sd_can_frame_t *f, char out[TGT_SLCAN_MAX_OUT])
{
    static const char hx[] = "0123456789ABCDEF";
    if (f->id > 0x7FFu || f->dlc > 8u) return 0;
    size_t n = 0;
    out[n++] = f->rtr ? 'r' : 't';
    out[n++] = hx[(f->id >> 8) & 0xFu];
    out[n++] = hx[(f->id >> 4) & 0xFu];
    out[n++] = hx[f->id & 0xFu];
    out[n++] = hx[f->dlc];
    if (!f->rtr) {
        for (unsigned i = 0; i < f->dlc; i++) {
            out[n++] = hx[f->data[i] >> 4];
            out[n++] = hx[f->data[i] & 0xFu];
        }
    }
    out[n++] = '\r';
    out[n] = '\0';
    return n;
}
