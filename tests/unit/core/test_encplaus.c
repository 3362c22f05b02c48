/* Encoder plausibility on the test plant (encplaus.h): a frozen counter and a
 * jumping one latch SD_FAULT_ENCODER within a few ms with the bridge and the
 * brake coil off in the same period; a held leg under load, fast reversals at
 * full current and the alignment with a working encoder never trip it; the
 * index rule counts turns. Each plant has current-sensor offsets, gain errors
 * and noise (plant_randomise). */
#include "core_test.h"
#include "drive.h"
#include "plant.h"
#include <stdio.h>

static sd_drive_t D;
static sd_drive_config_t C;
static plant_t P;
static sd_tick_out_t O;
static int frozen;                 /* the counter holds this value */
static uint32_t frozen_count;
static int32_t jump_counts;        /* added to the counter from now on */

static void tick(uint32_t n)
{
    sd_tick_in_t in;
    for (uint32_t k = 0; k < n; k++) {
        plant_sense(&P, &in);
        if (frozen) in.enc_count = frozen_count;
        in.enc_count += (uint32_t)jump_counts;
        sd_drive_tick(&D, &in, &O);
        plant_step(&P, &O, 50e-6);
    }
}

static void freeze(void)
{
    sd_tick_in_t in;
    plant_sense(&P, &in);
    frozen_count = in.enc_count;
    frozen = 1;
}

static void setup_leg(uint32_t seed, double load_n, double mass_kg, int absolute)
{
    frozen = 0;
    jump_counts = 0;
    plant_leg(&P, seed, 1.0, load_n, mass_kg, 0);
    sd_drive_default_config(&C);
    C.encoder_absolute = (uint8_t)absolute;
    if (absolute) C.elec_offset_counts = (int32_t)lround(plant_true_offset(&P));
    C.home_method = 37;
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_init(&D, &C));
    tick(20);
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_enable(&D, true));
    for (int k = 0; k < 60000 && D.seq != SD_SEQ_READY; k++) tick(1);
    TEST_ASSERT_EQUAL_UINT8(SD_SEQ_READY, D.seq);
    TEST_ASSERT_EQUAL_UINT32(0, sd_drive_faults(&D));
    tick(2000);
}

/* ticks until SD_FAULT_ENCODER (limit: n); checks bridge and coil go off in that period */
static uint32_t until_encoder_fault(uint32_t n)
{
    for (uint32_t k = 1; k <= n; k++) {
        tick(1);
        if (sd_drive_faults(&D) & SD_FAULT_ENCODER) {
            TEST_ASSERT_EQUAL_UINT8(0, O.pwm_enable);
            TEST_ASSERT_EQUAL_UINT8(0, O.brake_release);
            return k;
        }
    }
    return 0;
}

static void test_frozen_counter_while_moving_trips_within_ms(void)
{
    setup_leg(31, -400, 30, 1);
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_mode(&D, SD_MODE_VELOCITY));
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_velocity_um_s(&D, 100000));    /* 100 mm/s */
    tick(4000);
    TEST_ASSERT_EQUAL_UINT32(0, sd_drive_faults(&D));
    double x0 = plant_stroke_um(&P);
    freeze();
    uint32_t k = until_encoder_fault(2000);
    double dx = plant_stroke_um(&P) - x0;
    printf("frozen at 100 mm/s: encoder fault after %.2f ms, leg moved %.2f mm meanwhile\n", k / 20.0, dx / 1000);
    TEST_ASSERT_TRUE(k > 0 && k <= 100);                                     /* within 5 ms */
    TEST_ASSERT_EQUAL_UINT8(SD_CM_ENC_EMF, D.cm_err);
    TEST_ASSERT_TRUE(fabs(dx) < 1000);
    /* the reset clears it (nothing can show it persists with the stage off), and the
     * counter's history is gone with it (an incremental encoder also loses the
     * offset and the home: the index-drift rule's reset) */
    TEST_ASSERT_EQUAL_UINT32(0, sd_drive_fault_reset(&D));
    TEST_ASSERT_EQUAL_UINT8(0, D.idx_ref_valid);
}

static void test_frozen_counter_at_standstill_trips_once_the_rotor_moves(void)
{
    setup_leg(32, -400, 30, 1);
    freeze();
    tick(4000);                  /* held, the rotor does not move: the counter is right */
    TEST_ASSERT_EQUAL_UINT32(0, sd_drive_faults(&D));
    double x0 = plant_stroke_um(&P);
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_position_um(&D, (int32_t)x0 + 20000, 0, 200000));
    uint32_t k = until_encoder_fault(4000);
    double dx = plant_stroke_um(&P) - x0;
    printf("frozen at standstill, then a 20 mm move: fault after %.2f ms, leg moved %.2f mm\n", k / 20.0, dx / 1000);
    TEST_ASSERT_TRUE(k > 0);
    TEST_ASSERT_EQUAL_UINT8(SD_CM_ENC_EMF, D.cm_err);
    TEST_ASSERT_TRUE(fabs(dx) < 3000);
    tick(4000);                  /* off and braked: it stays */
    TEST_ASSERT_FLOAT_WITHIN(2000, x0 + dx, plant_stroke_um(&P));
}

