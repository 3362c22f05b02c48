#include "dbg_uart.h"
#include "clock.h"
#include "f405_regs.h"
#include "gpio.h"

#define RX_RING 256u
#define TX_RING 1024u

typedef struct dbg {
    volatile uint16_t rx_head, rx_tail;    /* IRQ writes head, main loop tail */
    uint8_t rx[RX_RING];
    uint16_t tx_head, tx_tail;             /* main loop only */
    char tx[TX_RING];
    volatile uint32_t overruns;
} dbg_t;

static dbg_t g_dbg;

void tgt_dbg_init(void)
{
    REG32(RCC_BASE + RCC_AHB1ENR) |= RCC_AHB1ENR_GPIOB;
    REG32(RCC_BASE + RCC_APB1ENR) |= RCC_APB1ENR_USART3;
    tgt_gpio_af(GPIOB_BASE, 10u, 7u);
    tgt_gpio_input_pullup(GPIOB_BASE, 11u, 7u);
    REG32(USART3_BASE + USART_BRR) = (TGT_APB1_HZ + TGT_DBG_BAUD / 2u) / TGT_DBG_BAUD;
    REG32(USART3_BASE + USART_CR1) = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE;
    NVIC_IPR_BYTE(IRQ_USART3) = 0x60u;
    REG32(NVIC_ISER(IRQ_USART3 / 32)) = 1u << (IRQ_USART3 % 32);
}

void USART3_IRQHandler(void)
{
    uint32_t n = 16u;   /* bounded: a stuck RXNE cannot hold the CPU */
    uint32_t sr;
    while (n-- && ((sr = REG32(USART3_BASE + USART_SR)) & (USART_SR_RXNE | USART_SR_ORE))) {
        uint8_t c = (uint8_t)REG32(USART3_BASE + USART_DR);   /* SR then DR clears ORE too */
        if (sr & USART_SR_ORE) g_dbg.overruns++;
        uint16_t head = g_dbg.rx_head, next = (uint16_t)((head + 1u) % RX_RING);
        if (next == g_dbg.rx_tail) {
            g_dbg.overruns++;
            continue;
        }
        g_dbg.rx[head] = c;
        g_dbg.rx_head = next;
    }
}

bool tgt_dbg_getc(uint8_t *c)
{
    uint16_t tail = g_dbg.rx_tail;
    if (tail == g_dbg.rx_head) return false;
    *c = g_dbg.rx[tail];
    g_dbg.rx_tail = (uint16_t)((tail + 1u) % RX_RING);
    return true;
}

bool tgt_dbg_write(const char *s, uint32_t len)
{
    uint32_t used = (g_dbg.tx_head + TX_RING - g_dbg.tx_tail) % TX_RING;
    if (len > TX_RING - 1u - used) return false;
    for (uint32_t i = 0; i < len; i++) {
        g_dbg.tx[g_dbg.tx_head] = s[i];
        g_dbg.tx_head = (uint16_t)((g_dbg.tx_head + 1u) % TX_RING);
    }
    return true;
}

void tgt_dbg_pump(void)
{
    while (g_dbg.tx_tail != g_dbg.tx_head && (REG32(USART3_BASE + USART_SR) & USART_SR_TXE)) {
        REG32(USART3_BASE + USART_DR) = (uint8_t)g_dbg.tx[g_dbg.tx_tail];
        g_dbg.tx_tail = (uint16_t)((g_dbg.tx_tail + 1u) % TX_RING);
    }
}

uint32_t tgt_dbg_rx_overruns(void) { return g_dbg.overruns; }
