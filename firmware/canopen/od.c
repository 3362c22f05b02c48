/* Object dictionary access (see od.h). Values are kept in native types in their
 * store and converted to/from little-endian bytes here, so the rest of the
 * stack never depends on the host's byte order. */
#include "od.h"

uint32_t co_le32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

uint16_t co_le16(const uint8_t *p)
{
    return (uint16_t)((uint16_t)p[0] | ((uint16_t)p[1] << 8));
}

void co_put_le32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); p[2] = (uint8_t)(v >> 16); p[3] = (uint8_t)(v >> 24);
}

void co_put_le16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8);
}

void co_od_init(co_od_t *od, co_od_ram_t *ram, void *cfg)
{
    od->table = co_od_gen_table(&od->count);
    od->base[CO_S_RAM] = ram;
    od->base[CO_S_CFG] = cfg;
    od->base[CO_S_DOMAIN] = 0;
}

const co_od_entry_t *co_od_find(const co_od_t *od, uint16_t index, uint8_t sub, uint32_t *abort)
{
    uint32_t key = ((uint32_t)index << 8) | sub;
    uint16_t lo = 0, hi = od->count;
    while (lo < hi) {                     /* first entry with key >= wanted */
        uint16_t mid = (uint16_t)((lo + hi) / 2u);
        uint32_t k = ((uint32_t)od->table[mid].index << 8) | od->table[mid].sub;
        if (k < key) lo = (uint16_t)(mid + 1u); else hi = mid;
    }
    if (lo < od->count && od->table[lo].index == index) {
        if (od->table[lo].sub == sub) {
            *abort = CO_AB_NONE;
            return &od->table[lo];
        }
        *abort = CO_AB_NO_SUB;
        return 0;
    }
    /* The index may still exist with only smaller sub-indices. */
    *abort = (lo > 0 && od->table[lo - 1u].index == index) ? CO_AB_NO_SUB : CO_AB_NO_OBJ;
    return 0;
}

static uint8_t *ptr(const co_od_t *od, const co_od_entry_t *e)
{
    uint8_t *b = (uint8_t *)od->base[e->store];
    return b ? b + e->offset : 0;
}

uint32_t co_od_len(const co_od_t *od, const co_od_entry_t *e)
{
    const uint8_t *p = ptr(od, e);
    uint32_t n = 0;
    if (e->type == CO_T_DOMAIN || !p) return 0;
    if (e->type != CO_T_VSTR) return e->size;
    while (n < e->size && p[n] != 0u) n++;
    return n;
}

static uint32_t raw_get(const uint8_t *p, const co_od_entry_t *e)
{
    switch (e->size) {
    case 1: return *p;
    case 2: return *(const uint16_t *)(const void *)p;
    default: return *(const uint32_t *)(const void *)p;
    }
}

uint32_t co_od_u32(const co_od_t *od, const co_od_entry_t *e)
{
    const uint8_t *p = ptr(od, e);
    uint32_t v;
    if (!p || e->type >= CO_T_VSTR) return 0;
    v = raw_get(p, e);
    if (e->type == CO_T_I8) v = (uint32_t)(int32_t)(int8_t)(uint8_t)v;
    if (e->type == CO_T_I16) v = (uint32_t)(int32_t)(int16_t)(uint16_t)v;
    return v;
}

uint32_t co_od_get(const co_od_t *od, const co_od_entry_t *e, uint8_t *buf, uint32_t cap)
{
    const uint8_t *p = ptr(od, e);
    uint32_t n = co_od_len(od, e), i, v;
    if (!p || n > cap) return 0;
    if (e->type == CO_T_VSTR) {
        for (i = 0; i < n; i++) buf[i] = p[i];
        return n;
    }
    v = raw_get(p, e);
    for (i = 0; i < n; i++) buf[i] = (uint8_t)(v >> (8u * i));
    return n;
}

uint32_t co_od_check(const co_od_entry_t *e, const uint8_t *buf, uint32_t len)
{
    uint32_t v = 0, i;
    if (e->type == CO_T_DOMAIN) return CO_AB_NONE;
    if (e->type == CO_T_VSTR) return len > e->size ? CO_AB_LEN_HIGH : CO_AB_NONE;
    if (len > e->size) return CO_AB_LEN_HIGH;
    if (len < e->size) return CO_AB_LEN_LOW;
    if (!(e->flags & CO_F_RANGE)) return CO_AB_NONE;
    for (i = 0; i < len; i++) v |= (uint32_t)buf[i] << (8u * i);
    if (e->type <= CO_T_I32) {
        int32_t s = e->type == CO_T_I8 ? (int32_t)(int8_t)(uint8_t)v
                  : e->type == CO_T_I16 ? (int32_t)(int16_t)(uint16_t)v : (int32_t)v;
        if (s > (int32_t)e->max) return CO_AB_VALUE_HIGH;
        if (s < (int32_t)e->min) return CO_AB_VALUE_LOW;
    } else {
        if (v > e->max) return CO_AB_VALUE_HIGH;
        if (v < e->min) return CO_AB_VALUE_LOW;
    }
    return CO_AB_NONE;
}

void co_od_put_at(void *base, const co_od_entry_t *e, const uint8_t *buf, uint32_t len)
{
    uint8_t *p;
    uint32_t v = 0, i;
    if (!base || e->type == CO_T_DOMAIN) return;
    p = (uint8_t *)base + e->offset;
    if (e->type == CO_T_VSTR) {       /* strings keep a terminator: the field is size + 1 */
        for (i = 0; i < len && i < e->size; i++) p[i] = buf[i];
        for (; i <= e->size; i++) p[i] = 0;
        return;
    }
    for (i = 0; i < len && i < 4u; i++) v |= (uint32_t)buf[i] << (8u * i);
    switch (e->size) {
    case 1: *p = (uint8_t)v; break;
    case 2: *(uint16_t *)(void *)p = (uint16_t)v; break;
    default: *(uint32_t *)(void *)p = v; break;
    }
}

void co_od_put(const co_od_t *od, const co_od_entry_t *e, const uint8_t *buf, uint32_t len)
{
    co_od_put_at(od->base[e->store], e, buf, len);
}

void co_od_defaults(const co_od_t *od, uint16_t lo, uint16_t hi, uint8_t node_id)
{
    uint16_t i;
    for (i = 0; i < od->count; i++) {
        const co_od_entry_t *e = &od->table[i];
        uint8_t b[4];
        if (e->store != CO_S_RAM || e->index < lo || e->index > hi) continue;
        if (e->type == CO_T_VSTR) {
            const char *s = e->def_str ? e->def_str : "";
            uint32_t n = 0;
            while (s[n] != '\0' && n < e->size) n++;
            co_od_put(od, e, (const uint8_t *)s, n);
            continue;
        }
        co_put_le32(b, e->def + ((e->flags & CO_F_NODEID) ? node_id : 0u));
        co_od_put(od, e, b, e->size);
    }
}
