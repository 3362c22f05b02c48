/* Supervision (issue 10, firmware side): ride-through and expiry of CSP
 * targets, the defaults once a master configures CSP, fault reset while the
 * cause persists, 0x6007 in every state, the controlled reset node, no SDO
 * abort while stopped, CAN controller errors, RPDO value checks, the EMCY
 * inhibit time, the EMCY consumer, the quick stop = synchronised stop, and
 * the drive lock around the node's calls into the drive. The encoder stands
 * still: what moves is the drive's reference. */
#include "co_test.h"

void setUp(void) { node_start(); g_vbus_adc = 2822; }
void tearDown(void) { sd_node_set_port(N, 0); }

static uint16_t code_of(const sd_can_frame_t *f) { return (uint16_t)(f->data[0] | f->data[1] << 8); }

static sd_signals_t sig(void)
{
    sd_signals_t s;
    sd_drive_signals(sd_node_drive(N), &s);
    return s;
}

static int32_t ref_um(void) { return sig().pos_ref_um; }
static int32_t ref_vel(void) { return sd_traj_vel_um_s(&sd_node_drive(N)->traj, 0); }
static uint8_t state(void) { return N->ds402.state; }

static void ms(int n) { ticks(20u * (uint32_t)n); }

static void enable(void)
{
    go_operational();
    ticks(40);
    cw(0x06); cw(0x07); cw(0x0F);
    TEST_ASSERT_EQUAL(DS402_OPERATION_ENABLED, state());
}

/* One CSP cycle of 5 ms: RPDO2 (target, velocity offset) and/or SYNC. */
static void cycle(int32_t target, int32_t ff, bool rpdo, bool sync)
{
    uint8_t d[8];
    co_put_le32(d, (uint32_t)target);
    co_put_le32(&d[4], (uint32_t)ff);
    if (rpdo) send(0x300 + ID, 8, d);
    if (sync) sync_frame();
    ms(5);
}

static void hb(void)
{
    uint8_t st = 5;
    send(0x77F, 1, &st);
}

/* Count EMCY frames of this node with the code (-1: any) while popping all. */
static int emcys(int code, sd_can_frame_t *last)
{
    sd_can_frame_t f;
    int n = 0;
    while (pop(&f)) {
        if (f.id != 0x80 + ID || (code >= 0 && code_of(&f) != (uint16_t)code)) continue;
        n++;
        if (last) *last = f;
    }
    return n;
}

static void test_stream_rides_through_a_lost_target_and_comes_to_rest(void)
{
    int32_t t = 0;
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x60C2, 1, 5, 1));        /* 5 ms interpolation */
    enable();
    for (int k = 0; k < 10; k++) { t += 100; cycle(t, 20000, true, true); }   /* 20 mm/s */
    TEST_ASSERT_EQUAL_INT32(t, ref_um());
    cycle(t + 100, 20000, false, true);                            /* the RPDO is lost */
    TEST_ASSERT_INT_WITHIN(2, t + 100, ref_um());                  /* went on along the line */
    TEST_ASSERT_EQUAL_INT32(20000, ref_vel());
    t += 200;
    cycle(t, 20000, true, false);                                  /* the SYNC is lost: not latched */
    TEST_ASSERT_INT_WITHIN(2, t, ref_um());
    for (int k = 0; k < 5; k++) { t += 100; cycle(t, 20000, true, true); }
    TEST_ASSERT_INT_WITHIN(2, t, ref_um());                        /* back on the stream */
    drain();
    /* the master goes silent with SYNC still running: 25 ms on, then a 100 ms ramp to rest */
    for (int k = 0; k < 5; k++) cycle(0, 0, false, true);
    TEST_ASSERT_INT_WITHIN(3, t + 500, ref_um());
    TEST_ASSERT_EQUAL_INT32(20000, ref_vel());
    for (int k = 0; k < 21; k++) cycle(0, 0, false, true);
    TEST_ASSERT_EQUAL_INT32(0, ref_vel());                         /* the velocity offset expired */
    int32_t rest = ref_um();
    TEST_ASSERT_INT_WITHIN(30, t + 500 + 1000, rest);              /* v T / 2 = 1 mm of ramp */
    for (int k = 0; k < 40; k++) cycle(0, 0, false, true);
    TEST_ASSERT_EQUAL_INT32(rest, ref_um());                       /* at rest, never running on */
    TEST_ASSERT_EQUAL(DS402_OPERATION_ENABLED, state());
    TEST_ASSERT_EQUAL(0, emcys(-1, 0));
    /* the same with SYNC gone too and no supervision at all: it comes to rest */
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x1006, 0, 0, 4));        /* explicitly off */
    for (int k = 0; k < 10; k++) { t = rest + 100 * (k + 1); cycle(t, 20000, true, true); }
    ms(400);
    TEST_ASSERT_EQUAL_INT32(0, ref_vel());
    rest = ref_um();
    ms(200);
    TEST_ASSERT_EQUAL_INT32(rest, ref_um());
    TEST_ASSERT_EQUAL(DS402_OPERATION_ENABLED, state());
}

