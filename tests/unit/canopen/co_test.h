/* Frame-level helpers for the CANopen Unity tests: one node (real drive),
 * frames in through sd_node_rx + sd_node_process, frames out via sd_node_tx_pop. */
#ifndef CO_TEST_H
#define CO_TEST_H

#include <string.h>
#include "unity.h"
#include "node.h"

#define ID 5u

static sd_node_t g_node;
static sd_node_t *N = &g_node;

static inline void drain(void)
{
    sd_can_frame_t f;
    while (sd_node_tx_pop(N, &f)) {}
}

/* The CANopen tests run a drive without a brake, with the commutation known
 * and the power-up position as home (method 37): enabling is the current
 * calibration only; the commissioning steps have their own tests. */
static inline void node_start(void)
{
    sd_drive_config_t c;
    sd_drive_default_config(&c);
    c.brake_fitted = 0;
    c.encoder_absolute = 1;
    c.home_method = 37;
    /* no motor behind the constant ADC and encoder inputs: voltage with no current and a
     * still counter is what the encoder plausibility rules trip on (tests/unit/core/test_encplaus.c) */
    c.enc_emf_window_mv = 0;
    c.enc_jump_counts = 0;
    TEST_ASSERT_EQUAL(SD_OK, sd_node_init(N, ID, &c));
    drain();
}

static inline void send(uint32_t id, uint8_t dlc, const uint8_t *d)
{
    sd_can_frame_t f;
    memset(&f, 0, sizeof f);
    f.id = id;
    f.dlc = dlc;
    if (d) memcpy(f.data, d, dlc > 8 ? 8 : dlc);
    TEST_ASSERT_TRUE(sd_node_rx(N, &f));
    sd_node_process(N, 100);
}

static inline bool pop(sd_can_frame_t *f)
{
    return sd_node_tx_pop(N, f);
}

/* Pop frames until one with the id; fails the test when none. */
static inline void expect_frame(uint32_t id, sd_can_frame_t *out)
{
    sd_can_frame_t f;
    while (pop(&f)) if (f.id == id) { *out = f; return; }
    TEST_FAIL_MESSAGE("expected frame not sent");
}

static inline bool find_frame(uint32_t id, sd_can_frame_t *out)
{
    sd_can_frame_t f;
    while (pop(&f)) if (f.id == id) { if (out) *out = f; return true; }
    return false;
}

static inline void nmt(uint8_t cs, uint8_t node)
{
    uint8_t d[2] = {cs, node};
    send(0x000, 2, d);
}

static inline void sync_frame(void) { send(0x080, 0, 0); }

/* One SDO request, returns the response (fails when none). */
static inline sd_can_frame_t sdo(uint8_t d0, uint16_t idx, uint8_t sub, uint32_t v)
{
    uint8_t d[8] = {d0, (uint8_t)idx, (uint8_t)(idx >> 8), sub, (uint8_t)v, (uint8_t)(v >> 8),
                    (uint8_t)(v >> 16), (uint8_t)(v >> 24)};
    sd_can_frame_t r;
    drain();
    send(0x600 + ID, 8, d);
    expect_frame(0x580 + ID, &r);
    return r;
}

static inline sd_can_frame_t sdo_raw(const uint8_t d[8])
{
    sd_can_frame_t r;
    send(0x600 + ID, 8, d);
    expect_frame(0x580 + ID, &r);
    return r;
}

static inline uint32_t le32(const uint8_t *p) { return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24; }

/* Expedited write of len (1..4) bytes: 0 or the abort code. */
static inline uint32_t sdo_write(uint16_t idx, uint8_t sub, uint32_t v, uint8_t len)
{
    sd_can_frame_t r = sdo((uint8_t)(0x23 | ((4 - len) << 2)), idx, sub, v);
    if (r.data[0] == 0x80) return le32(&r.data[4]);
    TEST_ASSERT_EQUAL_HEX8(0x60, r.data[0]);
    return 0;
}

/* Expedited read: 0 or the abort code; value in *v. */
static inline uint32_t sdo_read(uint16_t idx, uint8_t sub, uint32_t *v)
{
    sd_can_frame_t r = sdo(0x40, idx, sub, 0);
    if (r.data[0] == 0x80) return le32(&r.data[4]);
    TEST_ASSERT_EQUAL_HEX8(0x43, r.data[0] & 0xF3);
    *v = le32(&r.data[4]);
    return 0;
}

static inline uint32_t rd(uint16_t idx, uint8_t sub)
{
    uint32_t v = 0;
    TEST_ASSERT_EQUAL_HEX32(0, sdo_read(idx, sub, &v));
    return v;
}

/* Tick the drive n current-loop periods with a healthy DC bus (310 V), no current,
 * the encoder where it is; then let the node see the time. */
static uint32_t g_enc;
static uint16_t g_vbus_adc = 2822;
static inline void ticks(uint32_t n)
{
    sd_tick_in_t in = {2048, 2048, 2822, 0, 0, 0, 0};
    sd_tick_out_t out;
    uint32_t i;
    in.adc_vbus = g_vbus_adc;
    in.enc_count = g_enc;
    for (i = 0; i < n; i++) {
        sd_drive_tick(sd_node_drive(N), &in, &out);
        if ((i % 20u) == 19u) sd_node_process(N, 1000);
    }
}

static inline uint16_t statusword(void) { return sd_node_statusword(N); }

static inline void go_operational(void) { nmt(0x01, ID); drain(); }

/* The drive's own enable sequence (current zeros) runs to its end before the
 * test looks, without node time passing (no timer of the node moves). */
static inline void settle(void)
{
    sd_tick_in_t in = {2048, 2048, 2822, 0, 0, 0, 0};
    sd_tick_out_t out;
    sd_signals_t s;
    uint32_t i;
    in.adc_vbus = g_vbus_adc;
    in.enc_count = g_enc;
    for (i = 0; i < 4000u; i++) {
        sd_drive_signals(sd_node_drive(N), &s);
        if (s.seq != SD_SEQ_CALIB && s.seq != SD_SEQ_HOLD && s.seq != SD_SEQ_RELEASE && s.seq != SD_SEQ_ENGAGE) break;
        sd_drive_tick(sd_node_drive(N), &in, &out);
    }
    sd_node_process(N, 0);
}

static inline void cw(uint16_t v)
{
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x6040, 0, v, 2));
    settle();
}

#endif
