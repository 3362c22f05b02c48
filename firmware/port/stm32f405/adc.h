/* ADC1 injected group, triggered by TIM1 CC4 (counter peak): phase current A
 * (PC0 = IN10), phase current B (PC1 = IN11), DC bus (PC2 = IN12); 12-bit,
 * 15-cycle sampling at 21 MHz (about 3.9 us for the three). JEOC raises the
 * ADC interrupt, in which the current loop runs. */
#ifndef TGT_ADC_H
#define TGT_ADC_H

#include <stdint.h>

typedef enum tgt_adc_err {
    TGT_ADC_OK = 0,
    TGT_ADC_ERR_ABSENT = -2   /* injected sequence register did not read back */
} tgt_adc_err_t;

tgt_adc_err_t tgt_adc_init(void);
/* Clear the end-of-injected-sequence flag (first thing in the ADC IRQ). */
void tgt_adc_ack(void);
void tgt_adc_read(uint16_t *ia, uint16_t *ib, uint16_t *vbus);

#endif
