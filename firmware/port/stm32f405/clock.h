/* System clock: 168 MHz SYSCLK from the PLL, AHB 168 MHz, APB1 42 MHz
 * (timers 84 MHz), APB2 84 MHz (timers 168 MHz), USB/SDIO 48 MHz. */
#ifndef TGT_CLOCK_H
#define TGT_CLOCK_H

#include <stdint.h>

#define TGT_SYSCLK_HZ  168000000u
#define TGT_APB1_HZ     42000000u
#define TGT_APB2_HZ     84000000u
#define TGT_TIM_APB2_HZ 168000000u

/* Clock status bits (0 = HSE crystal -> PLL 168 MHz, the normal case). */
typedef enum tgt_clk_flags {
    TGT_CLK_HSI_FALLBACK = 1,  /* HSE did not start in time: 16 MHz RC -> PLL */
    TGT_CLK_PLL_UNLOCKED = 2   /* PLL never reported lock (see clock.c) */
} tgt_clk_flags_t;

/* Bring the clock tree up; every wait is bounded. Returns tgt_clk_flags_t bits. */
uint32_t tgt_clock_init(void);

#endif
