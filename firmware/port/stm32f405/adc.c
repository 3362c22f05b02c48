#include "adc.h"
#include "f405_regs.h"
#include "gpio.h"

#define JSQR_VALUE ((2u << 20) | (10u << 5) | (11u << 10) | (12u << 15)) /* JL=3 conv: JSQ2..4 */

tgt_adc_err_t tgt_adc_init(void)
{
    REG32(RCC_BASE + RCC_AHB1ENR) |= RCC_AHB1ENR_GPIOC;
    REG32(RCC_BASE + RCC_APB2ENR) |= RCC_APB2ENR_ADC1;
    for (uint32_t pin = 0u; pin <= 2u; pin++) tgt_gpio_analog(GPIOC_BASE, pin);

    REG32(ADC_COMMON_BASE + ADC_CCR) = ADC_CCR_ADCPRE_DIV4;    /* 84 MHz / 4 = 21 MHz */
    REG32(ADC1_BASE + ADC_CR2) = 0u;
    REG32(ADC1_BASE + ADC_CR1) = ADC_CR1_SCAN | ADC_CR1_JEOCIE;   /* 12-bit */
    REG32(ADC1_BASE + ADC_SMPR1) = (1u << 0) | (1u << 3) | (1u << 6); /* 15 cycles, ch10..12 */
    REG32(ADC1_BASE + ADC_JSQR) = JSQR_VALUE;
    if (REG32(ADC1_BASE + ADC_JSQR) != JSQR_VALUE) return TGT_ADC_ERR_ABSENT;
    REG32(ADC1_BASE + ADC_SR) = 0u;
    REG32(ADC1_BASE + ADC_CR2) = ADC_CR2_ADON | ADC_CR2_JEXTSEL_TIM1_CC4 | ADC_CR2_JEXTEN_RISING;

    NVIC_IPR_BYTE(IRQ_ADC) = 0x10u;                            /* below break only */
    REG32(NVIC_ISER(IRQ_ADC / 32)) = 1u << (IRQ_ADC % 32);
    return TGT_ADC_OK;
}

void tgt_adc_ack(void)
{
    REG32(ADC1_BASE + ADC_SR) = ~ADC_SR_JEOC;    /* rc_w0 */
}

void tgt_adc_read(uint16_t *ia, uint16_t *ib, uint16_t *vbus)
{
    *ia = (uint16_t)(REG32(ADC1_BASE + ADC_JDR1) & 0xFFFu);
    *ib = (uint16_t)(REG32(ADC1_BASE + ADC_JDR2) & 0xFFFu);
    *vbus = (uint16_t)(REG32(ADC1_BASE + ADC_JDR3) & 0xFFFu);
}
