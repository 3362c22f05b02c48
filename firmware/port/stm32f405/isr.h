/* The one piece of state the 20 kHz interrupt reaches: which drive to tick
 * through which port. Written by main() before TIM1 starts, read by the IRQs. */
#ifndef TGT_ISR_H
#define TGT_ISR_H

#include "control.h"

extern tgt_ctl_t tgt_isr_ctl;

/* ADC end of injected sequence: acknowledge, then one current-loop period
 * (fast path; pends PendSV when a slow loop fell due). */
void ADC_IRQHandler(void);
/* The slow loops (speed, position) of the last due mask, below the ADC IRQ. */
void PendSV_Handler(void);

#endif
