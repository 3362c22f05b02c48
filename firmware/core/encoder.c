#include "encoder.h"
#include "fixmath.h"

void sd_enc_init(sd_enc_t *e, uint32_t cpr, uint16_t pole_pairs, int32_t offset_counts)
{
    e->cpr = cpr ? cpr : 1;
    e->offset_counts = offset_counts;
    e->elec_per_count_q32 = ((uint64_t)pole_pairs << 32) / e->cpr;
    e->raw_prev = 0;
    e->mech_counts = 0;
    e->pos_counts = 0;
    e->theta_e = 0;
    e->valid = 0;
}

void sd_enc_update(sd_enc_t *e, uint32_t raw)
{
    if (!e->valid) {
        e->mech_counts = fm_wrap_u((int64_t)(int32_t)raw - e->offset_counts, e->cpr);
        e->valid = 1;
    } else {
        int32_t delta = (int32_t)(raw - e->raw_prev);        /* modulo 2^32 difference */
        int64_t m = (int64_t)e->mech_counts + delta;
        /* usual case: at most one revolution per tick, one compare */
        if (m >= 0 && m < (int64_t)e->cpr) e->mech_counts = (uint32_t)m;
        else if (m < 0 && m >= -(int64_t)e->cpr) e->mech_counts = (uint32_t)(m + e->cpr);
        else if (m >= (int64_t)e->cpr && m < 2 * (int64_t)e->cpr) e->mech_counts = (uint32_t)(m - e->cpr);
        else e->mech_counts = fm_wrap_u(m, e->cpr);
    }
    e->raw_prev = raw;
    e->pos_counts = (int32_t)raw;
    uint32_t th32 = (uint32_t)((uint64_t)e->mech_counts * e->elec_per_count_q32);
    e->theta_e = (uint16_t)(th32 >> 16);
}
