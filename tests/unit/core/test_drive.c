#include "core_test.h"
#include "drive.h"
#include <string.h>

static sd_drive_t D;
static sd_drive_config_t C;

static void tick(uint16_t ia, uint16_t ib, uint16_t vb, uint32_t enc, sd_tick_out_t *out)
{
    sd_tick_in_t in = { ia, ib, vb, enc, 0, 0, 0 };
    sd_drive_tick(&D, &in, out);
}

/* The loop tests: commutation known (absolute encoder), no brake, the
 * power-up position is home (method 37): enable = calibration + hold. */
static void fresh(void)
{
    sd_drive_default_config(&C);
    C.encoder_absolute = 1;
    C.brake_fitted = 0;
    C.home_method = 37;
    /* these tests set the encoder and the ADC by hand, with no motor behind them
     * (a frozen counter under voltage, a counter racing with no current): the
     * encoder plausibility rules would rightly trip first; test_encplaus.c has them */
    C.enc_emf_window_mv = 0;
    C.enc_jump_counts = 0;
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_init(&D, &C));
}

/* Enable and tick with constant inputs until the sequence is done. */
static void enable_ready(uint16_t ia, uint16_t ib, uint16_t vb, uint32_t enc)
{
    sd_tick_out_t o;
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_enable(&D, true));
    for (int k = 0; k < 2000 && D.seq != SD_SEQ_READY; k++) tick(ia, ib, vb, enc, &o);
    TEST_ASSERT_EQUAL_UINT8(SD_SEQ_READY, D.seq);
}

static void test_size_and_defaults(void)
{
    TEST_ASSERT_EQUAL_UINT(sizeof(struct sd_drive), sd_drive_size());
    fresh();
    TEST_ASSERT_EQUAL_UINT32(20000, C.current_loop_hz);
    TEST_ASSERT_EQUAL_UINT16(5, C.pole_pairs);
    TEST_ASSERT_EQUAL_INT32(-98000, C.stroke_min_um);
    TEST_ASSERT_EQUAL_INT32(98000, C.stroke_max_um);
    sd_drive_config_t def;
    sd_drive_default_config(&def);
    TEST_ASSERT_EQUAL_INT8(5, def.home_method);
    TEST_ASSERT_EQUAL_UINT8(1, def.brake_fitted);
    TEST_ASSERT_EQUAL_UINT8(0, def.encoder_absolute);
    TEST_ASSERT_EQUAL_INT16(2, def.fault_reaction);
    TEST_ASSERT_EQUAL_INT32(225 * 65536, C.pid_kp_q16);
    sd_drive_config_t got;
    sd_drive_get_config(&D, &got);
    TEST_ASSERT_EQUAL_MEMORY(&C, &got, sizeof C);
}

static void test_config_rejected(void)
{
    fresh();
    sd_drive_config_t b;
#define REJECT(stmt) do { b = C; stmt; TEST_ASSERT_EQUAL_INT(SD_ERR_PARAM, sd_drive_init(&D, &b)); } while (0)
    REJECT(b.current_loop_hz = 0);
    REJECT(b.speed_div = 0);
    REJECT(b.pos_div = 0);
    REJECT(b.pos_div = 60000);
    REJECT(b.pole_pairs = 0);
    REJECT(b.encoder_cpr = 3);
    REJECT(b.i_fullscale_ma = 0);
    REJECT(b.screw_lead_um = 0);
    REJECT(b.reduction_x1000 = 0);
    REJECT(b.stroke_min_um = b.stroke_max_um);
    REJECT(b.vbus_min_mv = b.vbus_max_mv + 1);
    REJECT(b.cur_kp_q16 = -1);
    REJECT(b.posctrl = 2);
    REJECT(b.bp_eta_q16 = 65537);
    REJECT(b.iq_max_ma = 0);
    /* limits that can never trip */
    REJECT(b.i_limit_ma = b.i_fullscale_ma);                      /* above what the ADC can read */
    REJECT(b.i_limit_ma = b.i_fullscale_ma * (2047 - b.i_offset_max_counts) / 2048 + 1);
    REJECT(b.vbus_max_mv = b.vbus_fullscale_mv);                   /* beyond 4095 counts */
    REJECT(b.vbus_min_mv = 0);                                     /* below one count */
    REJECT(b.home_method = 1);                                     /* not supported */
    REJECT(b.align_current_ma = b.i_limit_ma);
    REJECT(b.fault_reaction = 3);
    REJECT(b.index_tol_counts = (uint16_t)(b.encoder_cpr / 4));
    b = C; b.i_limit_ma = b.i_fullscale_ma * (2047 - b.i_offset_max_counts) / 2048 - 1;
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_init(&D, &b));
    TEST_ASSERT_EQUAL_INT(SD_ERR_PARAM, sd_drive_init(&D, NULL));
    TEST_ASSERT_EQUAL_INT(SD_ERR_PARAM, sd_drive_init(NULL, &C));
