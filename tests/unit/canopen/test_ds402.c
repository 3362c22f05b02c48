/* CiA 402 on the drive: transitions 0-16, quick stop options, fault reaction
 * and fault reset (EMCY codes), CSP targets latched on SYNC, CSV. */
#include "co_test.h"

void setUp(void) { node_start(); g_vbus_adc = 2822; go_operational(); ticks(40); }
void tearDown(void) {}

#define SOD  0x0040
#define RTSO 0x0021
#define SO   0x0023
#define OE   0x0027
#define QSA  0x0007
#define FLT  0x0008

static void is(uint16_t want)
{
    uint16_t mask = (want == SOD || want == FLT) ? 0x4F : 0x6F;
    TEST_ASSERT_EQUAL_HEX16(want, statusword() & mask);
}

static int enabled(void) { sd_signals_t s; sd_drive_signals(sd_node_drive(N), &s); return s.enabled; }

static void test_transitions_0_to_10(void)
{
    is(SOD);                                         /* 0, 1 at start-up */
    TEST_ASSERT_EQUAL(DS402_SWITCH_ON_DISABLED, N->ds402.state);
    cw(0x0F); is(SOD);                               /* no direct enable */
    cw(0x06); is(RTSO);                              /* 2 */
    cw(0x07); is(SO);                                /* 3 */
    TEST_ASSERT_FALSE(enabled());
    cw(0x0F); is(OE);                                /* 4 */
    TEST_ASSERT_TRUE(enabled());
    TEST_ASSERT_BITS_HIGH(0x1210, statusword());     /* voltage enabled, remote, following */
    cw(0x07); is(SO);                                /* 5 */
    TEST_ASSERT_FALSE(enabled());
    cw(0x06); is(RTSO);                              /* 6 */
    cw(0x07); cw(0x0F); is(OE);
    cw(0x06); is(RTSO);                              /* 8 */
    TEST_ASSERT_FALSE(enabled());
    cw(0x00); is(SOD);                               /* 7 */
    cw(0x06); cw(0x0F); is(OE);                      /* 3 + 4 with one command */
    cw(0x00); is(SOD);                               /* 9 */
    TEST_ASSERT_FALSE(enabled());
    cw(0x06); cw(0x07); cw(0x02); is(SOD);           /* 10 by quick stop */
}

static void test_quick_stop_11_12_16(void)
{
    cw(0x06); cw(0x07); cw(0x0F);
    cw(0x0B); is(QSA);                               /* 11 (option 2) */
    TEST_ASSERT_TRUE(enabled());
    ticks(400);                                      /* standstill for 10 ms -> 12 */
    is(SOD);
    TEST_ASSERT_FALSE(enabled());
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x605A, 0, 6, 2));
    cw(0x06); cw(0x07); cw(0x0F);
    cw(0x0B); is(QSA);
    ticks(400); is(QSA);                             /* option 6 stays */
    cw(0x0F); is(OE);                                /* 16 */
    TEST_ASSERT_TRUE(enabled());
    cw(0x0B); cw(0x00); is(SOD);                     /* 12 by disable voltage */
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x605A, 0, 0, 2));
    cw(0x06); cw(0x07); cw(0x0F);
    cw(0x0B); is(SOD);                               /* option 0: coast at once */
    TEST_ASSERT_FALSE(enabled());
}

