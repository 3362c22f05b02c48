#include "systick.h"
#include "f405_regs.h"

static volatile uint32_t g_ms;       /* the one counter the SysTick IRQ owns */
static uint32_t g_cycles_per_us;     /* written once at init */

void SysTick_Handler(void)
{
    g_ms++;
}

void tgt_systick_init(uint32_t core_hz)
{
    g_cycles_per_us = core_hz / 1000000u;
    REG32(SYSTICK_BASE + SYSTICK_LOAD) = core_hz / 1000u - 1u;
    REG32(SYSTICK_BASE + SYSTICK_VAL) = 0u;
    REG32(SCB_BASE + SCB_SHPR3) = (REG32(SCB_BASE + SCB_SHPR3) & 0x00FFFFFFu) | (0xC0u << 24); /* prio 12 of 16 */
    REG32(SYSTICK_BASE + SYSTICK_CTRL) = SYSTICK_CTRL_CLKSOURCE | SYSTICK_CTRL_TICKINT | SYSTICK_CTRL_ENABLE;
}

uint32_t tgt_millis(void)
{
    return g_ms;
}

/* Safe from any priority: if the counter wrapped but the SysTick IRQ has not
 * run yet (we are in a higher-priority ISR), the pending bit tells us. The
 * pending bit is read after VAL, so "pending and VAL near the top" means the
 * wrap came before our VAL read. */
uint32_t tgt_micros(void)
{
    uint32_t ms, val, pend;
    uint32_t load = REG32(SYSTICK_BASE + SYSTICK_LOAD);
    do {
        ms = g_ms;
        val = REG32(SYSTICK_BASE + SYSTICK_VAL);
        pend = REG32(SCB_BASE + SCB_ICSR) & SCB_ICSR_PENDSTSET;
    } while (ms != g_ms);
    if (pend && val > load / 2u) ms++;
    return ms * 1000u + (load - val) / g_cycles_per_us;
}
