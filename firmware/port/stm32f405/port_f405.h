/* The target's sd_port_t: every hardware callback the portable code may use,
 * bound to the drivers in this directory. NVM addresses are offsets from the
 * flash base (0x08000000): reads anywhere in the 1 MiB, writes and erases only
 * in the parameter store, the boot-control sector and the slot not running. */
#ifndef TGT_PORT_F405_H
#define TGT_PORT_F405_H

#include <stdint.h>
#include "port.h"

typedef enum tgt_nvm_err {
    TGT_NVM_ERR_RANGE = -1,     /* outside a writable region / not sector-aligned */
    TGT_NVM_ERR_BUSY = -2,      /* power stage on: flash stalls would stop the current loop */
    TGT_NVM_ERR_FLASH = -3      /* flash driver error (timeout, protection, verify) */
} tgt_nvm_err_t;

typedef struct tgt_port_ctx {
    uint32_t run_slot_off;      /* offset of the slot this image runs from */
    uint32_t other_slot_off;    /* the slot a firmware update may write */
    int32_t  last_flash_err;    /* tgt_flash_err_t of the last failing operation */
} tgt_port_ctx_t;

void tgt_port_init(sd_port_t *port, tgt_port_ctx_t *ctx, uint32_t run_slot_addr);

#endif
