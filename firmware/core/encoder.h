/* Encoder tracking: the raw counter (wrapping modulo 2^32, 0 = mid-stroke at
 * power-up) gives the unwrapped motor position in counts, the mechanical
 * angle within a revolution and the electrical angle (pole pairs x mechanical,
 * shifted by the d-axis offset). Division-free per tick. */
#ifndef SD_ENCODER_H
#define SD_ENCODER_H

#include <stdint.h>

typedef struct sd_enc {
    uint32_t cpr;               /* counts per motor revolution */
    int32_t  offset_counts;     /* count at electrical angle 0 */
    uint64_t elec_per_count_q32;/* pole_pairs * 2^32 / cpr (turns of electrical angle per count, Q32) */
    uint32_t raw_prev;
    uint32_t mech_counts;       /* (raw - offset) mod cpr */
    int32_t  pos_counts;        /* raw as a signed count from mid-stroke */
    uint16_t theta_e;           /* electrical angle, turn16 */
    uint8_t  valid;             /* a first sample has been taken */
} sd_enc_t;

void sd_enc_init(sd_enc_t *e, uint32_t cpr, uint16_t pole_pairs, int32_t offset_counts);
void sd_enc_update(sd_enc_t *e, uint32_t raw);

#endif
