#include "usart.h"
#include "f405_regs.h"
#include "gpio.h"

/* Bounded TXE wait: 115200 baud is ~87 us per byte, i.e. ~14600 cycles; the
 * bound is far above that. A stuck flag drops the byte rather than hanging. */
#define TXE_TIMEOUT_LOOPS 100000u

void tgt_usart_init(uint32_t pclk_hz, uint32_t baud)
{
    REG32(RCC_BASE + RCC_AHB1ENR) |= RCC_AHB1ENR_GPIOB;
    REG32(RCC_BASE + RCC_APB2ENR) |= RCC_APB2ENR_USART1;
    tgt_gpio_af(GPIOB_BASE, 6u, 7u);
    tgt_gpio_input_pullup(GPIOB_BASE, 7u, 7u);
    /* Oversampling by 16: BRR = pclk / baud as 12.4 fixed point, rounded. */
    REG32(USART1_BASE + USART_BRR) = (pclk_hz + baud / 2u) / baud;
    REG32(USART1_BASE + USART_CR1) = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE;
}

#define RING 512u
static char g_ring[RING];
static uint32_t g_head, g_tail;   /* thread context only */

void tgt_usart_pump(void)
{
    while (g_tail != g_head && (REG32(USART1_BASE + USART_SR) & USART_SR_TXE)) {
        REG32(USART1_BASE + USART_DR) = (uint8_t)g_ring[g_tail];
        g_tail = (g_tail + 1u) % RING;
    }
}

void tgt_usart_flush(void)
{
    uint32_t n = TXE_TIMEOUT_LOOPS;
    while (g_tail != g_head && n--) {
        uint32_t t = g_tail;
        tgt_usart_pump();
        if (g_tail != t) n = TXE_TIMEOUT_LOOPS;
    }
    g_tail = g_head;   /* a dead USART drops the text rather than hanging */
}

static void putc_bounded(char c)
{
    uint32_t next = (g_head + 1u) % RING;
    if (next == g_tail) tgt_usart_flush();
    g_ring[g_head] = c;
    g_head = (g_head + 1u) % RING;
}

void tgt_usart_puts(const char *s)
{
    while (*s) {
        if (*s == '\n') putc_bounded('\r');
        putc_bounded(*s++);
    }
}

void tgt_usart_put_u32(uint32_t v)
{
    char buf[11];
    int i = 10;
    buf[i] = '\0';
    do {
        buf[--i] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v != 0u);
    tgt_usart_puts(&buf[i]);
}

void tgt_usart_put_i32(int32_t v)
{
    if (v < 0) {
        tgt_usart_puts("-");
        tgt_usart_put_u32(0u - (uint32_t)v);
    } else {
        tgt_usart_put_u32((uint32_t)v);
    }
}

void tgt_usart_put_hex(uint32_t v, uint32_t digits)
{
    char buf[9];
    if (digits > 8u) digits = 8u;
    buf[digits] = '\0';
    for (uint32_t i = 0; i < digits; i++) {
        buf[digits - 1u - i] = "0123456789abcdef"[v & 0xFu];
        v >>= 4;
    }
    tgt_usart_puts(buf);
}