static void test_fault_13_14_15_with_emcy(void)
{
    sd_can_frame_t f;
    cw(0x06); cw(0x07); cw(0x0F); is(OE);
    drain();
    g_vbus_adc = 4000;                               /* 439 V: over-voltage */
    ticks(40);
    is(FLT);                                         /* 13, 14 */
    TEST_ASSERT_FALSE(enabled());
    expect_frame(0x80 + ID, &f);
    TEST_ASSERT_EQUAL_HEX16(0x3210, f.data[0] | f.data[1] << 8);
    TEST_ASSERT_BITS_HIGH(0x05, f.data[2]);          /* generic + voltage */
    TEST_ASSERT_BITS_HIGH(SD_FAULT_VBUS_OVER, le32(&f.data[3]));
    TEST_ASSERT_EQUAL_HEX16(0x3210, rd(0x603F, 0));
    TEST_ASSERT_EQUAL(1, rd(0x2006, 3));
    TEST_ASSERT_BITS_HIGH(SD_FAULT_VBUS_OVER, rd(0x2006, 2));
    cw(0x06); is(FLT);                               /* commands ignored in fault */
    cw(0x86); is(FLT);                               /* reset while the cause is there */
    g_vbus_adc = 2822;
    ticks(40);
    cw(0x86); is(FLT);                               /* no new edge */
    cw(0x06);
    drain();
    uint8_t reset[2] = {0x80, 0x00};
    send(0x200 + ID, 2, reset);                      /* by RPDO1, so the EMCY is not popped by an SDO helper */
    is(SOD);                                         /* 15 on the rising edge */
    for (int i = 0; i < 10; i++) sd_node_process(N, 1000);   /* the EMCY inhibit time (0x1015, 10 ms) */
    expect_frame(0x80 + ID, &f);
    TEST_ASSERT_EQUAL_HEX16(0x0000, f.data[0] | f.data[1] << 8);
    TEST_ASSERT_EQUAL(0, rd(0x1001, 0));
    cw(0x06); cw(0x07); cw(0x0F); is(OE);            /* and back to work */
}

static void test_csp_target_latched_on_sync_and_interpolated(void)
{
    sd_signals_t s;
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x60C2, 1, 2, 1));          /* 2 ms interpolation period */
    cw(0x06); cw(0x07); cw(0x0F); is(OE);
    uint8_t d[8] = {0xC8, 0x00, 0, 0, 0, 0, 0, 0};                   /* 200 um in 2 ms: 100 mm/s */
    send(0x300 + ID, 8, d);
    ticks(20);
    sd_drive_signals(sd_node_drive(N), &s);
    TEST_ASSERT_EQUAL(0, s.pos_ref_um);                               /* nothing before SYNC */
    sync_frame();
    ticks(20);                                                        /* half the period */
    sd_drive_signals(sd_node_drive(N), &s);
    TEST_ASSERT_INT_WITHIN(12, 100, s.pos_ref_um);                    /* linear interpolation */
    ticks(40);
    sd_drive_signals(sd_node_drive(N), &s);
    TEST_ASSERT_EQUAL(200, s.pos_ref_um);
    TEST_ASSERT_EQUAL(200, (int32_t)rd(0x6062, 0));
    /* a jump faster than the leg can go (20 mm in 2 ms) is rate-limited to the
     * drive's top speed, 255 mm/s with the default config (240 rad/s): 20 mm
     * take ~79 ms, 63 ms reach 200 um + 16.0 mm */
    d[0] = 0x20; d[1] = 0x4E;                                          /* 20000 um */
    send(0x300 + ID, 8, d);
    sync_frame();
    ticks(20 * 63);
    sd_drive_signals(sd_node_drive(N), &s);
    TEST_ASSERT_INT_WITHIN(600, 16200, s.pos_ref_um);
    /* beyond the software limit: the RPDO gets the SDO write's checks, so
     * it is refused whole (EMCY 0x8200), the target stays */
    sd_node_stats_t st;
    int32_t before = (int32_t)rd(0x607A, 0);
    d[0] = 0x40; d[1] = 0x0D; d[2] = 0x03;                            /* 200000 um */
    drain();
    send(0x300 + ID, 8, d);
    sync_frame();
    sd_can_frame_t f;
    expect_frame(0x80 + ID, &f);
    TEST_ASSERT_EQUAL_HEX16(0x8200, f.data[0] | f.data[1] << 8);
    TEST_ASSERT_EQUAL(8, f.data[7]);
    TEST_ASSERT_EQUAL_HEX32(0x06090031, le32(&f.data[3]));         /* the SDO abort code it would get */
    TEST_ASSERT_EQUAL_INT32(before, (int32_t)rd(0x607A, 0));
    sd_node_get_stats(N, &st);
    TEST_ASSERT_EQUAL_UINT32(1, st.rpdo_rejected);
    TEST_ASSERT_BITS_LOW(0x0800, statusword());
}

