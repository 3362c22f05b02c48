#include "iwdg.h"
#include "f405_regs.h"

#define LSI_HZ 32000u
#define SR_TIMEOUT_LOOPS 200000u   /* an update takes ~5 LSI periods = 160 us */

uint32_t tgt_iwdg_calc(uint32_t timeout_ms, uint32_t *pr_out, uint32_t *rlr_out)
{
    uint32_t pr = 0u, div = 4u;   /* PR = 0 -> /4 ... PR = 6 -> /256 */
    if (timeout_ms == 0u) timeout_ms = 1u;
    if (timeout_ms > 32000u) timeout_ms = 32000u;
    while (pr < 6u && (LSI_HZ / div) * timeout_ms / 1000u > 4095u) {
        pr++;
        div <<= 1;
    }
    uint32_t rlr = (LSI_HZ / div) * timeout_ms / 1000u;
    if (rlr > 4095u) rlr = 4095u;
    if (rlr == 0u) rlr = 1u;
    *pr_out = pr;
    *rlr_out = rlr;
    return (rlr * div * 1000u) / LSI_HZ;   /* the timeout it gives, ms (nominal LSI) */
}

bool tgt_iwdg_start(uint32_t timeout_ms)
{
    uint32_t pr, rlr;
    (void)tgt_iwdg_calc(timeout_ms, &pr, &rlr);
    REG32(IWDG_BASE + IWDG_KR) = IWDG_KEY_START;    /* also starts the LSI */
    REG32(IWDG_BASE + IWDG_KR) = IWDG_KEY_UNLOCK;
    REG32(IWDG_BASE + IWDG_PR) = pr;
    REG32(IWDG_BASE + IWDG_RLR) = rlr;
    uint32_t n = SR_TIMEOUT_LOOPS;
    while ((REG32(IWDG_BASE + IWDG_SR) & 3u) && --n) {
    }
    REG32(IWDG_BASE + IWDG_KR) = IWDG_KEY_RELOAD;
    /* Once the update is done PR/RLR read back what was written; a watchdog
     * that is not there (QEMU) reads 0. */
    return n != 0u && REG32(IWDG_BASE + IWDG_RLR) == rlr && REG32(IWDG_BASE + IWDG_PR) == pr;
}

void tgt_iwdg_kick(void)
{
    REG32(IWDG_BASE + IWDG_KR) = IWDG_KEY_RELOAD;
}

bool tgt_iwdg_caused_reset(void)
{
    bool wd = (REG32(RCC_BASE + RCC_CSR) & RCC_CSR_IWDGRSTF) != 0u;
    REG32(RCC_BASE + RCC_CSR) |= RCC_CSR_RMVF;
    return wd;
}
