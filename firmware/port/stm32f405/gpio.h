/* Pin configuration helper (port base, pin 0..15). */
#ifndef TGT_GPIO_H
#define TGT_GPIO_H

#include <stdint.h>

void tgt_gpio_af(uint32_t port_base, uint32_t pin, uint32_t af);   /* alternate function, fast */
void tgt_gpio_analog(uint32_t port_base, uint32_t pin);
void tgt_gpio_input_pullup(uint32_t port_base, uint32_t pin, uint32_t af);

#endif