static void test_jump_trips_at_once(void)
{
    setup_leg(33, -400, 30, 1);
    jump_counts = 1000;
    uint32_t k = until_encoder_fault(200);
    printf("a 1000-count jump: fault after %.2f ms\n", k / 20.0);
    TEST_ASSERT_TRUE(k > 0 && k <= 8);                                       /* the next speed tick */
    TEST_ASSERT_EQUAL_UINT8(SD_CM_ENC_JUMP, D.cm_err);
    /* a 40-count step is below the rule (the index rule catches the drift) */
    setup_leg(33, -400, 30, 1);
    jump_counts = 40;
    tick(2000);
    TEST_ASSERT_EQUAL_UINT32(0, sd_drive_faults(&D) & SD_FAULT_ENCODER);
}

static void test_no_false_trip_held_under_load_and_fast_reversals(void)
{
    /* 1 kN pulling down, 200 kg on the leg: near the torque clamp */
    setup_leg(34, -1000, 200, 1);
    tick(20000);
    TEST_ASSERT_EQUAL_UINT32(0, sd_drive_faults(&D));
    sd_signals_t s;
    sd_drive_signals(&D, &s);
    int32_t held = s.enc_emf_peak_mv, iq_held = s.iq_ma;
    /* reversals between +-150 mm/s (the position loop's clamp) in CSV, every 0.15 s */
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_mode(&D, SD_MODE_VELOCITY));
    int32_t iq_max = 0;
    uint32_t over_max = 0;
    for (int r = 0; r < 6; r++) {
        TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_velocity_um_s(&D, (r & 1) ? -150000 : 150000));
        for (int k = 0; k < 3000; k++) {
            tick(1);
            int32_t iq = D.foc.iq_ma < 0 ? -D.foc.iq_ma : D.foc.iq_ma;
            if (iq > iq_max) iq_max = iq;
            if (D.encp.over_us > over_max) over_max = D.encp.over_us;
        }
    }
    TEST_ASSERT_EQUAL_INT(SD_OK, sd_drive_set_velocity_um_s(&D, 0));
    tick(4000);
    sd_drive_signals(&D, &s);
    printf("held at %d mA: peak residual %.1f V; reversals +-150 mm/s (|iq| up to %d mA): peak %.1f V, "
           "above the window for at most %.1f ms (window %.0f V, %.1f ms)\n", (int)iq_held, held / 1000.0,
           (int)iq_max, s.enc_emf_peak_mv / 1000.0, over_max / 1000.0, C.enc_emf_window_mv / 1000.0,
           C.enc_emf_time_us / 1000.0);
    TEST_ASSERT_EQUAL_UINT32(0, sd_drive_faults(&D));
    TEST_ASSERT_TRUE(iq_max >= (int32_t)C.iq_max_ma * 8 / 10);               /* the reversals used the current */
    TEST_ASSERT_TRUE(held < (int32_t)C.enc_emf_window_mv / 2);
    /* the current loop's transients at a reversal: at most half the time allowed */
    TEST_ASSERT_TRUE(over_max <= C.enc_emf_time_us / 2);
}

static void test_alignment_with_a_working_encoder_does_not_trip(void)
{
    for (uint32_t seed = 40; seed < 44; seed++) {
        setup_leg(seed, -400, 30, 0);                     /* incremental: aligns at this enable */
        TEST_ASSERT_EQUAL_UINT8(1, D.aligned);
        tick(4000);
        TEST_ASSERT_EQUAL_UINT32(0, sd_drive_faults(&D));
    }
}

static void test_index_more_turns_than_pulses_is_a_fault(void)
{
    /* the index rule alone, on a drive that runs off the plant: captures one turn
     * apart per pulse pass, two turns for one pulse latch cm_error 13 */
    setup_leg(35, -400, 30, 1);
    sd_tick_in_t in;
    uint32_t cpr = C.encoder_cpr;
    plant_sense(&P, &in);
    uint32_t base = in.enc_count;
    uint16_t seq = in.enc_index_seq;
    uint32_t caps[3] = { base + 7, base + 7 + cpr, base + 7 + 3 * cpr };
    for (int c = 0; c < 3; c++) {
        for (int k = 0; k < 40; k++) {
            plant_sense(&P, &in);
            in.enc_index_seq = (uint16_t)(seq + 1 + c);
            in.enc_index_count = caps[c];
            sd_drive_tick(&D, &in, &O);
            plant_step(&P, &O, 50e-6);
        }
        if (c < 2) TEST_ASSERT_EQUAL_UINT32(0, sd_drive_faults(&D));
    }
    TEST_ASSERT_EQUAL_UINT32(SD_FAULT_ENCODER, sd_drive_faults(&D));
    TEST_ASSERT_EQUAL_UINT8(SD_CM_INDEX_TURNS, D.cm_err);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_frozen_counter_while_moving_trips_within_ms);
    RUN_TEST(test_frozen_counter_at_standstill_trips_once_the_rotor_moves);
    RUN_TEST(test_jump_trips_at_once);
    RUN_TEST(test_no_false_trip_held_under_load_and_fast_reversals);
    RUN_TEST(test_alignment_with_a_working_encoder_does_not_trip);
    RUN_TEST(test_index_more_turns_than_pulses_is_a_fault);
    return UNITY_END();
}
