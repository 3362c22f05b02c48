/* EMCY producer (0x1014), error register (0x1001) and history (0x1003).
 * Frame: code (2), error register (1), info (4, drive fault bits), source (1). */
#include "co.h"

static void update_register(co_t *co)
{
    uint8_t r = 0, i;
    for (i = 0; i < co->emcy_n; i++) r |= co->emcy_class[i];
    co->ram.error_register = (uint8_t)(co->emcy_n ? (r | CO_ER_GENERIC) : 0u);
}

static void send(co_t *co, uint16_t code, uint32_t info, uint8_t source)
{
    uint8_t d[8];
    if ((co->ram.cobid_emcy & 0x80000000u) || co->nmt == CO_NMT_STOPPED || co->nmt == CO_NMT_INIT) return;
    co_put_le16(d, code);
    d[2] = co->ram.error_register;
    co_put_le32(&d[3], info);
    d[7] = source;
    co_send(co, co->ram.cobid_emcy & 0x7FFu, 8, d);
}

bool co_emcy_is_active(const co_t *co, uint16_t code)
{
    uint8_t i;
    for (i = 0; i < co->emcy_n; i++) if (co->emcy_active[i] == code) return true;
    return false;
}

void co_emcy_raise(co_t *co, uint16_t code, uint8_t reg_class, uint32_t info, uint8_t source)
{
    uint32_t hist[8];
    uint8_t i;
    if (co_emcy_is_active(co, code)) return;      /* one EMCY per occurrence */
    if (co->emcy_n < CO_EMCY_ACTIVE) {
        co->emcy_active[co->emcy_n] = code;
        co->emcy_class[co->emcy_n] = reg_class;
        co->emcy_n++;
    }
    update_register(co);
    /* History: newest in sub 1. The fields are separate struct members, so copy through an array. */
    hist[0] = co->ram.err_history_e1; hist[1] = co->ram.err_history_e2; hist[2] = co->ram.err_history_e3;
    hist[3] = co->ram.err_history_e4; hist[4] = co->ram.err_history_e5; hist[5] = co->ram.err_history_e6;
    hist[6] = co->ram.err_history_e7; hist[7] = co->ram.err_history_e8;
    for (i = 7; i > 0; i--) hist[i] = hist[i - 1];
    hist[0] = code | ((info & 0xFFFFu) << 16);
    co->ram.err_history_e1 = hist[0]; co->ram.err_history_e2 = hist[1]; co->ram.err_history_e3 = hist[2];
    co->ram.err_history_e4 = hist[3]; co->ram.err_history_e5 = hist[4]; co->ram.err_history_e6 = hist[5];
    co->ram.err_history_e7 = hist[6]; co->ram.err_history_e8 = hist[7];
    if (co->ram.err_history_count < 8u) co->ram.err_history_count++;
    send(co, code, info, source);
}

void co_emcy_clear(co_t *co, uint16_t code)
{
    uint8_t i, j;
    for (i = 0; i < co->emcy_n; i++) {
        if (co->emcy_active[i] != code) continue;
        for (j = i; j + 1u < co->emcy_n; j++) {
            co->emcy_active[j] = co->emcy_active[j + 1u];
            co->emcy_class[j] = co->emcy_class[j + 1u];
        }
        co->emcy_n--;
        update_register(co);
        if (co->emcy_n == 0u) send(co, 0x0000u, 0, 0);   /* error reset / no error */
        return;
    }
}

void co_emcy_clear_all(co_t *co)
{
    if (co->emcy_n == 0u) return;
    co->emcy_n = 0;
    update_register(co);
    send(co, 0x0000u, 0, 0);
}
