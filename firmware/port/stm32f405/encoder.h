/* Incremental encoder on TIM5 (32-bit) in quadrature x4: A on PA0 (CH1),
 * B on PA1 (CH2), index on PA2 (CH3, input capture of the count), AF2.
 * Digital filter 8 samples at 84 MHz on all three inputs. */
#ifndef TGT_ENCODER_H
#define TGT_ENCODER_H

#include <stdint.h>
#include <stdbool.h>

typedef enum tgt_enc_err {
    TGT_ENC_OK = 0,
    TGT_ENC_ERR_ABSENT = -2
} tgt_enc_err_t;

tgt_enc_err_t tgt_encoder_init(void);
uint32_t tgt_encoder_count(void);
/* True once per index pulse seen since the last call; *count = the counter
 * value latched by the index edge (for homing / offset checks). */
bool tgt_encoder_index(uint32_t *count);

#endif
