/* Internal flash erase and program (RM0090 section 3), 3.3 V: 32-bit
 * parallelism for aligned data, 8-bit otherwise. Every operation is verified
 * by reading back. The CPU stalls on flash fetches while the array is busy
 * (single bank), so interrupts stop too: callers keep the power stage off. */
#ifndef TGT_FLASH_H
#define TGT_FLASH_H

#include <stdint.h>

#define TGT_FLASH_BASE 0x08000000u
#define TGT_FLASH_SIZE (1024u * 1024u)

typedef enum tgt_flash_err {
    TGT_FLASH_OK = 0,
    TGT_FLASH_ERR_RANGE = -1,    /* outside flash or not sector-aligned */
    TGT_FLASH_ERR_TIMEOUT = -2,  /* BSY never cleared within the bound */
    TGT_FLASH_ERR_HW = -3,       /* SR error flag (protection, alignment, sequence) */
    TGT_FLASH_ERR_VERIFY = -4    /* read-back differs (also: no flash interface, e.g. QEMU) */
} tgt_flash_err_t;

/* Sector holding addr (absolute), its start and size; -1 outside flash. */
int32_t tgt_flash_sector(uint32_t addr, uint32_t *start, uint32_t *size);
tgt_flash_err_t tgt_flash_erase_sector(uint32_t sector);
tgt_flash_err_t tgt_flash_program(uint32_t addr, const uint8_t *buf, uint32_t len);

#endif
