#include "flash.h"
#include "f405_regs.h"

/* Sector erase is up to 4 s for 128 K (datasheet, x32); a poll is ~10
 * cycles but the loop is stalled while the array is busy, so this bound only
 * matters if BSY is stuck. */
#define BSY_TIMEOUT_LOOPS 100000000u

int32_t tgt_flash_sector(uint32_t addr, uint32_t *start, uint32_t *size)
{
    if (addr < TGT_FLASH_BASE || addr >= TGT_FLASH_BASE + TGT_FLASH_SIZE) return -1;
    uint32_t off = addr - TGT_FLASH_BASE, s, st, sz;
    if (off < 0x10000u) {
        s = off / 0x4000u; st = s * 0x4000u; sz = 0x4000u;
    } else if (off < 0x20000u) {
        s = 4u; st = 0x10000u; sz = 0x10000u;
    } else {
        s = 5u + (off - 0x20000u) / 0x20000u; st = 0x20000u + (s - 5u) * 0x20000u; sz = 0x20000u;
    }
    if (start) *start = TGT_FLASH_BASE + st;
    if (size) *size = sz;
    return (int32_t)s;
}

static tgt_flash_err_t wait_idle(void)
{
    uint32_t n = BSY_TIMEOUT_LOOPS;
    while (REG32(FLASH_IF_BASE + FLASH_SR) & FLASH_SR_BSY) {
        if (--n == 0u) return TGT_FLASH_ERR_TIMEOUT;
    }
    uint32_t sr = REG32(FLASH_IF_BASE + FLASH_SR);
    REG32(FLASH_IF_BASE + FLASH_SR) = sr & (FLASH_SR_ERRORS | FLASH_SR_EOP);   /* rc_w1 */
    return (sr & FLASH_SR_ERRORS) ? TGT_FLASH_ERR_HW : TGT_FLASH_OK;
}

static void unlock(void)
{
    if (REG32(FLASH_IF_BASE + FLASH_CR) & FLASH_CR_LOCK) {
        REG32(FLASH_IF_BASE + FLASH_KEYR) = FLASH_KEY1;
        REG32(FLASH_IF_BASE + FLASH_KEYR) = FLASH_KEY2;
    }
}

static void lock(void)
{
    REG32(FLASH_IF_BASE + FLASH_CR) = FLASH_CR_LOCK;
}

tgt_flash_err_t tgt_flash_erase_sector(uint32_t sector)
{
    if (sector > 11u) return TGT_FLASH_ERR_RANGE;
    tgt_flash_err_t e = wait_idle();
    if (e == TGT_FLASH_ERR_TIMEOUT) return e;
    unlock();
    REG32(FLASH_IF_BASE + FLASH_CR) = FLASH_CR_PSIZE_X32 | FLASH_CR_SER | (sector << FLASH_CR_SNB_SHIFT);
    REG32(FLASH_IF_BASE + FLASH_CR) |= FLASH_CR_STRT;
    e = wait_idle();
    lock();
    if (e != TGT_FLASH_OK) return e;
    uint32_t start = 0u, size = 0u;
    uint32_t first = sector < 4u ? TGT_FLASH_BASE + sector * 0x4000u
                   : sector == 4u ? TGT_FLASH_BASE + 0x10000u
                   : TGT_FLASH_BASE + 0x20000u + (sector - 5u) * 0x20000u;
    (void)tgt_flash_sector(first, &start, &size);
    for (uint32_t a = start; a < start + size; a += 4u) {
        if (*(const volatile uint32_t *)(uintptr_t)a != 0xFFFFFFFFu) return TGT_FLASH_ERR_VERIFY;
    }
    return TGT_FLASH_OK;
}

tgt_flash_err_t tgt_flash_program(uint32_t addr, const uint8_t *buf, uint32_t len)
{
    if (len == 0u) return TGT_FLASH_OK;
    if (addr < TGT_FLASH_BASE || len > TGT_FLASH_SIZE || addr - TGT_FLASH_BASE > TGT_FLASH_SIZE - len)
        return TGT_FLASH_ERR_RANGE;
    tgt_flash_err_t e = wait_idle();
    if (e == TGT_FLASH_ERR_TIMEOUT) return e;
    unlock();
    uint32_t i = 0u;
    if (((addr | len) & 3u) == 0u) {
        REG32(FLASH_IF_BASE + FLASH_CR) = FLASH_CR_PSIZE_X32 | FLASH_CR_PG;
        for (; i < len && e == TGT_FLASH_OK; i += 4u) {
            uint32_t w = (uint32_t)buf[i] | ((uint32_t)buf[i + 1u] << 8) |
                         ((uint32_t)buf[i + 2u] << 16) | ((uint32_t)buf[i + 3u] << 24);
            *(volatile uint32_t *)(uintptr_t)(addr + i) = w;
            e = wait_idle();
        }
    } else {
        REG32(FLASH_IF_BASE + FLASH_CR) = FLASH_CR_PG;       /* PSIZE x8 */
        for (; i < len && e == TGT_FLASH_OK; i++) {
            *(volatile uint8_t *)(uintptr_t)(addr + i) = buf[i];
            e = wait_idle();
        }
    }
    lock();
    if (e != TGT_FLASH_OK) return e;
    for (i = 0u; i < len; i++) {
        if (*(const volatile uint8_t *)(uintptr_t)(addr + i) != buf[i]) return TGT_FLASH_ERR_VERIFY;
    }
    return TGT_FLASH_OK;
}