/* A master that declares no cycle (0x60C2, 0x1006 unset): every target is a
 * single set-point. SYNCs without targets (a burst, a slow emulator) never
 * make the reference run on: it holds at the last target. */
static void test_no_extrapolation_without_a_declared_cycle(void)
{
    int32_t t = 0;
    enable();
    for (int k = 0; k < 10; k++) { t += 100; cycle(t, 20000, true, true); }
    for (int k = 0; k < 20; k++) cycle(0, 0, false, true);        /* SYNCs only */
    TEST_ASSERT_EQUAL_INT32(t, ref_um());
    TEST_ASSERT_EQUAL_INT32(0, ref_vel());
    /* a jump the top speed stretches is a single set-point even with a declared cycle */
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x60C2, 1, 5, 1));
    for (int k = 0; k < 3; k++) { t += 100; cycle(t, 20000, true, true); }
    t += 3000;                                                     /* 3 mm in 5 ms: 12 ms at 255 mm/s */
    cycle(t, 20000, true, true);
    ms(100);
    TEST_ASSERT_EQUAL_INT32(t, ref_um());                          /* there, and held */
    TEST_ASSERT_EQUAL_INT32(0, ref_vel());
}

/* Once 0x60C2 is set (the master configured CSP) and 0x1006 / 0x1016 were
 * never written, the drive watches SYNC and the master's heartbeat itself. */
static void test_no_defaults_without_csp_configured(void)
{
    enable();
    for (int k = 0; k < 5; k++) { hb(); ms(100); }
    for (int k = 0; k < 10; k++) cycle(0, 0, false, true);
    ms(2000);
    TEST_ASSERT_EQUAL(0, emcys(-1, 0));                            /* silence is nobody's business */
    TEST_ASSERT_EQUAL(DS402_OPERATION_ENABLED, state());
}

static void test_defaults_once_csp_is_configured(void)
{
    sd_can_frame_t f;
    enable();
    /* configured: heartbeat of 0x7F every 100 ms; lost after the default 500 ms */
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x60C2, 1, 5, 1));
    for (int k = 0; k < 3; k++) { hb(); ms(100); }
    ms(340);                                                       /* 440 ms since the last */
    TEST_ASSERT_EQUAL(0, emcys(-1, 0));
    ms(80);
    TEST_ASSERT_EQUAL(1, emcys(0x8130, &f));
    TEST_ASSERT_EQUAL(0x7F, le32(&f.data[3]));                      /* the node lost */
    TEST_ASSERT_EQUAL(DS402_SWITCH_ON_DISABLED, state());          /* stopped (from rest: at once) */
    TEST_ASSERT_FALSE(sig().enabled);
    hb();                                                          /* back: 0x0000 */
    ms(20);
    TEST_ASSERT_EQUAL(1, emcys(0x0000, 0));
    /* a slow master (300 ms, after a reset communication forgot the fast one):
     * 2.5 x its interval = 750 ms */
    nmt(0x82, ID);
    go_operational();
    cw(0x06); cw(0x07); cw(0x0F);
    drain();
    for (int k = 0; k < 3; k++) { hb(); ms(300); }
    ms(400);                                                       /* 700 ms */
    TEST_ASSERT_EQUAL(0, emcys(-1, 0));
    TEST_ASSERT_EQUAL(DS402_OPERATION_ENABLED, state());
    ms(100);
    TEST_ASSERT_EQUAL(1, emcys(0x8130, 0));
    /* the implicit SYNC supervision: 500 ms here, not 5.5 cycles */
    hb();
    ms(300);
    cw(0x06); cw(0x07); cw(0x0F);
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x1016, 1, 0, 4));        /* the master says: no heartbeat */
    drain();
    for (int k = 0; k < 10; k++) cycle(0, 0, false, true);
    ms(450);
    TEST_ASSERT_EQUAL(0, emcys(-1, 0));
    ms(100);
    TEST_ASSERT_EQUAL(1, emcys(0x8100, 0));
    /* 0x1006 written (0 = off) is the master's word: no SYNC supervision */
    ms(300);
    cw(0x06); cw(0x07); cw(0x0F);
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x1006, 0, 0, 4));
    for (int k = 0; k < 10; k++) cycle(0, 0, false, true);
    drain();
    ms(2000);
    TEST_ASSERT_EQUAL(0, emcys(-1, 0));
    TEST_ASSERT_EQUAL(DS402_OPERATION_ENABLED, state());
}