#undef REJECT
}

static void test_disabled_outputs_off_and_enable(void)
{
    fresh();
    sd_tick_out_t o;
    tick(2048, 2048, 2822, 0, &o);
    TEST_ASSERT_EQUAL_UINT8(0, o.pwm_enable);
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_enable(&D, true));
    tick(2048, 2048, 2822, 0, &o);
    TEST_ASSERT_EQUAL_UINT8(1, o.pwm_enable);
    TEST_ASSERT_EQUAL_UINT16(16384, o.duty_q15[0]);                 /* calibration: zero vector */
    TEST_ASSERT_EQUAL_UINT16(16384, o.duty_q15[2]);
    sd_drive_config_t b = C;
    b.spd_kp_q16 += 1;
    TEST_ASSERT_EQUAL_INT(SD_ERR_STATE, sd_drive_configure(&D, &b));   /* loop gains only while off */
    b = C;
    b.home_speed_slow_um_s = 2000;                                   /* homing: any time */
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_configure(&D, &b));
    sd_drive_enable(&D, false);
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_configure(&D, &C));
    sd_signals_t s;
    sd_drive_signals(&D, &s);
    TEST_ASSERT_EQUAL_UINT32(2, s.tick_count);
    TEST_ASSERT_EQUAL_UINT8(0, s.power_on);
    TEST_ASSERT_INT_WITHIN(200, 310000, s.vbus_mv);
}

static void test_enable_takes_actual_position(void)
{
    fresh();
    sd_tick_out_t o;
    for (int k = 0; k < 40; k++) tick(2048, 2048, 2822, 24576, &o);   /* 24576 counts = 10 mm */
    sd_drive_enable(&D, true);
    for (int k = 0; k < 40; k++) tick(2048, 2048, 2822, 24576, &o);
    sd_signals_t s;
    sd_drive_signals(&D, &s);
    TEST_ASSERT_INT_WITHIN(1, 10000, s.pos_act_um);
    TEST_ASSERT_EQUAL_INT32(s.pos_act_um, s.pos_ref_um);
    TEST_ASSERT_EQUAL_INT32(0, s.speed_ref_mrad_s);
}

static void test_setpoint_range(void)
{
    fresh();
    TEST_ASSERT_EQUAL_INT(SD_ERR_STATE, sd_drive_set_position_um(&D, 0, 0, 0));     /* not ready */
    TEST_ASSERT_EQUAL_INT(SD_ERR_STATE, sd_drive_set_velocity_um_s(&D, 0));
    enable_ready(2048, 2048, 2822, 0);
    TEST_ASSERT_EQUAL_INT(SD_ERR_RANGE, sd_drive_set_position_um(&D, 98001, 0, 0));
    TEST_ASSERT_EQUAL_INT(SD_ERR_RANGE, sd_drive_set_position_um(&D, -98001, 0, 0));
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_position_um(&D, 98000, 0, 0));
    TEST_ASSERT_EQUAL_INT(SD_ERR_PARAM, sd_drive_set_mode(&D, (sd_mode_t)7));
    TEST_ASSERT_EQUAL_INT(SD_ERR_PARAM, sd_drive_set_posctrl(&D, (sd_posctrl_t)7));
}

