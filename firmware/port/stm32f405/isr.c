#include "isr.h"
#include "adc.h"

tgt_ctl_t tgt_isr_ctl;

void ADC_IRQHandler(void)
{
    tgt_adc_ack();
    if (tgt_isr_ctl.drive) (void)tgt_ctl_step(&tgt_isr_ctl);
}

void PendSV_Handler(void)
{
    if (tgt_isr_ctl.drive) tgt_ctl_slow(&tgt_isr_ctl);
}