static void test_fault_reset_refused_while_the_heartbeat_is_missing(void)
{
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x6007, 0, 1, 2));        /* fault */
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x1016, 1, 0x007F0064, 4)); /* 0x7F, 100 ms */
    enable();
    hb();
    ms(103);
    TEST_ASSERT_EQUAL(DS402_FAULT_REACTION_ACTIVE, state());       /* stops first ... */
    ms(20);
    TEST_ASSERT_EQUAL(DS402_FAULT, state());                       /* ... then Fault, power off */
    TEST_ASSERT_FALSE(sig().enabled);
    TEST_ASSERT_EQUAL_HEX16(0x8130, rd(0x603F, 0));
    TEST_ASSERT_EQUAL(1, rd(0x2006, 4));
    cw(0x00); cw(0x80);
    TEST_ASSERT_EQUAL(DS402_FAULT, state());                       /* refused: still missing */
    hb();
    cw(0x00); cw(0x80);
    TEST_ASSERT_EQUAL(DS402_SWITCH_ON_DISABLED, state());
    TEST_ASSERT_EQUAL(0, rd(0x603F, 0));
    TEST_ASSERT_EQUAL(0, rd(0x1001, 0));
    /* re-armed: the next loss is a fault again */
    cw(0x06); cw(0x07); cw(0x0F);
    hb();
    ms(250);
    TEST_ASSERT_EQUAL(DS402_FAULT, state());
}

static void test_abort_connection_option_in_every_state(void)
{
    /* enabled by SDO in pre-operational, then NMT stop: the synchronised stop */
    ticks(40);
    cw(0x06); cw(0x07); cw(0x0F);
    TEST_ASSERT_EQUAL(DS402_OPERATION_ENABLED, state());
    nmt(0x02, ID);
    TEST_ASSERT_EQUAL(DS402_QUICK_STOP_ACTIVE, state());
    ms(20);
    TEST_ASSERT_EQUAL(DS402_SWITCH_ON_DISABLED, state());
    TEST_ASSERT_EQUAL(5, N->last_loss);
    /* 1 = fault in Switched On as well (power off: Fault at once) */
    nmt(0x80, ID);
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x6007, 0, 1, 2));
    cw(0x06); cw(0x07);
    TEST_ASSERT_EQUAL(DS402_SWITCHED_ON, state());
    nmt(0x02, ID);
    TEST_ASSERT_EQUAL(DS402_FAULT, state());
    nmt(0x80, ID);
    cw(0x00); cw(0x80);
    TEST_ASSERT_EQUAL(DS402_SWITCH_ON_DISABLED, state());
    /* 2 = disable voltage */
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x6007, 0, 2, 2));
    cw(0x06); cw(0x07); cw(0x0F);
    nmt(0x01, ID);
    nmt(0x80, ID);                                                 /* leaves operational */
    TEST_ASSERT_EQUAL(DS402_SWITCH_ON_DISABLED, state());
    TEST_ASSERT_FALSE(sig().enabled);
    /* 3 = quick stop on reset communication too */
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x6007, 0, 3, 2));
    cw(0x06); cw(0x07); cw(0x0F);
    nmt(0x82, ID);
    TEST_ASSERT_EQUAL(DS402_QUICK_STOP_ACTIVE, state());
    ms(20);
    TEST_ASSERT_EQUAL(DS402_SWITCH_ON_DISABLED, state());
    TEST_ASSERT_EQUAL(11, N->last_loss);
}