static void test_overcurrent_latches_and_resets(void)
{
    fresh();
    sd_tick_out_t o;
    tick(2048, 2048, 2822, 0, &o);
    sd_drive_enable(&D, true);
    tick(2048 + 1700, 2048, 2822, 0, &o);                /* 16.6 A > 15 A */
    TEST_ASSERT_EQUAL_UINT32(SD_FAULT_OVERCURRENT, sd_drive_faults(&D));
    TEST_ASSERT_EQUAL_UINT8(0, o.pwm_enable);
    TEST_ASSERT_EQUAL_INT(SD_ERR_STATE, sd_drive_enable(&D, true));
    TEST_ASSERT_EQUAL_UINT32(SD_FAULT_OVERCURRENT, sd_drive_fault_reset(&D));   /* cause still there */
    tick(2048, 2048, 2822, 0, &o);
    TEST_ASSERT_EQUAL_UINT32(0, sd_drive_fault_reset(&D));
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_enable(&D, true));
}

static void test_vbus_overspeed_stroke(void)
{
    fresh();
    sd_tick_out_t o;
    tick(2048, 2048, 2822, 0, &o);
    sd_drive_enable(&D, true);
    tick(2048, 2048, 1000, 0, &o);                       /* 110 V */
    TEST_ASSERT_EQUAL_UINT32(SD_FAULT_VBUS_UNDER, sd_drive_faults(&D));
    tick(2048, 2048, 2822, 0, &o);
    sd_drive_fault_reset(&D);
    sd_drive_enable(&D, true);
    /* encoder racing: 200 counts per tick = 383 rad/s */
    uint32_t enc = 0;
    for (int k = 0; k < 8; k++) { enc += 200; tick(2048, 2048, 2822, enc, &o); }
    TEST_ASSERT_TRUE(sd_drive_faults(&D) & SD_FAULT_OVERSPEED);
    /* the leg crosses +98 mm while enabled: stroke limit */
    fresh();
    C.following_window_um = 0;                            /* the encoder moves on its own here */
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_init(&D, &C));
    enable_ready(2048, 2048, 2822, 0);
    enc = 0;
    for (int k = 0; k < 15000 && !(sd_drive_faults(&D) & SD_FAULT_STROKE_LIMIT); k++) {
        enc += 20;                                        /* 8.1 um per tick, 153 rad/s */
        tick(2048, 2048, 2822, enc, &o);
    }
    TEST_ASSERT_TRUE(sd_drive_faults(&D) & SD_FAULT_STROKE_LIMIT);
    TEST_ASSERT_INT_WITHIN(200, 98000, D.pos_act_um);
}

/* Out-of-range recovery: a leg found beyond a soft limit enables, moves
 * back towards the range; further out is refused, and a leg that goes on
 * moving out (here: pushed) trips again. */
