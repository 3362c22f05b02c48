#include "core_test.h"
#include "encoder.h"

static void test_electrical_angle_pole_pairs(void)
{
    sd_enc_t e;
    sd_enc_init(&e, 16384, 5, 0);
    sd_enc_update(&e, 0);
    TEST_ASSERT_EQUAL_UINT16(0, e.theta_e);
    sd_enc_update(&e, 16384 / 5 / 4);                    /* ~ a quarter electrical turn */
    TEST_ASSERT_INT_WITHIN(30, 16384, e.theta_e);
    sd_enc_update(&e, 16384);                            /* one mechanical turn = 5 electrical */
    TEST_ASSERT_EQUAL_UINT16(0, e.theta_e);
    TEST_ASSERT_EQUAL_UINT32(0, e.mech_counts);
}

static void test_counter_wrap_and_negative(void)
{
    sd_enc_t e;
    sd_enc_init(&e, 16384, 5, 0);
    sd_enc_update(&e, 3);
    sd_enc_update(&e, (uint32_t)-5);                     /* moved backwards through 0 */
    TEST_ASSERT_EQUAL_INT32(-5, e.pos_counts);
    TEST_ASSERT_EQUAL_UINT32(16384 - 5, e.mech_counts);
    /* raw counter wrapping modulo 2^32 */
    sd_enc_init(&e, 16384, 5, 0);
    sd_enc_update(&e, 0xFFFFFFF0u);
    uint32_t m0 = e.mech_counts;
    sd_enc_update(&e, 0x00000010u);                      /* +32 counts across the wrap */
    TEST_ASSERT_EQUAL_UINT32((m0 + 32) % 16384, e.mech_counts);
}

static void test_offset_and_nonpow2_cpr(void)
{
    sd_enc_t e;
    sd_enc_init(&e, 10000, 4, 123);
    sd_enc_update(&e, 123);
    TEST_ASSERT_EQUAL_UINT16(0, e.theta_e);
    sd_enc_update(&e, 123 + 1250);                       /* 1/8 mech turn = half electrical */
    TEST_ASSERT_INT_WITHIN(2, 32768, e.theta_e);
    /* big jumps (many revolutions per sample) still wrap correctly */
    sd_enc_update(&e, 123 + 10000 * 1000 + 2500);
    TEST_ASSERT_EQUAL_UINT32(2500, e.mech_counts);
    sd_enc_update(&e, 123 - 10000 * 3000 + 7);
    TEST_ASSERT_EQUAL_UINT32(7, e.mech_counts);
}

static void test_tracks_consistently_with_modulo(void)
{
    sd_enc_t e;
    sd_enc_init(&e, 12000, 5, -77);
    int64_t raw = 0;
    uint32_t st = 99;
    for (int k = 0; k < 100000; k++) {
        st ^= st << 13; st ^= st >> 17; st ^= st << 5;
        raw += (int32_t)(st % 801) - 400;
        sd_enc_update(&e, (uint32_t)raw);
        int64_t m = ((raw + 77) % 12000 + 12000) % 12000;
        TEST_ASSERT_EQUAL_UINT32((uint32_t)m, e.mech_counts);
    }
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_electrical_angle_pole_pairs);
    RUN_TEST(test_counter_wrap_and_negative);
    RUN_TEST(test_offset_and_nonpow2_cpr);
    RUN_TEST(test_tracks_consistently_with_modulo);
    return UNITY_END();
}