static void test_csv_mode(void)
{
    sd_signals_t s;
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x6060, 0, 9, 1));
    TEST_ASSERT_EQUAL(9, (int8_t)rd(0x6061, 0));
    cw(0x06); cw(0x07); cw(0x0F); is(OE);
    sd_drive_signals(sd_node_drive(N), &s);
    TEST_ASSERT_EQUAL(SD_MODE_VELOCITY, s.mode);
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x60FF, 0, 20000, 4));
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x6060, 0, 8, 1));            /* back to CSP, holds */
    sd_drive_signals(sd_node_drive(N), &s);
    TEST_ASSERT_EQUAL(SD_MODE_POSITION, s.mode);
}

static void test_profile_position(void)
{
    sd_signals_t s;
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x6060, 0, 1, 1));
    TEST_ASSERT_EQUAL(1, (int8_t)rd(0x6061, 0));
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x6081, 0, 10000, 4));        /* 10 mm/s */
    cw(0x06); cw(0x07); cw(0x0F); is(OE);
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x607A, 0, 2000, 4));
    cw(0x1F);                                                          /* new set-point */
    TEST_ASSERT_BITS_HIGH(0x1000, statusword());                       /* acknowledged */
    TEST_ASSERT_BITS_LOW(0x0400, statusword());
    cw(0x0F);
    TEST_ASSERT_BITS_LOW(0x1000, statusword());
    ticks(2000);                                                       /* 100 ms: half way */
    sd_drive_signals(sd_node_drive(N), &s);
    TEST_ASSERT_INT_WITHIN(60, 1000, s.pos_ref_um);
    ticks(2400);
    sd_drive_signals(sd_node_drive(N), &s);
    TEST_ASSERT_EQUAL(2000, s.pos_ref_um);
    TEST_ASSERT_BITS_LOW(0x0400, statusword());                        /* the encoder did not move */
    /* relative move of -500 from the last target */
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x607A, 0, (uint32_t)-500, 4));
    cw(0x5F);
    ticks(2000);
    sd_drive_signals(sd_node_drive(N), &s);
    TEST_ASSERT_EQUAL(1500, s.pos_ref_um);
    /* halt: ramps down and holds */
    cw(0x4F);
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x607A, 0, 20000, 4));
    cw(0x1F); ticks(100); cw(0x10F);
    sd_drive_signals(sd_node_drive(N), &s);
    TEST_ASSERT_TRUE(s.pos_ref_um < 20000);
    TEST_ASSERT_EQUAL_HEX32(0x1A1, rd(0x6502, 0));   /* PP, homing, CSP, CSV */
}

static void test_nmt_stop_while_enabled_quick_stops(void)
{
    cw(0x06); cw(0x07); cw(0x0F); is(OE);
    nmt(0x80, 0);
    is(QSA);
    ticks(400);
    is(SOD);
    TEST_ASSERT_EQUAL(5, rd(0x2006, 4));             /* last loss: NMT */
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_transitions_0_to_10);
    RUN_TEST(test_quick_stop_11_12_16);
    RUN_TEST(test_fault_13_14_15_with_emcy);
    RUN_TEST(test_csp_target_latched_on_sync_and_interpolated);
    RUN_TEST(test_csv_mode);
    RUN_TEST(test_profile_position);
    RUN_TEST(test_nmt_stop_while_enabled_quick_stops);
    return UNITY_END();
}