/* NMT reset node with the leg moving: the synchronised stop, power off, then
 * the reset (boot-up); frames meanwhile are not served. */
static void test_reset_node_stops_the_controlled_way(void)
{
    sd_can_frame_t f;
    int32_t t = 0;
    enable();
    for (int k = 0; k < 10; k++) { t += 100; cycle(t, 20000, true, true); }
    drain();
    nmt(0x81, ID);
    TEST_ASSERT_TRUE(sig().enabled);
    TEST_ASSERT_EQUAL(DS402_QUICK_STOP_ACTIVE, state());
    ms(50);
    TEST_ASSERT_INT_WITHIN(200, 10000, ref_vel());                 /* half way down the 100 ms ramp */
    uint8_t up[8] = {0x40, 0x00, 0x10, 0, 0, 0, 0, 0};
    send(0x600 + ID, 8, up);                                       /* not served while resetting */
    ms(52);
    TEST_ASSERT_EQUAL_INT32(0, ref_vel());
    TEST_ASSERT_INT_WITHIN(40, t + 1000, ref_um());                /* stopped 1 mm on, not coasted */
    TEST_ASSERT_TRUE(sig().enabled);                               /* standstill time still running */
    TEST_ASSERT_FALSE(find_frame(0x580 + ID, 0));
    TEST_ASSERT_FALSE(find_frame(0x700 + ID, 0));
    ms(20);
    TEST_ASSERT_TRUE(find_frame(0x700 + ID, &f));
    TEST_ASSERT_EQUAL(0, f.data[0]);                               /* boot-up */
    TEST_ASSERT_FALSE(sig().enabled);
    TEST_ASSERT_EQUAL(127, sd_node_nmt_state(N));
    TEST_ASSERT_EQUAL(0x00020192, rd(0x1000, 0));                   /* serving again */
    /* disabled: the reset is at once */
    drain();
    nmt(0x81, ID);
    TEST_ASSERT_TRUE(find_frame(0x700 + ID, 0));
}

static void test_no_sdo_abort_while_stopped(void)
{
    sd_can_frame_t r = sdo(0x40, 0x1008, 0, 0);                    /* segmented upload begins */
    TEST_ASSERT_EQUAL_HEX8(0x41, r.data[0]);
    nmt(0x02, ID);
    drain();
    for (int i = 0; i < 2000; i++) sd_node_process(N, 1000);       /* past the 1 s SDO timeout */
    TEST_ASSERT_FALSE(find_frame(0x580 + ID, 0));
    nmt(0x80, ID);
    TEST_ASSERT_EQUAL(0x00020192, rd(0x1000, 0));
}