static void test_out_of_range_recovery(void)
{
    fresh();
    sd_tick_out_t o;
    uint32_t enc = 250000;                                /* 101.7 mm: beyond +98 */
    for (int k = 0; k < 40; k++) tick(2048, 2048, 2822, enc, &o);
    enable_ready(2048, 2048, 2822, enc);
    sd_signals_t s;
    sd_drive_signals(&D, &s);
    TEST_ASSERT_EQUAL_UINT32(0, s.faults);
    TEST_ASSERT_EQUAL_INT8(1, s.out_of_range);
    TEST_ASSERT_EQUAL_INT(SD_ERR_RANGE, sd_drive_set_position_um(&D, 102000, 0, 0));   /* further out */
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_position_um(&D, 101000, 0, 100000));     /* back, still out */
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_position_um(&D, 90000, 0, 1000000));     /* into the range */
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_mode(&D, SD_MODE_VELOCITY));
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_velocity_um_s(&D, 5000));                /* outwards: held at 0 */
    for (int k = 0; k < 200; k++) tick(2048, 2048, 2822, enc, &o);
    TEST_ASSERT_EQUAL_INT32(0, D.speed_ref_mrad_s);
    /* pushed further out by more than 1 mm: stroke limit again */
    for (int k = 0; k < 2000 && !sd_drive_faults(&D); k++) { enc += 5; tick(2048, 2048, 2822, enc, &o); }
    TEST_ASSERT_TRUE(sd_drive_faults(&D) & SD_FAULT_STROKE_LIMIT);
    /* the reset clears it although the leg is still out: recovery again */
    for (int k = 0; k < 10000 && D.seq != SD_SEQ_OFF; k++) tick(2048, 2048, 2822, enc, &o);
    TEST_ASSERT_EQUAL_UINT8(SD_SEQ_OFF, D.seq);
    TEST_ASSERT_EQUAL_UINT32(0, sd_drive_fault_reset(&D));
    enable_ready(2048, 2048, 2822, enc);
    TEST_ASSERT_EQUAL_INT8(1, D.oor);
}

static void test_following_error(void)
{
    fresh();
    sd_tick_out_t o;
    tick(2048, 2048, 2822, 0, &o);
    enable_ready(2048, 2048, 2822, 0);
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_position_um(&D, 50000, 0, 0));           /* motor never moves (encoder frozen) */
    for (int k = 0; k < 20 * 99; k++) tick(2048, 2048, 2822, 0, &o);
    TEST_ASSERT_EQUAL_UINT32(0, sd_drive_faults(&D) & SD_FAULT_FOLLOWING);
    for (int k = 0; k < 20 * 3; k++) tick(2048, 2048, 2822, 0, &o);
    TEST_ASSERT_TRUE(sd_drive_faults(&D) & SD_FAULT_FOLLOWING);
    TEST_ASSERT_EQUAL_UINT32(0, sd_drive_fault_reset(&D) & SD_FAULT_FOLLOWING);
}

/* simple motor (float, test-side) for a closed-loop sanity check of the whole drive */
typedef struct { double id, iq, w, th; } motor_t;

static void motor_step(motor_t *m, const uint16_t d[3], int en, double dt)
{
    const double R = 1.82, L = 8.75e-3, psi = 0.1827, J = 2.1e-4, B = 0.0076, p = 5, vb = 310;
    for (int s = 0; s < 2; s++) {
        double h = dt / 2, the = p * m->th, we = p * m->w;
        if (en) {
            double va = d[0] / 32768.0 * vb, vbb = d[1] / 32768.0 * vb, vc = d[2] / 32768.0 * vb;
            double al = (2 * va - vbb - vc) / 3, be = (vbb - vc) / sqrt(3.0);
            double vd = al * cos(the) + be * sin(the), vq = -al * sin(the) + be * cos(the);
            m->id += (vd - R * m->id + we * L * m->iq) / L * h;
            m->iq += (vq - R * m->iq - we * L * m->id - we * psi) / L * h;
        } else {
            m->id = m->iq = 0;
        }
        m->w += (1.5 * p * psi * m->iq - B * m->w) / J * h;
        m->th += m->w * h;
    }
}

static void sense(const motor_t *m, sd_tick_in_t *in)
{
    double the = 5 * m->th;
    double al = m->id * cos(the) - m->iq * sin(the), be = m->id * sin(the) + m->iq * cos(the);
    double ia = al, ib = -0.5 * al + sqrt(3.0) / 2 * be;
    in->adc_ia = (uint16_t)lround(2048 + ia * 2048 / 20.0);
    in->adc_ib = (uint16_t)lround(2048 + ib * 2048 / 20.0);
    in->adc_vbus = 2822;
    in->enc_count = (uint32_t)(int32_t)floor(m->th * 16384 / (2 * PI_D));
}

