#include "encoder.h"
#include "f405_regs.h"
#include "gpio.h"

tgt_enc_err_t tgt_encoder_init(void)
{
    REG32(RCC_BASE + RCC_AHB1ENR) |= RCC_AHB1ENR_GPIOA;
    REG32(RCC_BASE + RCC_APB1ENR) |= RCC_APB1ENR_TIM5;
    for (uint32_t pin = 0u; pin <= 2u; pin++) tgt_gpio_input_pullup(GPIOA_BASE, pin, 2u);

    REG32(TIM5_BASE + TIM_CR1) = 0u;
    REG32(TIM5_BASE + TIM_PSC) = 0u;
    REG32(TIM5_BASE + TIM_ARR) = 0xFFFFFFFFu;
    if (REG32(TIM5_BASE + TIM_ARR) != 0xFFFFFFFFu) return TGT_ENC_ERR_ABSENT;
    /* CC1S = CC2S = 01 (TI1, TI2), IC1F = IC2F = 0011 (fCK_INT, N = 8). */
    REG32(TIM5_BASE + TIM_CCMR1) = (1u << 0) | (3u << 4) | (1u << 8) | (3u << 12);
    /* CC3S = 01 (TI3 = index), IC3F = 0011. */
    REG32(TIM5_BASE + TIM_CCMR2) = (1u << 0) | (3u << 4);
    /* Non-inverted A/B; CC3E captures on the index rising edge. */
    REG32(TIM5_BASE + TIM_CCER) = (1u << 8);
    REG32(TIM5_BASE + TIM_SMCR) = 3u;            /* SMS = 011: encoder mode 3 (x4) */
    REG32(TIM5_BASE + TIM_CNT) = 0u;             /* 0 = mid-stroke at power-up (drive API) */
    REG32(TIM5_BASE + TIM_SR) = 0u;
    REG32(TIM5_BASE + TIM_CR1) = TIM_CR1_CEN;
    return TGT_ENC_OK;
}

uint32_t tgt_encoder_count(void)
{
    return REG32(TIM5_BASE + TIM_CNT);
}

bool tgt_encoder_index(uint32_t *count)
{
    if (!(REG32(TIM5_BASE + TIM_SR) & TIM_SR_CC3IF)) return false;
    *count = REG32(TIM5_BASE + TIM_CCR3);        /* reading CCR3 clears CC3IF */
    return true;
}