static void test_bus_off_and_overruns_reach_canopen(void)
{
    sd_can_frame_t f;
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x1017, 0, 10, 2));       /* heartbeat 10 ms */
    enable();
    drain();
    sd_node_can_status(N, SD_CAN_BUS_OFF);
    TEST_ASSERT_EQUAL(DS402_QUICK_STOP_ACTIVE, state());           /* a communication loss (0x6007 = 3) */
    ms(100);
    TEST_ASSERT_EQUAL(DS402_SWITCH_ON_DISABLED, state());
    TEST_ASSERT_TRUE(pop(&f));                                     /* only the EMCY waits: no heartbeat */
    TEST_ASSERT_EQUAL_HEX32(0x80 + ID, f.id);
    TEST_ASSERT_EQUAL_HEX16(0x8140, code_of(&f));
    TEST_ASSERT_EQUAL_HEX8(0x11, f.data[2]);
    TEST_ASSERT_FALSE(pop(&f));
    TEST_ASSERT_EQUAL(1, N->co.ram.can_status_state);             /* 0x2016:1 (no SDO answer while bus-off) */
    sd_node_can_status(N, 0);                                      /* recovered */
    ms(12);
    TEST_ASSERT_EQUAL(1, emcys(0x0000, &f));
    TEST_ASSERT_EQUAL(0, f.data[2]);
    TEST_ASSERT_EQUAL(1, rd(0x2016, 2));
    ms(20);
    TEST_ASSERT_TRUE(find_frame(0x700 + ID, 0));                   /* heartbeats again */
    /* a receive overrun from the port: EMCY 0x8110, gone after 1 s without */
    sd_node_can_status(N, SD_CAN_RX_OVERRUN);
    TEST_ASSERT_EQUAL(1, emcys(0x8110, 0));
    TEST_ASSERT_EQUAL_HEX8(0x11, rd(0x1001, 0));
    ms(900);
    TEST_ASSERT_EQUAL(0, emcys(0x0000, 0));
    ms(150);
    TEST_ASSERT_EQUAL(1, emcys(0x0000, 0));
    /* the node's own receive ring overflowing is one too */
    sd_can_frame_t g = {0x123, 0, 0, {0}};
    for (int i = 0; i < (int)CO_RXQ_LEN + 8; i++) (void)sd_node_rx(N, &g);
    sd_node_process(N, 1000);
    TEST_ASSERT_EQUAL(1, emcys(0x8110, 0));
    sd_node_stats_t st;
    sd_node_get_stats(N, &st);
    TEST_ASSERT_EQUAL(2, st.can_overruns);
    TEST_ASSERT_EQUAL(1, st.can_bus_off);
    /* with 0x6007 = 1 the fault stays while bus-off does */
    ms(1100);
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x6007, 0, 1, 2));
    cw(0x06); cw(0x07); cw(0x0F);
    sd_node_can_status(N, SD_CAN_BUS_OFF);
    ms(20);
    TEST_ASSERT_EQUAL(DS402_FAULT, state());
    N->co.ram.controlword = 0x00; sd_node_update(N);                /* bus-off: no SDO, set it locally */
    N->co.ram.controlword = 0x80; sd_node_update(N);
    TEST_ASSERT_EQUAL(DS402_FAULT, state());
    sd_node_can_status(N, 0);
    cw(0x00); cw(0x80);
    TEST_ASSERT_EQUAL(DS402_SWITCH_ON_DISABLED, state());
}

static void test_rpdo_gets_the_sdo_value_checks(void)
{
    sd_can_frame_t f;
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x1403, 1, 0x500 + ID, 4));   /* RPDO4: 0x6060 */
    go_operational();
    uint8_t bad = 0x42, good = 9;
    send(0x500 + ID, 1, &bad);
    TEST_ASSERT_EQUAL(8, (int8_t)rd(0x6060, 0));                   /* not stored */
    TEST_ASSERT_EQUAL(8, (int8_t)rd(0x6061, 0));
    TEST_ASSERT_EQUAL_HEX32(0x06090030, sdo_write(0x6060, 0, 0x42, 1));   /* as by SDO */
    send(0x500 + ID, 1, &good);
    TEST_ASSERT_EQUAL(9, (int8_t)rd(0x6061, 0));
    sd_node_process(N, 20000);
    drain();
    send(0x500 + ID, 1, &bad);
    for (int i = 0; i < 10; i++) sd_node_process(N, 1000);        /* inhibit time */
    expect_frame(0x80 + ID, &f);
    TEST_ASSERT_EQUAL_HEX16(0x8200, code_of(&f));
    sd_node_stats_t st;
    sd_node_get_stats(N, &st);
    TEST_ASSERT_EQUAL(2, st.rpdo_rejected);
}

/* An error toggling with every frame (RPDO length): at most one EMCY per
 * inhibit time (10 ms), and the last frame tells the present state. */