static void run_closed(motor_t *m, int n, sd_tick_out_t *o)
{
    sd_tick_in_t in = { 0, 0, 0, 0, 0, 0, 0 };
    for (int k = 0; k < n; k++) {
        sense(m, &in);
        sd_drive_tick(&D, &in, o);
        motor_step(m, o->duty_q15, o->pwm_enable, 50e-6);
    }
}

static void enable_closed(motor_t *m, sd_tick_out_t *o)
{
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_enable(&D, true));
    for (int k = 0; k < 2000 && D.seq != SD_SEQ_READY; k++) run_closed(m, 1, o);
    TEST_ASSERT_EQUAL_UINT8(SD_SEQ_READY, D.seq);
}

static void test_closed_loop_step_pid_and_bppid(void)
{
    for (int ctrl = 0; ctrl < 2; ctrl++) {
        fresh();
        motor_t m = { 0, 0, 0, 0 };
        sd_tick_out_t o;
        run_closed(&m, 10, &o);
        sd_drive_set_posctrl(&D, (sd_posctrl_t)ctrl);
        enable_closed(&m, &o);
        TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_position_um(&D, 10000, 0, 200000));   /* 10 mm in 0.2 s */
        run_closed(&m, 20000, &o);                       /* 1 s */
        sd_signals_t s;
        sd_drive_signals(&D, &s);
        TEST_ASSERT_EQUAL_UINT32(0, s.faults);
        TEST_ASSERT_INT_WITHIN(20, 10000, s.pos_act_um);
        TEST_ASSERT_INT_WITHIN(300, 0, s.iq_ma);
        TEST_ASSERT_EQUAL_UINT8(ctrl, s.posctrl);
    }
}

static void test_quick_stop_and_velocity_mode(void)
{
    fresh();
    motor_t m = { 0, 0, 0, 0 };
    sd_tick_out_t o;
    run_closed(&m, 10, &o);
    enable_closed(&m, &o);
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_mode(&D, SD_MODE_VELOCITY));
    sd_drive_set_velocity_um_s(&D, 20000);               /* 20 mm/s */
    run_closed(&m, 10000, &o);
    sd_signals_t s;
    sd_drive_signals(&D, &s);
    /* 20 mm/s = 18.85 rad/s (the 5 kHz estimate is 1 count ~ 2 mm/s coarse: the motor's own speed) */
    TEST_ASSERT_FLOAT_WITHIN(0.5, 18.85, m.w);
    TEST_ASSERT_INT_WITHIN(2500, 20000, s.vel_act_um_s);
    sd_drive_quick_stop(&D, 200000);                     /* 0.2 m/s^2 -> 0.1 s */
    run_closed(&m, 6000, &o);
    sd_drive_signals(&D, &s);
    TEST_ASSERT_INT_WITHIN(1000, 0, s.vel_act_um_s);
    TEST_ASSERT_EQUAL_UINT32(0, s.faults);
    /* back to CSP: bumpless, reference = actual */
    sd_drive_set_mode(&D, SD_MODE_POSITION);
    run_closed(&m, 40, &o);
    sd_drive_signals(&D, &s);
    TEST_ASSERT_INT_WITHIN(50, s.pos_act_um, s.pos_ref_um);
}

static void test_posctrl_switch_bumpless_and_weights(void)
{
    fresh();
    motor_t m = { 0, 0, 0, 0 };
    sd_tick_out_t o;
    run_closed(&m, 10, &o);
    enable_closed(&m, &o);
    sd_drive_set_position_um(&D, 20000, 0, 2000000);
    run_closed(&m, 4000, &o);
    sd_signals_t a, b;
    sd_drive_signals(&D, &a);
    sd_drive_set_posctrl(&D, SD_POSCTRL_BPPID);
    run_closed(&m, 20, &o);
    sd_drive_signals(&D, &b);
    TEST_ASSERT_INT_WITHIN(3000, a.speed_ref_mrad_s, b.speed_ref_mrad_s);
    int32_t w[35];
    TEST_ASSERT_EQUAL_UINT32(35, sd_drive_bp_weights(&D, w, 35));
    TEST_ASSERT_EQUAL_UINT32(10, sd_drive_bp_weights(&D, w, 10));
    sd_drive_set_bp_learning(&D, false);
    TEST_ASSERT_EQUAL_UINT8(0, D.bp.learn);
}

