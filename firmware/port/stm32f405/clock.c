/* Clock tree bring-up from reset (HSI 16 MHz running).
 * HSE 8 MHz: PLLM=8 -> 1 MHz, PLLN=336 -> VCO 336 MHz, PLLP=2 -> 168 MHz,
 * PLLQ=7 -> 48 MHz. HSI fallback: PLLM=16, rest equal, same frequencies.
 * Every wait on a ready flag is bounded by a loop count (there is no timer
 * yet); on timeout the next option is taken. QEMU does not model the RCC
 * (reads 0): HSE times out -> HSI, PLL lock times out -> TGT_CLK_PLL_UNLOCKED,
 * in which case the switch is still requested (a real chip without PLL lock
 * keeps running from HSI, QEMU runs at its fixed 168 MHz anyway). */
#include "clock.h"
#include "f405_regs.h"

/* ~2 ms at 16 MHz HSI for the loop below; HSE start-up is typ. 2 ms. */
#define HSE_TIMEOUT_LOOPS  50000u
#define PLL_TIMEOUT_LOOPS  50000u
#define SW_TIMEOUT_LOOPS   50000u

static int wait_set(uint32_t addr, uint32_t mask, uint32_t loops)
{
    while (loops--) {
        if (REG32(addr) & mask) return 1;
    }
    return 0;
}

uint32_t tgt_clock_init(void)
{
    uint32_t flags = 0u;
    uint32_t pllm = 8u;

    /* Scale 1 regulator, needed above 144 MHz. */
    REG32(RCC_BASE + RCC_APB1ENR) |= RCC_APB1ENR_PWR;
    REG32(PWR_BASE + PWR_CR) |= PWR_CR_VOS;

    REG32(RCC_BASE + RCC_CR) |= RCC_CR_HSEON;
    if (!wait_set(RCC_BASE + RCC_CR, RCC_CR_HSERDY, HSE_TIMEOUT_LOOPS)) {
        REG32(RCC_BASE + RCC_CR) &= ~RCC_CR_HSEON;
        flags |= TGT_CLK_HSI_FALLBACK;
        pllm = 16u;
    }

    REG32(RCC_BASE + RCC_CR) &= ~RCC_CR_PLLON;
    /* PLLM [5:0], PLLN [14:6], PLLP [17:16] (0 = /2), PLLSRC [22], PLLQ [27:24];
     * the reserved bits keep their reset value. */
    const uint32_t fields = 0x0F437FFFu;
    REG32(RCC_BASE + RCC_PLLCFGR) = (REG32(RCC_BASE + RCC_PLLCFGR) & ~fields) |
                                    pllm | (336u << 6) | (0u << 16) | (7u << 24) |
                                    ((flags & TGT_CLK_HSI_FALLBACK) ? 0u : RCC_PLLCFGR_SRC_HSE);
    if (!(flags & TGT_CLK_HSI_FALLBACK)) REG32(RCC_BASE + RCC_CR) |= RCC_CR_CSSON; /* HSE loss -> NMI, HSI */
    REG32(RCC_BASE + RCC_CR) |= RCC_CR_PLLON;

    /* Flash wait states before the speed goes up: 5 WS at 168 MHz, 3.3 V. */
    REG32(FLASH_IF_BASE + FLASH_ACR) = FLASH_ACR_LATENCY_5WS | FLASH_ACR_PRFTEN |
                                       FLASH_ACR_ICEN | FLASH_ACR_DCEN;
    REG32(RCC_BASE + RCC_CFGR) = (REG32(RCC_BASE + RCC_CFGR) & ~0xFCF0u) |
                                 RCC_CFGR_PPRE1_DIV4 | RCC_CFGR_PPRE2_DIV2;

    if (!wait_set(RCC_BASE + RCC_CR, RCC_CR_PLLRDY, PLL_TIMEOUT_LOOPS)) {
        /* Selecting an unlocked PLL is ignored by the hardware (SW stays HSI),
         * so this is safe on a real part; flagged for the banner. */
        flags |= TGT_CLK_PLL_UNLOCKED;
    }
    REG32(RCC_BASE + RCC_CFGR) = (REG32(RCC_BASE + RCC_CFGR) & ~RCC_CFGR_SW_MASK) | RCC_CFGR_SW_PLL;
    uint32_t n = SW_TIMEOUT_LOOPS;
    while (n-- && (REG32(RCC_BASE + RCC_CFGR) & RCC_CFGR_SWS_MASK) != RCC_CFGR_SWS_PLL) {
    }
    return flags;
}