static void test_emcy_inhibit_bounds_a_toggling_error(void)
{
    sd_can_frame_t f, last;
    uint8_t d[8] = {0};
    int n = 0, have = 0;
    go_operational();
    drain();
    for (int k = 0; k < 1000; k++) {                               /* 1 s, one RPDO per ms */
        send(0x300 + ID, (k & 1) ? 8 : 4, d);
        sd_node_process(N, 900);
        while (pop(&f)) if (f.id == 0x80 + ID) { n++; last = f; have = 1; }
    }
    for (int i = 0; i < 30; i++) {
        sd_node_process(N, 1000);
        while (pop(&f)) if (f.id == 0x80 + ID) { n++; last = f; have = 1; }
    }
    TEST_ASSERT_TRUE(have);
    TEST_ASSERT_TRUE(n >= 50 && n <= 102);
    TEST_ASSERT_EQUAL_HEX16(0x0000, code_of(&last));               /* it ended good */
    TEST_ASSERT_EQUAL(0, last.data[2]);
    TEST_ASSERT_EQUAL(0, rd(0x1001, 0));
    /* 0x1015 = 0: no inhibit, one frame per change */
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x1015, 0, 0, 2));
    drain();
    n = 0;
    for (int k = 0; k < 20; k++) {
        send(0x300 + ID, (k & 1) ? 8 : 4, d);
        while (pop(&f)) if (f.id == 0x80 + ID) n++;
    }
    TEST_ASSERT_EQUAL(20, n);
}

static void emcy_from(uint8_t node, uint16_t code, uint8_t dlc)
{
    uint8_t d[8] = {(uint8_t)code, (uint8_t)(code >> 8), 0x05, 0x10, 0, 0, 0, 0};
    send(0x80u + node, dlc, d);
}

static void test_emcy_consumer_stops_on_another_drives_fault(void)
{
    TEST_ASSERT_EQUAL_HEX32(0x80000085, rd(0x1028, ID));           /* its own: not consumed */
    TEST_ASSERT_EQUAL_HEX32(0x81, rd(0x1028, 1));
    enable();
    emcy_from(1, 0x8210, 8);                                       /* a warning: no */
    emcy_from(1, 0x0000, 8);                                       /* error reset: no */
    emcy_from(1, 0x3210, 7);                                       /* not an EMCY frame: no */
    emcy_from(7, 0x3210, 8);                                       /* not in 0x1028: no */
    TEST_ASSERT_EQUAL(DS402_OPERATION_ENABLED, state());
    emcy_from(2, 0x3210, 8);                                       /* drive 2 faulted */
    TEST_ASSERT_EQUAL(DS402_QUICK_STOP_ACTIVE, state());
    TEST_ASSERT_EQUAL(2, rd(0x2010, 4));
    TEST_ASSERT_EQUAL_HEX16(0x3210, rd(0x2010, 5));
    ms(20);
    TEST_ASSERT_EQUAL(DS402_SWITCH_ON_DISABLED, state());          /* braked, power off */
    TEST_ASSERT_FALSE(sig().enabled);
    TEST_ASSERT_EQUAL(0, rd(0x1001, 0));                           /* not this drive's error */
    TEST_ASSERT_EQUAL(6, rd(0x2006, 4));
    /* a heartbeat loss of drive 3 (it leaves Operation Enabled too) */
    cw(0x06); cw(0x07); cw(0x0F);
    emcy_from(3, 0x8130, 8);
    TEST_ASSERT_EQUAL(DS402_QUICK_STOP_ACTIVE, state());
    ms(20);
    /* an entry switched off is not consumed */
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x1028, 4, 0x80000084, 4));
    TEST_ASSERT_EQUAL_HEX32(0x06090030, sdo_write(0x1028, 4, 0x00000184, 4));   /* not an EMCY id */
    cw(0x06); cw(0x07); cw(0x0F);
    emcy_from(4, 0x2310, 8);
    TEST_ASSERT_EQUAL(DS402_OPERATION_ENABLED, state());
    sd_node_stats_t st;
    sd_node_get_stats(N, &st);
    TEST_ASSERT_EQUAL(4, st.emcy_consumed);
}

