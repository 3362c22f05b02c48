/* Synchronised stop of one drive (drive_stop.c): CSP and CSV, the configured
 * default time, set-points ignored until a mode change or re-enable. The
 * encoder stands still (no plant): what is checked is the reference. */
#include "core_test.h"
#include "drive.h"

static sd_drive_t D;

static void ticks(int n)
{
    sd_tick_in_t in = {2048, 2048, 2822, 0, 0, 0, 0};
    sd_tick_out_t out;
    for (int k = 0; k < n; k++) sd_drive_tick(&D, &in, &out);
}

static sd_signals_t sig(void)
{
    sd_signals_t s;
    sd_drive_signals(&D, &s);
    return s;
}

static void start(uint32_t stop_us)
{
    sd_drive_config_t c;
    sd_drive_default_config(&c);
    TEST_ASSERT_EQUAL_UINT32(100000, c.sync_stop_us);
    c.sync_stop_us = stop_us;
    c.encoder_absolute = 1;              /* commutation known, no brake, home here: */
    c.brake_fitted = 0;                  /* enable = calibration + hold */
    c.home_method = 37;
    c.enc_emf_window_mv = 0;             /* no motor behind the inputs: voltage, no current, */
    c.enc_jump_counts = 0;               /* a still counter (test_encplaus.c has the rules) */
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_init(&D, &c));
    ticks(20);
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_enable(&D, true));
    for (int k = 0; k < 2000 && D.seq != SD_SEQ_READY; k++) ticks(1);
    TEST_ASSERT_EQUAL_UINT8(SD_SEQ_READY, D.seq);
}

/* CSP stream at 10 mm/s, 5 ms set-points, 20 position ticks each */
static int32_t csp_stream(int n)
{
    int32_t t = 0;
    for (int k = 0; k < n; k++) {
        t += 50;
        TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_position_cyclic(&D, t, 10000, 5000));
        ticks(100);
    }
    return t;
}

static void test_csp_sync_stop_default_time(void)
{
    start(60000);
    int32_t t = csp_stream(6);
    TEST_ASSERT_EQUAL_INT32(t, sig().pos_ref_um);
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_position_cyclic(&D, t + 50, 10000, 5000));
    TEST_ASSERT_EQUAL_INT(SD_ERR_RANGE, sd_drive_set_position_cyclic(&D, 100001, 0, 5000));
    ticks(20);
    TEST_ASSERT_FALSE(sd_drive_stopping(&D));
    sd_drive_sync_stop(&D, 0);                           /* the configured 60 ms */
    TEST_ASSERT_TRUE(sd_drive_stopping(&D));
    TEST_ASSERT_FALSE(sd_drive_stop_done(&D));
    ticks(20 * 59);
    TEST_ASSERT_FALSE(sd_drive_stop_done(&D));
    ticks(20);
    TEST_ASSERT_TRUE(sd_drive_stop_done(&D));
    /* 10 um of the segment + 10 mm/s * 60 ms / 2 = 300 um */
    TEST_ASSERT_INT_WITHIN(12, t + 10 + 300, sig().pos_ref_um);
    int32_t held = sig().pos_ref_um;
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_position_um(&D, held + 2000, 0, 5000));   /* ignored */
    ticks(400);
    TEST_ASSERT_EQUAL_INT32(held, sig().pos_ref_um);
    TEST_ASSERT_TRUE(sd_drive_stopping(&D));
    /* sd_drive_set_mode (same mode) releases it */
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_mode(&D, SD_MODE_POSITION));
    TEST_ASSERT_FALSE(sd_drive_stopping(&D));
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_position_um(&D, held + 100, 0, 5000));
    ticks(200);
    TEST_ASSERT_EQUAL_INT32(held + 100, sig().pos_ref_um);
    TEST_ASSERT_EQUAL_UINT32(0, sig().faults);
}

static void test_csv_sync_stop_and_reenable(void)
{
    start(100000);
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_mode(&D, SD_MODE_VELOCITY));
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_velocity_um_s(&D, -20000));
    ticks(200);
    int32_t p0 = sig().pos_ref_um;                       /* = actual in CSV */
    sd_drive_sync_stop(&D, 50000);                       /* explicit time wins */
    ticks(20 * 25);
    sd_signals_t s = sig();
    TEST_ASSERT_FALSE(sd_drive_stop_done(&D));
    TEST_ASSERT_TRUE(s.pos_ref_um < p0);
    ticks(20 * 26);
    TEST_ASSERT_TRUE(sd_drive_stop_done(&D));
    /* -20 mm/s * 50 ms / 2 = -500 um from where the stop began */
    TEST_ASSERT_INT_WITHIN(25, p0 - 500, sig().pos_ref_um);
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_velocity_um_s(&D, 5000));   /* ignored */
    ticks(200);
    TEST_ASSERT_INT_WITHIN(25, p0 - 500, sig().pos_ref_um);
    /* re-enable: reference = actual, set-points taken again */
    sd_drive_enable(&D, false);
    TEST_ASSERT_FALSE(sd_drive_stopping(&D));
    ticks(20);
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_enable(&D, true));
    for (int k = 0; k < 2000 && D.seq != SD_SEQ_READY; k++) ticks(1);   /* the enable sequence again */
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_mode(&D, SD_MODE_POSITION));
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_position_um(&D, 300, 0, 5000));
    ticks(200);
    TEST_ASSERT_EQUAL_INT32(300, sig().pos_ref_um);
}

static void test_sync_stop_time_validated(void)
{
    sd_drive_config_t c;
    sd_drive_default_config(&c);
    c.sync_stop_us = 999;
    TEST_ASSERT_EQUAL_INT(SD_ERR_PARAM, sd_drive_init(&D, &c));
    c.sync_stop_us = 10000001;
    TEST_ASSERT_EQUAL_INT(SD_ERR_PARAM, sd_drive_init(&D, &c));
    c.sync_stop_us = 1000;
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_init(&D, &c));
    sd_drive_sync_stop(0, 0);                            /* NULL: nothing */
    TEST_ASSERT_FALSE(sd_drive_stopping(0));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_csp_sync_stop_default_time);
    RUN_TEST(test_csv_sync_stop_and_reenable);
    RUN_TEST(test_sync_stop_time_validated);
    return UNITY_END();
}