static void test_garbage_inputs_never_crash(void)
{
    fresh();
    sd_tick_out_t o;
    uint32_t st = 42;
    sd_drive_enable(&D, true);
    for (int k = 0; k < 200000; k++) {
        st ^= st << 13; st ^= st >> 17; st ^= st << 5;
        tick((uint16_t)(st & 0xFFFF), (uint16_t)(st >> 16), (uint16_t)(st * 7u), st * 2654435761u, &o);
        for (int j = 0; j < 3; j++) TEST_ASSERT_TRUE(o.duty_q15[j] <= 32768);
        if (k % 1000 == 0) { sd_drive_fault_reset(&D); sd_drive_enable(&D, true); }
    }
}

/* Split tick (sd_drive_tick_fast + sd_drive_slow_step right after it) against
 * sd_drive_tick on the same inputs, closed loop (the motor driven by the split
 * drive's PWM), PID and BP-PID. The equality that holds:
 * - every slow-loop quantity (position/speed references and actuals, iq
 *   reference, gains, BP weights, faults) is bit-identical after each tick,
 *   because the slow step runs on the encoder snapshot of the tick it fell due;
 * - the split's PWM equals a FOC stepped with sd_drive_tick's measurements and
 *   the iq reference sd_drive_tick had one tick earlier (FOC runs before the
 *   slow step in the split). vbus is constant here, so the once-per-speed-period
 *   1/vbus of the fast path equals sd_drive_tick's every-tick one;
 * - due carries SD_SLOW_SPEED every speed_div and SD_SLOW_POSITION every
 *   pos_div ticks. And the split still tracks the 10 mm step. */
static sd_drive_t DS;