/* The controlword quick stop is the synchronised stop: 0x2010:1, linear. */
static void test_quick_stop_is_the_synchronised_stop(void)
{
    int32_t t = 0;
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x2010, 1, 50000, 4));    /* 50 ms */
    enable();
    for (int k = 0; k < 10; k++) { t += 100; cycle(t, 20000, true, true); }
    cw(0x0B);                                                      /* quick stop, option 2 */
    TEST_ASSERT_EQUAL(DS402_QUICK_STOP_ACTIVE, state());
    TEST_ASSERT_INT_WITHIN(10, 20000, ref_vel());                  /* from the slope, not slope + offset */
    ms(25);
    TEST_ASSERT_INT_WITHIN(450, 10000, ref_vel());
    ms(26);
    TEST_ASSERT_EQUAL_INT32(0, ref_vel());
    TEST_ASSERT_INT_WITHIN(40, t + 500, ref_um());                 /* 20 mm/s x 50 ms / 2 */
    cycle(t + 5000, 0, true, true);                                /* set-points ignored now */
    TEST_ASSERT_INT_WITHIN(40, t + 500, ref_um());
    ms(20);
    TEST_ASSERT_EQUAL(DS402_SWITCH_ON_DISABLED, state());
    TEST_ASSERT_EQUAL_HEX32(0x06090032, sdo_write(0x2010, 1, 999, 4));       /* below 1 ms */
}

/* The drive lock brackets every call into the drive, balanced, never around
 * a flash erase; SDO traffic that does not reach the drive takes no lock. */
static int g_depth, g_locks, g_max_depth, g_erase_locked;
static void p_lock(void *ctx) { (void)ctx; g_locks++; if (++g_depth > g_max_depth) g_max_depth = g_depth; }
static void p_unlock(void *ctx) { (void)ctx; g_depth--; }
static int32_t p_erase(void *ctx, uint32_t a, uint32_t l) { (void)ctx; (void)a; (void)l; g_erase_locked |= g_depth; return 0; }
static int32_t p_write(void *ctx, uint32_t a, const uint8_t *b, uint32_t l) { (void)ctx; (void)a; (void)b; (void)l; return 0; }

static void test_drive_lock_around_drive_calls_only(void)
{
    static sd_port_t port;
    port.drive_lock = p_lock;
    port.drive_unlock = p_unlock;
    port.nvm_erase = p_erase;
    port.nvm_write = p_write;
    g_depth = g_locks = g_max_depth = g_erase_locked = 0;
    sd_node_set_port(N, &port);
    sd_node_set_program_store(N, &port, 0, 4096);
    sd_node_process(N, 1000);
    int base = g_locks;                                            /* per process: refresh, update */
    TEST_ASSERT_EQUAL(2, base);
    uint8_t up[8] = {0x40, 0x41, 0x60, 0, 0, 0, 0, 0};
    sd_can_frame_t f = {0x600 + ID, 8, 0, {0}};
    memcpy(f.data, up, 8);
    for (int i = 0; i < 32; i++) TEST_ASSERT_TRUE(sd_node_rx(N, &f));
    g_locks = 0;
    sd_node_process(N, 1000);
    TEST_ASSERT_EQUAL(2, g_locks);                                 /* 32 uploads, no extra lock */
    drain();
    TEST_ASSERT_EQUAL_HEX32(0, sdo_write(0x1F51, 1, 3, 1));        /* erase: unlocked */
    TEST_ASSERT_EQUAL(0, g_erase_locked);
    enable();
    cycle(100, 0, true, true);
    TEST_ASSERT_EQUAL(0, g_depth);
    TEST_ASSERT_EQUAL(1, g_max_depth);                             /* nested calls lock once */
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_stream_rides_through_a_lost_target_and_comes_to_rest);
    RUN_TEST(test_no_extrapolation_without_a_declared_cycle);
    RUN_TEST(test_no_defaults_without_csp_configured);
    RUN_TEST(test_defaults_once_csp_is_configured);
    RUN_TEST(test_fault_reset_refused_while_the_heartbeat_is_missing);
    RUN_TEST(test_abort_connection_option_in_every_state);
    RUN_TEST(test_reset_node_stops_the_controlled_way);
    RUN_TEST(test_no_sdo_abort_while_stopped);
    RUN_TEST(test_bus_off_and_overruns_reach_canopen);
    RUN_TEST(test_rpdo_gets_the_sdo_value_checks);
    RUN_TEST(test_emcy_inhibit_bounds_a_toggling_error);
    RUN_TEST(test_emcy_consumer_stops_on_another_drives_fault);
    RUN_TEST(test_quick_stop_is_the_synchronised_stop);
    RUN_TEST(test_drive_lock_around_drive_calls_only);
    return UNITY_END();
}
