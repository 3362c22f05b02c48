/* StillDeck HIL kernel, the 20 kHz loop (see hil.h): current sensing, encoder,
 * index and home switch, holding-brake coils, inverter and motor, DC bus, the
 * drives' ticks, and every plat_div ticks the platform step (hil_platform.c).
 * Mirrors stilldeck_emu/plant.py and refloop.py; the tests (test_emu_kernel.py,
 * test_emu_plant_ref.py) compare them. */
#include "hil_internal.h"
#include "drive_api.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

/* ---- noise: splitmix64 + Box-Muller (plant.py has the same generator) ---- */
static uint64_t splitmix64(uint64_t *x)
{
    uint64_t z = (*x += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

static double uniform01(uint64_t *x)   /* (0, 1] */
{
    return ((double)(splitmix64(x) >> 11) + 1.0) * (1.0 / 9007199254740992.0);
}

static double gauss(uint64_t *x)
{
    double u1 = uniform01(x), u2 = uniform01(x);
    return sqrt(-2.0 * log(u1)) * cos(HIL_TWO_PI * u2);
}

/* ---- sensing and power stage ---- */
/* (static inline bodies for the 20 kHz loop; the exported names are for the tests) */
static inline uint16_t adc_count(double i_a, double fullscale_a, double gain_err, double offset_counts,
                                 double noise_counts)
{
    double c = floor(2048.0 + (1.0 + gain_err) * i_a / fullscale_a * 2048.0 + offset_counts + noise_counts + 0.5);
    if (c < 0.0) c = 0.0;
    if (c > 4095.0) c = 4095.0;
    return (uint16_t)c;
}

uint16_t hil_adc_count(double i_a, double fullscale_a, double gain_err, double offset_counts, double noise_counts)
{
    return adc_count(i_a, fullscale_a, gain_err, offset_counts, noise_counts);
}

uint32_t hil_encoder_count(double theta_rad, uint32_t cpr)
{
    double c = floor(theta_rad / HIL_TWO_PI * (double)cpr);
    return (uint32_t)(int64_t)c;   /* two's complement wrap modulo 2^32 */
}

static inline uint32_t encoder_raw(double theta_rad, double origin_rad, int32_t dir, double err_counts, uint32_t cpr)
{
    double x = (theta_rad - origin_rad) / HIL_TWO_PI * (double)cpr;   /* as hil_encoder_count */
    double c = floor((dir < 0 ? -x : x) + err_counts);
    return (uint32_t)(int64_t)c;
}

uint32_t hil_encoder_raw(double theta_rad, double origin_rad, int32_t dir, double err_counts, uint32_t cpr)
{
    return encoder_raw(theta_rad, origin_rad, dir, err_counts, cpr);
}

/* DC link: capacitor C fed through the supply impedance R from supply_v, the
 * inverters drawing i = P / V. While the supply conducts, the RC part is
 * solved exactly over dt (stable for any R, C); with the rectifier flag the
 * supply cannot take current back (vbus >= supply: diodes blocked), so
 * regenerated power (P < 0) charges the capacitor. A change of conduction
 * inside a tick takes effect at the next tick. */
double hil_bus_step(const hil_params_t *p, double vbus_v, double supply_v, double power_w, double dt)
{
    if (!(p->plant_flags & HIL_PLANT_BUS_DYNAMIC) || !(p->bus_c_f > 0.0) || !(p->bus_r_ohm > 0.0))
        return supply_v;
    double i_load = power_w / (vbus_v > 1.0 ? vbus_v : 1.0);
    double out;
    if ((p->plant_flags & HIL_PLANT_BUS_RECTIFIER) && vbus_v >= supply_v) {
        out = vbus_v - i_load * dt / p->bus_c_f;
    } else {
        double vth = supply_v - p->bus_r_ohm * i_load;
        out = vth + (vbus_v - vth) * exp(-dt / (p->bus_r_ohm * p->bus_c_f));
    }
    return out > 0.0 ? out : 0.0;
}

/* Average inverter: leg voltages duty * vbus, common mode removed, then the
 * amplitude-invariant Clarke and Park transforms. */
void hil_inverter_dq(const uint16_t duty_q15[3], double vbus_v, double theta_e, double *vd, double *vq)
{
    double va = duty_q15[0] * (vbus_v / 32768.0);
    double vb = duty_q15[1] * (vbus_v / 32768.0);
    double vc = duty_q15[2] * (vbus_v / 32768.0);
    double cm = (va + vb + vc) / 3.0;
    va -= cm; vb -= cm; vc -= cm;
    double valpha = (2.0 * va - vb - vc) / 3.0;
    double vbeta = (vb - vc) / sqrt(3.0);
    double c = cos(theta_e), s = sin(theta_e);
    *vd = valpha * c + vbeta * s;
    *vq = -valpha * s + vbeta * c;
}

/* dq currents over dt with the speed and cross-coupling held: exact solution
 * of L di/dt = u - R i (eq. 21, Ld = Lq = L, surface PMSM). */
void hil_motor_electrical(const hil_params_t *p, double vd, double vq, double omega, double dt,
                          double *id, double *iq)
{
    double we = p->pole_pairs * omega;
    double ud = vd + we * p->l_h * *iq;
    double uq = vq - we * p->l_h * *id - we * p->psi_wb;
    double a = exp(-p->r_ohm * dt / p->l_h);
    *id = *id * a + ud / p->r_ohm * (1.0 - a);
    *iq = *iq * a + uq / p->r_ohm * (1.0 - a);
}

/* ---- sensing of one leg: encoder counter, index capture, home switch ---- */
static double home_draw(const hil_params_t *p, hil_state_t *s)
{
    return p->home_edge_m + p->home_jitter_m * (2.0 * uniform01(&s->rng_plant) - 1.0);
}

static uint32_t plant_cpr(const hil_params_t *p)
{
    return p->encoder_cpr_plant ? p->encoder_cpr_plant : p->encoder_cpr;
}

void hil_power_up(const hil_params_t *p, hil_state_t *s, uint32_t leg)
{
    if (leg > 5) return;
    int i = (int)leg;
    double th = s->theta_rad[i], k = hil_screw_k(p);
    s->enc_origin_rad[i] = th;
    s->enc_err_counts[i] = 0.0;
    s->enc_count[i] = 0;
    s->enc_index_count[i] = 0;
    s->enc_index_seq[i] = 0;
    double idx = p->index_angle_rad[i];
    s->index_lo_rad[i] = idx + HIL_TWO_PI * floor((th - idx) / HIL_TWO_PI);
    s->index_hi_rad[i] = s->index_lo_rad[i] + HIL_TWO_PI;
    double e = home_draw(p, s) / k;
    s->home_on[i] = th < e;
    s->home_edge_rad[i] = e;
    if (s->home_on[i]) {            /* the edge back out: not below where the leg stands */
        e = home_draw(p, s) / k;
        s->home_edge_rad[i] = e > th ? e : th;
    }
    s->din[i] = s->home_on[i] ? SD_DIN_HOME : 0;
    s->coil[i] = 0;
    s->brake_closed[i] = (p->plant_flags & HIL_PLANT_BRAKES) ? 1 : 0;
    s->brake_stuck[i] = 0;
    s->brake_timer_s[i] = 0.0;
    s->brake_nm[i] = 0.0;
    for (int c = 0; c < 3; c++) s->duty_held[3 * i + c] = 0;
    s->pwm_held[i] = 0;
    if (s->supply_v == 0.0) { s->supply_v = p->vbus_v; s->vbus_v = p->vbus_v; }
}

/* One tick of leg i's sensors at motor angle th (as the drive samples them). */
static void sense(const hil_params_t *p, hil_state_t *s, int i, double th, uint32_t cpr, double k)
{
    uint8_t mode = s->enc_mode[i];
    if (mode != HIL_ENC_FROZEN) {
        if (mode == HIL_ENC_JUMPING && uniform01(&s->rng_plant) <= s->enc_jump_prob[i]) {
            double j = (double)s->enc_jump_counts[i];
            s->enc_err_counts[i] += floor((2.0 * uniform01(&s->rng_plant) - 1.0) * j + 0.5);
        }
        int32_t dir = p->encoder_dir[i] < 0 ? -1 : 1;
        s->enc_count[i] = encoder_raw(th, s->enc_origin_rad[i], dir, s->enc_err_counts[i], cpr);
        /* index pulse: the counter captured at the pulse's angle */
        if (th >= s->index_hi_rad[i]) {
            s->enc_index_count[i] = encoder_raw(s->index_hi_rad[i], s->enc_origin_rad[i], dir,
                                                    s->enc_err_counts[i], cpr);
            s->enc_index_seq[i]++;
            s->index_lo_rad[i] = s->index_hi_rad[i];
            s->index_hi_rad[i] += HIL_TWO_PI;
        } else if (th < s->index_lo_rad[i]) {
            s->enc_index_count[i] = encoder_raw(s->index_lo_rad[i], s->enc_origin_rad[i], dir,
                                                    s->enc_err_counts[i], cpr);
            s->enc_index_seq[i]++;
            s->index_hi_rad[i] = s->index_lo_rad[i];
            s->index_lo_rad[i] -= HIL_TWO_PI;
        }
    }
    /* home switch: each edge drawn anew within the jitter, never on the far
     * side of where the leg stands (no chatter) */
    if (!s->home_on[i]) {
        if (th < s->home_edge_rad[i]) {
            double e = home_draw(p, s) / k;
            s->home_on[i] = 1;
            s->home_edge_rad[i] = e > th ? e : th;
        }
    } else if (th > s->home_edge_rad[i]) {
        double e = home_draw(p, s) / k;
        s->home_on[i] = 0;
        s->home_edge_rad[i] = e < th ? e : th;
    }
    s->din[i] = (uint8_t)((s->home_on[i] ? SD_DIN_HOME : 0) | (s->gate_fault[i] ? SD_DIN_BREAK : 0));
}

/* The brake follows its coil after the release or engage delay: the coil has
 * to stay in its new state for the whole delay. */
static void brake_tick(const hil_params_t *p, hil_state_t *s, int i, uint8_t coil, double dt)
{
    s->coil[i] = coil;
    uint8_t closed = coil ? 0 : 1;
    if (s->brake_failed[i]) closed = 1;
    if (closed == s->brake_closed[i]) { s->brake_timer_s[i] = 0.0; return; }
    s->brake_timer_s[i] += dt;
    if (s->brake_timer_s[i] + 0.5 * dt >= (closed ? p->brake_engage_s[i] : p->brake_release_s[i])) {
        s->brake_closed[i] = closed;
        s->brake_stuck[i] = 0;
        s->brake_timer_s[i] = 0.0;
    }
}

/* Force of the mechanical end stops on the leg (opposing the over-travel), N. */
static double end_stop_n(const hil_params_t *p, double l, double ld)
{
    if (l > p->leg_max_m) return p->stop_k_n_per_m * (l - p->leg_max_m) + p->stop_c_ns_per_m * ld;
    if (l < p->leg_min_m) return p->stop_k_n_per_m * (l - p->leg_min_m) + p->stop_c_ns_per_m * ld;
    return 0.0;
}

/* ---- the 20 kHz loop ---- */
/* Deck sample at time t from the table (clamped): cubic Hermite for the
 * positions (with the velocities as slopes) and the velocities (with the
 * accelerations), linear for the accelerations. */
static void deck_at(const double *deck, uint32_t n, double deck_dt, double t, double out[9])
{
    double x = t / deck_dt;
    if (x < 0.0) x = 0.0;
    uint32_t i = (uint32_t)x;
    if (i >= n - 1) i = n - 2;
    double f = x - (double)i;
    if (f > 1.0) f = 1.0;
    const double *a = &deck[9 * i], *b = &deck[9 * (i + 1)];
    double f2 = f * f, f3 = f2 * f;
    double h00 = 2.0 * f3 - 3.0 * f2 + 1.0, h10 = f3 - 2.0 * f2 + f;
    double h01 = -2.0 * f3 + 3.0 * f2, h11 = f3 - f2;
    for (int k = 0; k < 6; k++)
        out[k] = h00 * a[k] + h10 * deck_dt * a[k + 3] + h01 * b[k] + h11 * deck_dt * b[k + 3];
    for (int k = 6; k < 9; k++) out[k] = a[k] + (b[k] - a[k]) * f;
}

static uint16_t vbus_adc(double vbus_v, double fullscale_v)
{
    double c = floor(vbus_v / fullscale_v * 4096.0 + 0.5);
    return (uint16_t)(c > 4095.0 ? 4095.0 : (c < 0 ? 0 : c));
}

/* The constants of one hil_run call that every leg tick uses. */
typedef struct {
    double dt, k, vscale, decay, gain, inv_sqrt3;
    uint32_t cpr;
    uint16_t adc_vbus;
    int brakes, coil_from_pwm, bus_dyn;
} leg_consts_t;

/* One current-loop tick of leg i: sensing, the drive's tick (or the open-loop
 * duties / the held duties of a stalled drive), brake coil, inverter and the
 * dq motor; the rotor angle advanced by omega dt (refined at the platform
 * step). Returns the leg's electrical power (W) when the bus is dynamic, else 0. */
/* (always inlined: as a call it cost hil_run 3 % more instructions, callgrind) */
static inline __attribute__((always_inline)) double leg_tick(const hil_params_t *p, hil_state_t *s,
                                                             const leg_consts_t *c, int i, void *drive,
                                                             const uint16_t *duty_in, const uint8_t *enable_in)
{
    double power = 0.0;
    double th = s->theta_rad[i];
    double the = p->pole_pairs * th + p->elec_phase_rad[i];
    double ce = cos(the), se = sin(the);
    double ialpha = s->id_a[i] * ce - s->iq_a[i] * se;
    double ibeta = s->id_a[i] * se + s->iq_a[i] * ce;
    double ia = ialpha, ib = -0.5 * ialpha + HIL_SQRT3_2 * ibeta;
    double na = 0.0, nb = 0.0;
    if (p->adc_noise_counts > 0.0) {
        na = p->adc_noise_counts * gauss(&s->rng);
        nb = p->adc_noise_counts * gauss(&s->rng);
    }
    sd_tick_in_t in;
    sd_tick_out_t out;
    const uint8_t off = s->unpowered[i];
    in.adc_ia = adc_count(ia, p->i_fullscale_a, p->adc_gain_err[2 * i], p->adc_offset_counts[2 * i], na);
    in.adc_ib = adc_count(ib, p->i_fullscale_a, p->adc_gain_err[2 * i + 1],
                              p->adc_offset_counts[2 * i + 1], nb);
    in.adc_vbus = c->adc_vbus;
    if (!off) sense(p, s, i, th, c->cpr, c->k);
    s->adc_last[2 * i] = in.adc_ia;
    s->adc_last[2 * i + 1] = in.adc_ib;
    in.enc_count = s->enc_count[i];
    in.enc_index_count = s->enc_index_count[i];
    in.enc_index_seq = s->enc_index_seq[i];
    in.din = s->din[i];
    out.brake_release = 0;    /* a drive that does not drive its brake output leaves it off */
    if (duty_in != NULL) {
        memcpy(out.duty_q15, &duty_in[3 * i], sizeof out.duty_q15);
        uint8_t en = enable_in ? enable_in[i] : 1;
        out.pwm_enable = en & 1;
        out.brake_release = (en >> 1) & 1;
    } else if (off || drive == NULL) {
        out.duty_q15[0] = out.duty_q15[1] = out.duty_q15[2] = 0;
        out.pwm_enable = 0;
    } else if (s->stalled[i]) {   /* interrupt stalled: the timer keeps the last duties */
        memcpy(out.duty_q15, &s->duty_held[3 * i], sizeof out.duty_q15);
        out.pwm_enable = s->pwm_held[i];
    } else {
        sd_drive_tick((sd_drive_t *)drive, &in, &out);
    }
    memcpy(&s->duty_held[3 * i], out.duty_q15, sizeof out.duty_q15);
    s->pwm_held[i] = out.pwm_enable;
    /* the coil needs a ticking drive (contracts section 1: closed when not
     * powered or not ticked, as a charge-pump brake output would) */
    if (c->brakes)
        brake_tick(p, s, i, (off || s->stalled[i]) ? 0 : (c->coil_from_pwm ? out.pwm_enable : out.brake_release),
                   c->dt);
    const uint8_t bridge = out.pwm_enable && !s->gate_fault[i] && !off;
    s->pwm_on[i] = bridge;
    if (bridge) {
        /* hil_inverter_dq and hil_motor_electrical inlined, reusing
         * the angle's sine and cosine and the precomputed decay */
        double va = out.duty_q15[0] * c->vscale, vb = out.duty_q15[1] * c->vscale;
        double vc = out.duty_q15[2] * c->vscale;
        double cm = (va + vb + vc) * (1.0 / 3.0);
        va -= cm; vb -= cm; vc -= cm;
        double valpha = (2.0 * va - vb - vc) * (1.0 / 3.0);
        double vbeta = (vb - vc) * c->inv_sqrt3;
        double vd = valpha * ce + vbeta * se;
        double vq = -valpha * se + vbeta * ce;
        double we = p->pole_pairs * s->omega_rad_s[i];
        double ud = vd + we * p->l_h * s->iq_a[i];
        double uq = vq - we * p->l_h * s->id_a[i] - we * p->psi_wb;
        s->id_a[i] = s->id_a[i] * c->decay + ud * c->gain;
        s->iq_a[i] = s->iq_a[i] * c->decay + uq * c->gain;
        if (c->bus_dyn) power = 1.5 * (vd * s->id_a[i] + vq * s->iq_a[i]);
    } else {
        /* all switches off: the phases float; modelled as the current
         * decaying to zero within the period (no regeneration, the
         * back-EMF stays below the bus voltage in this model's range) */
        s->id_a[i] = 0.0;
        s->iq_a[i] = 0.0;
    }
    s->te_nm[i] = 1.5 * p->pole_pairs * p->psi_wb * s->iq_a[i];
    s->te_acc[i] += s->te_nm[i];
    s->theta_rad[i] += s->omega_rad_s[i] * c->dt;   /* refined at the platform step */
    return power;
}

int32_t hil_run(const hil_params_t *p, hil_state_t *s, void *const drives[6],
                uint32_t nticks, const double *deck, uint32_t deck_n, double deck_dt_s,
                double deck_t0_s, hil_log_row_t *log, uint32_t log_div,
                const uint16_t *duty_in, const uint8_t *enable_in)
{
    if (p == NULL || s == NULL || p->plat_div == 0 || nticks % p->plat_div != 0 || deck == NULL
        || deck_n < 2 || !(deck_dt_s > 0.0))
        return -1;
    double b_start[9], b_end[9];
    const double dt = p->dt_s;
    const double k = hil_screw_k(p);
    const uint32_t cpr = plant_cpr(p);
    const int brakes = (p->plant_flags & HIL_PLANT_BRAKES) != 0;
    const int coil_from_pwm = (p->plant_flags & HIL_PLANT_BRAKE_FROM_PWM) != 0;
    const int bus_dyn = (p->plant_flags & HIL_PLANT_BUS_DYNAMIC) != 0;
    /* a stiff bus holds the supply voltage (p->vbus_v unless an event changed it) */
    double vbus = bus_dyn ? s->vbus_v : (s->supply_v > 0.0 ? s->supply_v : p->vbus_v);
    uint16_t adc_vbus = vbus_adc(vbus, p->vbus_fullscale_v);
    int32_t rows = 0;
    const double decay = exp(-p->r_ohm * dt / p->l_h);
    const double gain = (1.0 - decay) / p->r_ohm;
    const double inv_sqrt3 = 1.0 / sqrt(3.0);
    const double cos_limit = cos(p->joint_limit_rad);
    s->error = HIL_ERR_NONE;
    for (uint32_t n = 0; n < nticks; n++) {
        const leg_consts_t lc = {dt, k, vbus / 32768.0, decay, gain, inv_sqrt3, cpr, adc_vbus, brakes,
                                 coil_from_pwm, bus_dyn};
        double power = 0.0;
        for (int i = 0; i < 6; i++)
            power += leg_tick(p, s, &lc, i, drives != NULL ? drives[i] : NULL, duty_in, enable_in);
        if (bus_dyn) {
            s->bus_power_w = power;
            s->vbus_v = hil_bus_step(p, s->vbus_v, s->supply_v, power, dt);
            vbus = s->vbus_v;
            adc_vbus = vbus_adc(vbus, p->vbus_fullscale_v);
        }
        s->acc_n++;
        s->ticks++;
        s->t_s = s->t0_s + (double)s->ticks * dt;
        if (s->acc_n == p->plat_div) {
            double tau[6];
            for (int i = 0; i < 6; i++) {
                double w = s->omega_rad_s[i];
                double fr = (p->b_nms + p->viscous_extra_nms) * w;
                if (p->coulomb_nm > 0.0) fr += p->coulomb_nm * tanh(w / p->coulomb_vel_rad_s);
                tau[i] = s->te_acc[i] / (double)s->acc_n - fr - k * end_stop_n(p, s->leg_m[i], s->leg_v_mps[i]);
                s->te_acc[i] = 0.0;
            }
            double t_end = s->t_s;
            deck_at(deck, deck_n, deck_dt_s, t_end - dt * p->plat_div - deck_t0_s, b_start);
            deck_at(deck, deck_n, deck_dt_s, t_end - deck_t0_s, b_end);
            s->acc_n = 0;
            int branch = ((s->ticks / p->plat_div) % HIL_CHECK_DIV) == 0 ? 1 : -1;
            if (hil_platform_step_checked(p, s, b_start, b_end, tau, dt * p->plat_div, cos_limit, branch) != 0) {
                s->error_rows = rows;
                return -2;
            }
        }
        if (log != NULL && log_div != 0 && (s->ticks % log_div) == 0) {
            hil_log_row_t *row = &log[rows++];
            row->t_s = s->t_s;
            memcpy(row->pose, s->pose, sizeof row->pose);
            memcpy(row->leg_m, s->leg_m, sizeof row->leg_m);
            memcpy(row->iq_a, s->iq_a, sizeof row->iq_a);
        }
    }
    return rows;
}

/* The benchmark's N-leg run (make bench, stilldeck_emu/bench_legs.py): legs
 * 0..nlegs-1 ticked as in hil_run (sensing, drive, inverter, motor), each
 * cylinder on its own with no platform: its shaft carries the motor's inertia
 * plus its share of the platform, m_leg_kg reflected through the screw
 * (J + m k^2), against that share's weight along the leg, the shaft's friction
 * and the end stops; a closed brake holds the shaft up to its torque. The
 * per-leg cost of the 20 kHz path without the six-leg platform dynamics.
 * Returns 0, or -1 on bad arguments. */
int32_t hil_run_legs(const hil_params_t *p, hil_state_t *s, void *const drives[6], uint32_t nlegs,
                     uint32_t nticks, double m_leg_kg)
{
    if (p == NULL || s == NULL || p->plat_div == 0 || nticks % p->plat_div != 0 || nlegs > 6
        || !(m_leg_kg >= 0.0))
        return -1;
    const double dt = p->dt_s, k = hil_screw_k(p);
    const double decay = exp(-p->r_ohm * dt / p->l_h);
    const int bus_dyn = (p->plant_flags & HIL_PLANT_BUS_DYNAMIC) != 0;
    double vbus = bus_dyn ? s->vbus_v : (s->supply_v > 0.0 ? s->supply_v : p->vbus_v);
    leg_consts_t lc = {dt, k, vbus / 32768.0, decay, (1.0 - decay) / p->r_ohm, 1.0 / sqrt(3.0), plant_cpr(p),
                       vbus_adc(vbus, p->vbus_fullscale_v), (p->plant_flags & HIL_PLANT_BRAKES) != 0,
                       (p->plant_flags & HIL_PLANT_BRAKE_FROM_PWM) != 0, bus_dyn};
    const double j_eff = p->j_kgm2 + m_leg_kg * k * k;
    const double load_nm = k * m_leg_kg * p->gravity_mps2;
    const double dt_plat = dt * p->plat_div;
    for (uint32_t n = 0; n < nticks; n++) {
        double power = 0.0;
        for (uint32_t i = 0; i < nlegs; i++)
            power += leg_tick(p, s, &lc, (int)i, drives != NULL ? drives[i] : NULL, NULL, NULL);
        if (bus_dyn) {
            s->bus_power_w = power;
            s->vbus_v = hil_bus_step(p, s->vbus_v, s->supply_v, power, dt);
            lc.vscale = s->vbus_v / 32768.0;
            lc.adc_vbus = vbus_adc(s->vbus_v, p->vbus_fullscale_v);
        }
        s->acc_n++;
        s->ticks++;
        s->t_s = s->t0_s + (double)s->ticks * dt;
        if (s->acc_n == p->plat_div) {
            for (uint32_t i = 0; i < nlegs; i++) {
                double w = s->omega_rad_s[i];
                double fr = (p->b_nms + p->viscous_extra_nms) * w;
                if (p->coulomb_nm > 0.0) fr += p->coulomb_nm * tanh(w / p->coulomb_vel_rad_s);
                double tau = s->te_acc[i] / (double)s->acc_n - fr - load_nm
                             - k * end_stop_n(p, s->leg_m[i], s->leg_v_mps[i]);
                s->te_acc[i] = 0.0;
                if (lc.brakes && s->brake_closed[i] && fabs(tau) <= p->brake_hold_nm[i])
                    s->omega_rad_s[i] = 0.0;
                else
                    s->omega_rad_s[i] = w + tau / j_eff * dt_plat;
                s->leg_m[i] = p->leg_neutral_m + k * s->theta_rad[i];
                s->leg_v_mps[i] = k * s->omega_rad_s[i];
            }
            s->acc_n = 0;
        }
    }
    return 0;
}