static void test_split_tick_equals_tick_with_one_tick_delay(void)
{
    for (int ctrl = 0; ctrl < 2; ctrl++) {
        fresh();
        TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_init(&DS, &C));
        motor_t m = { 0, 0, 0, 0 };
        sd_tick_in_t in = { 0, 0, 0, 0, 0, 0, 0 };
        sd_tick_out_t oa, ob;
        sd_foc_t ref;
        uint32_t n_speed = 0, n_pos = 0;
        int moved = 0;
        for (int k = 0; k < 4000 + 700; k++) {
            if (k == 10) {
                TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_posctrl(&D, (sd_posctrl_t)ctrl));
                TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_posctrl(&DS, (sd_posctrl_t)ctrl));
                TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_enable(&D, true));
                TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_enable(&DS, true));
            }
            if (!moved && D.seq == SD_SEQ_READY) {
                TEST_ASSERT_EQUAL_UINT8(SD_SEQ_READY, DS.seq);
                TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_position_um(&D, 10000, 0, 100000));
                TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_position_um(&DS, 10000, 0, 100000));
                moved = 1;
            }
            if (DS.out_mode != SD_OUT_FOC) ref = DS.foc;
            sense(&m, &in);
            int32_t iq_prev = D.iq_ref_ma;
            sd_drive_tick(&D, &in, &ob);
            uint32_t due = sd_drive_tick_fast(&DS, &in, &oa);
            uint32_t want = ((k + 1) % C.pos_div == 0 ? SD_SLOW_POSITION : 0u) |
                            ((k + 1) % C.speed_div == 0 ? SD_SLOW_SPEED : 0u);
            TEST_ASSERT_EQUAL_UINT32(want, due);
            n_speed += (due & SD_SLOW_SPEED) != 0;
            n_pos += (due & SD_SLOW_POSITION) != 0;
            TEST_ASSERT_EQUAL_UINT8(ob.pwm_enable, oa.pwm_enable);
            if (D.out_mode == SD_OUT_FOC && DS.out_mode == SD_OUT_FOC) {
                sd_foc_step(&ref, D.ia_ma, D.ib_ma, D.enc.theta_e, D.vbus_mv, D.inv_vbus_q40, 0, iq_prev);
                TEST_ASSERT_EQUAL_UINT16_ARRAY(ref.duty_q15, oa.duty_q15, 3);
            } else {
                TEST_ASSERT_EQUAL_UINT16_ARRAY(ob.duty_q15, oa.duty_q15, 3);
            }
            sd_drive_slow_step(&DS, due);
            sd_signals_t a, b;
            sd_drive_signals(&D, &b);
            sd_drive_signals(&DS, &a);
            TEST_ASSERT_EQUAL_INT32(b.pos_ref_um, a.pos_ref_um);
            TEST_ASSERT_EQUAL_INT32(b.pos_act_um, a.pos_act_um);
            TEST_ASSERT_EQUAL_INT32(b.speed_ref_mrad_s, a.speed_ref_mrad_s);
            TEST_ASSERT_EQUAL_INT32(b.speed_act_mrad_s, a.speed_act_mrad_s);
            TEST_ASSERT_EQUAL_INT32(b.iq_ref_ma, a.iq_ref_ma);
            TEST_ASSERT_EQUAL_INT32(b.kp_q16, a.kp_q16);
            TEST_ASSERT_EQUAL_INT32(b.ki_q16, a.ki_q16);
            TEST_ASSERT_EQUAL_INT32(b.kd_q16, a.kd_q16);
            TEST_ASSERT_EQUAL_UINT32(b.faults, a.faults);
            TEST_ASSERT_EQUAL_UINT32(b.tick_count, a.tick_count);
            motor_step(&m, oa.duty_q15, oa.pwm_enable, 50e-6);
        }
        TEST_ASSERT_EQUAL_UINT32(4700 / C.speed_div, n_speed);
        TEST_ASSERT_EQUAL_UINT32(4700 / C.pos_div, n_pos);
        TEST_ASSERT_TRUE(moved);
        int32_t wa[35], wb[35];
        sd_drive_bp_weights(&D, wb, 35);
        sd_drive_bp_weights(&DS, wa, 35);
        TEST_ASSERT_EQUAL_INT32_ARRAY(wb, wa, 35);
        sd_signals_t a;
        sd_drive_signals(&DS, &a);
        TEST_ASSERT_EQUAL_UINT32(0, a.faults);
        TEST_ASSERT_EQUAL_UINT8(1, a.enabled);
        TEST_ASSERT_INT_WITHIN(50, 10000, a.pos_act_um);     /* 0.1 s after the 0.1 s ramp */
    }
}

/* A fault the slow step finds is visible at once and stops the bridge on the
 * next fast tick (the slow step keeps it apart from the fast path's faults). */
