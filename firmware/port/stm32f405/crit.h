/* Thread-context critical section against the current loop: BASEPRI masks
 * the ADC interrupt (priority 0x10) and everything below it; the TIM1 break
 * interrupt (priority 0) still runs. Nests (returns the previous level). */
#ifndef TGT_CRIT_H
#define TGT_CRIT_H

#include <stdint.h>

static inline uint32_t tgt_crit_enter(void)
{
    uint32_t old;
    __asm volatile("mrs %0, basepri" : "=r"(old));
    __asm volatile("msr basepri, %0" : : "r"(0x10u) : "memory");
    return old;
}

static inline void tgt_crit_exit(uint32_t old)
{
    __asm volatile("msr basepri, %0" : : "r"(old) : "memory");
}

#endif
