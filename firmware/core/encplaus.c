#include "encplaus.h"

void sd_encp_config(sd_encp_t *p, const sd_encp_cfg_t *c)
{
    uint32_t dt = c->dt_us ? c->dt_us : 1u;
    p->r_mv_per_ma = fm_scale_make(c->r_mohm, 1000, 0);
    /* mrad/s * uH = 1e-9 Ohm = 1e-6 mOhm */
    p->xl_mohm_per_mrad_s = fm_scale_make((uint64_t)c->pole_pairs * c->l_uh, 1000000, 0);
    p->mv_per_mohm_ma = fm_scale_make(1, 1000, 0);
    /* mrad/s * uWb = 1e-9 V = 1e-6 mV */
    p->emf_mv_per_mrad_s = fm_scale_make((uint64_t)c->pole_pairs * c->flux_uwb, 1000000, 0);
    /* uH * mA / us = mV */
    p->ldidt_mv_per_ma = fm_scale_make(c->l_uh, dt, 0);
    p->window_mv = c->window_mv;
    p->time_us = c->time_us;
    p->jump_counts = c->jump_counts;
    p->dt_us = dt;
    p->res_peak_mv = 0;
    sd_encp_reset(p);
}

void sd_encp_reset(sd_encp_t *p)
{
    p->id_prev_ma = p->iq_prev_ma = 0;
    p->dc_prev = 0;
    p->over_us = 0;
    p->res_mv = 0;
    p->primed = 0;
    p->dc_primed = 0;
}

int sd_encp_counts(sd_encp_t *p, int32_t dc)
{
    int32_t prev = p->dc_prev;
    uint8_t primed = p->dc_primed;
    p->dc_prev = dc;
    p->dc_primed = 1;
    if (p->jump_counts == 0 || !primed) return SD_ENCP_OK;
    int64_t dd = (int64_t)dc - prev;
    if (dd < 0) dd = -dd;
    return dd > (int64_t)p->jump_counts ? SD_ENCP_JUMP : SD_ENCP_OK;
}

int sd_encp_emf(sd_encp_t *p, int32_t speed_mrad_s, int32_t id_ma, int32_t iq_ma, int32_t vd_mv, int32_t vq_mv)
{
    int primed = p->primed;
    int32_t did = id_ma - p->id_prev_ma, diq = iq_ma - p->iq_prev_ma;
    p->id_prev_ma = id_ma;
    p->iq_prev_ma = iq_ma;
    p->primed = 1;
    if (p->window_mv == 0 || !primed) { p->over_us = 0; return SD_ENCP_OK; }
    /* eq. 21 solved for the back-EMF the voltages leave (Ld = Lq = L):
     *   e_d = vd - R id - L did/dt + omega_e L iq   (expected 0)
     *   e_q = vq - R iq - L diq/dt - omega_e L id   (expected omega_e psi) */
    int32_t xl_mohm = fm_scale_apply(speed_mrad_s, &p->xl_mohm_per_mrad_s, 0);
    int64_t ed = (int64_t)vd_mv - fm_scale_apply(id_ma, &p->r_mv_per_ma, 0) - fm_scale_apply(did, &p->ldidt_mv_per_ma, 0) +
                 fm_scale_apply((int64_t)xl_mohm * iq_ma, &p->mv_per_mohm_ma, 0);
    int32_t emf = fm_scale_apply(speed_mrad_s, &p->emf_mv_per_mrad_s, 0);
    int64_t eq = (int64_t)vq_mv - fm_scale_apply(iq_ma, &p->r_mv_per_ma, 0) - fm_scale_apply(diq, &p->ldidt_mv_per_ma, 0) -
                 fm_scale_apply((int64_t)xl_mohm * id_ma, &p->mv_per_mohm_ma, 0) - emf;
    /* |ed|, |eq| < 2^33 for any int32 inputs: the squares fit */
    if (ed > 0x7FFFFFFF) ed = 0x7FFFFFFF;
    if (ed < -0x7FFFFFFF) ed = -0x7FFFFFFF;
    if (eq > 0x7FFFFFFF) eq = 0x7FFFFFFF;
    if (eq < -0x7FFFFFFF) eq = -0x7FFFFFFF;
    int32_t res = (int32_t)fm_isqrt64((uint64_t)(ed * ed) + (uint64_t)(eq * eq));
    p->res_mv = res;
    if (res > p->res_peak_mv) p->res_peak_mv = res;
    /* a quarter of the expected EMF on top: flux within +-10 %, the alignment's offset
     * within a few electrical degrees, one PWM period of rotation at full speed */
    int64_t lim = (int64_t)p->window_mv + ((emf < 0 ? -(int64_t)emf : emf) >> 2);
    if (res <= lim) { p->over_us = 0; return SD_ENCP_OK; }
    p->over_us = p->over_us > UINT32_MAX - p->dt_us ? UINT32_MAX : p->over_us + p->dt_us;
    return p->over_us > p->time_us ? SD_ENCP_EMF : SD_ENCP_OK;
}