static void test_split_slow_fault_latches(void)
{
    fresh();
    C.fault_reaction = 0;                                 /* brake and power off at once */
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_init(&D, &C));
    sd_tick_in_t in = { 2048, 2048, 2822, 0, 0, 0, 0 };
    sd_tick_out_t o;
    for (int k = 0; k < 40; k++) sd_drive_slow_step(&D, sd_drive_tick_fast(&D, &in, &o));
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_enable(&D, true));
    for (int k = 0; k < 2000 && D.seq != SD_SEQ_READY; k++) sd_drive_slow_step(&D, sd_drive_tick_fast(&D, &in, &o));
    in.enc_count = 250000;                                /* jumps to 101.7 mm: beyond the stroke limit */
    uint32_t due = 0;
    while (!(due & SD_SLOW_POSITION)) {
        due = sd_drive_tick_fast(&D, &in, &o);
        TEST_ASSERT_EQUAL_UINT8(1, o.pwm_enable);
    }
    sd_drive_slow_step(&D, due);
    TEST_ASSERT_TRUE(sd_drive_faults(&D) & SD_FAULT_STROKE_LIMIT);
    TEST_ASSERT_EQUAL_INT(SD_ERR_STATE, sd_drive_enable(&D, true));
    (void)sd_drive_tick_fast(&D, &in, &o);
    TEST_ASSERT_EQUAL_UINT8(0, o.pwm_enable);
    TEST_ASSERT_TRUE(D.faults & SD_FAULT_STROKE_LIMIT);   /* merged into the drive's own word */
    TEST_ASSERT_EQUAL_UINT32(0, D.faults_slow);
    /* the reset clears the stroke limit (recovery from outside the range) */
    TEST_ASSERT_EQUAL_UINT32(0, sd_drive_fault_reset(&D) & SD_FAULT_STROKE_LIMIT);
}

/* The split's 1/vbus: set at enable from the last measured bus, on the first
 * enabled tick if enabled before any tick, then once per speed period. */
static void test_split_inv_vbus(void)
{
    fresh();
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_init(&DS, &C));
    sd_tick_in_t in = { 2048, 2048, 2822, 0, 0, 0, 0 };
    sd_tick_out_t o;
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_enable(&DS, true));   /* before any tick */
    TEST_ASSERT_EQUAL_UINT32(0, DS.inv_vbus_q40);
    sd_drive_slow_step(&DS, sd_drive_tick_fast(&DS, &in, &o));
    sd_drive_tick(&D, &in, &o);
    TEST_ASSERT_EQUAL_UINT32(D.inv_vbus_q40, DS.inv_vbus_q40);
    uint32_t at310 = DS.inv_vbus_q40;
    in.adc_vbus = 3000;                                           /* 330 V */
    uint32_t due = sd_drive_tick_fast(&DS, &in, &o);
    TEST_ASSERT_EQUAL_UINT32(0, due);
    TEST_ASSERT_EQUAL_UINT32(at310, DS.inv_vbus_q40);            /* held until the speed tick */
    while (!((due = sd_drive_tick_fast(&DS, &in, &o)) & SD_SLOW_SPEED)) sd_drive_slow_step(&DS, due);
    sd_drive_tick(&D, &in, &o);
    TEST_ASSERT_EQUAL_UINT32(D.inv_vbus_q40, DS.inv_vbus_q40);
    /* off -> on between ticks: from the last measured bus at once */
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_enable(&DS, false));
    in.adc_vbus = 2600;
    sd_drive_slow_step(&DS, sd_drive_tick_fast(&DS, &in, &o));
    sd_drive_tick(&D, &in, &o);
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_enable(&DS, true));
    TEST_ASSERT_EQUAL_UINT32(D.inv_vbus_q40, DS.inv_vbus_q40);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_size_and_defaults);
    RUN_TEST(test_config_rejected);
    RUN_TEST(test_disabled_outputs_off_and_enable);
    RUN_TEST(test_enable_takes_actual_position);
    RUN_TEST(test_setpoint_range);
    RUN_TEST(test_overcurrent_latches_and_resets);
    RUN_TEST(test_vbus_overspeed_stroke);
    RUN_TEST(test_out_of_range_recovery);
    RUN_TEST(test_following_error);
    RUN_TEST(test_closed_loop_step_pid_and_bppid);
    RUN_TEST(test_quick_stop_and_velocity_mode);
    RUN_TEST(test_posctrl_switch_bumpless_and_weights);
    RUN_TEST(test_garbage_inputs_never_crash);
    RUN_TEST(test_split_tick_equals_tick_with_one_tick_delay);
    RUN_TEST(test_split_slow_fault_latches);
    RUN_TEST(test_split_inv_vbus);
    return UNITY_END();
}
