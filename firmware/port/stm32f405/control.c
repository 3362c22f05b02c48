#include "control.h"
#include "pwm.h"

void tgt_ctl_step(tgt_ctl_t *c)
{
    const sd_port_t *p = c->port;
    sd_tick_in_t in;
    sd_tick_out_t out;
    p->read_adc(p->ctx, &in.adc_ia, &in.adc_ib, &in.adc_vbus);
    in.enc_count = p->read_encoder(p->ctx);
    sd_drive_tick(c->drive, &in, &out);
    if (tgt_pwm_break_latched()) {
        /* The timer already forced the bridge off; keep the drive's own state
         * in line so it does not wind up its integrators against a dead stage. */
        (void)sd_drive_enable(c->drive, false);
        out.pwm_enable = 0u;
        c->break_stops++;
    }
    p->write_pwm(p->ctx, out.duty_q15, out.pwm_enable != 0u);
    c->ticks++;
}
