/* Object dictionary access: lookup, typed read/write with the CiA 301 checks
 * (existence, access, length, value range) shared by the SDO server and the PDOs.
 * The table itself is generated (gen/co_od_gen.c) from od/objects.od. */
#ifndef CO_OD_H
#define CO_OD_H

#include <stdint.h>
#include <stdbool.h>
#include "gen/co_od_gen.h"

typedef enum co_type {
    CO_T_I8, CO_T_I16, CO_T_I32, CO_T_U8, CO_T_U16, CO_T_U32, CO_T_VSTR, CO_T_DOMAIN
} co_type_t;

enum { CO_A_R = 1u, CO_A_W = 2u, CO_A_RW = 3u, CO_A_TPDO = 4u, CO_A_RPDO = 8u };
enum { CO_S_RAM = 0u, CO_S_CFG = 1u, CO_S_DOMAIN = 2u, CO_S_COUNT = 3u };
/* CO_F_HOOK: writes are validated (and acted on) by the stack or the application
 * before they are stored; CO_F_NODEID: default is relative to the node-ID;
 * CO_F_RANGE: min/max are checked; CO_F_APP: application area (0x2000+), reset on reset node. */
enum { CO_F_NODEID = 1u, CO_F_HOOK = 2u, CO_F_RANGE = 4u, CO_F_APP = 8u };

typedef struct co_od_entry {
    uint16_t index;
    uint8_t  sub;
    uint8_t  type;       /* co_type_t */
    uint8_t  access;     /* CO_A_* */
    uint8_t  store;      /* CO_S_* */
    uint8_t  flags;      /* CO_F_* */
    uint8_t  size;       /* bytes; maximum length for strings */
    uint16_t offset;     /* into the store's base (co_od_ram_t or sd_drive_config_t) */
    uint32_t def;        /* default, bit pattern of the type */
    uint32_t min;        /* range, bit patterns interpreted by type */
    uint32_t max;
    const char *def_str; /* default of strings */
} co_od_entry_t;

/* CiA 301 SDO abort codes (0 = no error). */
enum {
    CO_AB_NONE = 0u,
    CO_AB_TOGGLE = 0x05030000u,
    CO_AB_TIMEOUT = 0x05040000u,
    CO_AB_CMD = 0x05040001u,
    CO_AB_BLKSIZE = 0x05040002u,
    CO_AB_SEQNO = 0x05040003u,
    CO_AB_CRC = 0x05040004u,
    CO_AB_UNSUPP = 0x06010000u,
    CO_AB_WRITEONLY = 0x06010001u,
    CO_AB_READONLY = 0x06010002u,
    CO_AB_NO_OBJ = 0x06020000u,
    CO_AB_NO_MAP = 0x06040041u,
    CO_AB_MAP_LEN = 0x06040042u,
    CO_AB_PRAM_INCOMPAT = 0x06040043u,
    CO_AB_TYPE_LEN = 0x06070010u,
    CO_AB_LEN_HIGH = 0x06070012u,
    CO_AB_LEN_LOW = 0x06070013u,
    CO_AB_NO_SUB = 0x06090011u,
    CO_AB_VALUE = 0x06090030u,
    CO_AB_VALUE_HIGH = 0x06090031u,
    CO_AB_VALUE_LOW = 0x06090032u,
    CO_AB_GENERAL = 0x08000000u,
    CO_AB_DATA_STORE = 0x08000020u,
    CO_AB_STATE = 0x08000022u
};

/* Generated table, sorted by (index, sub). */
const co_od_entry_t *co_od_gen_table(uint16_t *count);

typedef struct co_od {
    const co_od_entry_t *table;
    uint16_t count;
    void *base[CO_S_COUNT];   /* storage per store kind (CO_S_DOMAIN: unused) */
} co_od_t;

void co_od_init(co_od_t *od, co_od_ram_t *ram, void *cfg);
/* Entry lookup; *abort says which: CO_AB_NO_OBJ or CO_AB_NO_SUB. */
const co_od_entry_t *co_od_find(const co_od_t *od, uint16_t index, uint8_t sub, uint32_t *abort);
/* Current length of the value (strings: up to the terminator). */
uint32_t co_od_len(const co_od_t *od, const co_od_entry_t *e);
/* Copy the little-endian value out; returns bytes copied (<= cap). */
uint32_t co_od_get(const co_od_t *od, const co_od_entry_t *e, uint8_t *buf, uint32_t cap);
/* Length and range checks only (no access check, no store): abort code or 0. */
uint32_t co_od_check(const co_od_entry_t *e, const uint8_t *buf, uint32_t len);
/* Store without checks (len already validated). */
void     co_od_put(const co_od_t *od, const co_od_entry_t *e, const uint8_t *buf, uint32_t len);
/* Store into an arbitrary base (used to build a candidate config). */
void     co_od_put_at(void *base, const co_od_entry_t *e, const uint8_t *buf, uint32_t len);
/* Restore defaults of the entries in [lo, hi] of the RAM store. */
void     co_od_defaults(const co_od_t *od, uint16_t lo, uint16_t hi, uint8_t node_id);
/* Numeric value as uint32 bit pattern (sign-extended for signed types). */
uint32_t co_od_u32(const co_od_t *od, const co_od_entry_t *e);
/* Little-endian helpers. */
uint32_t co_le32(const uint8_t *p);
uint16_t co_le16(const uint8_t *p);
void     co_put_le32(uint8_t *p, uint32_t v);
void     co_put_le16(uint8_t *p, uint16_t v);

#endif
