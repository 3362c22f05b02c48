/* Callgrind harness for the control core: each bench_<name>() runs one
 * function N times on inputs prepared beforehand; bench_core.py runs this
 * binary under valgrind --tool=callgrind --toggle-collect=bench_<name> and
 * divides the collected instructions by N. bench_empty() is the same loop
 * around nothing, subtracted as overhead.
 * Usage: bench_core NAME N */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "drive.h"
#include "fixmath.h"

#define NMAX 20000
static int32_t in_a[NMAX], in_b[NMAX], in_c[NMAX];
static uint16_t in_th[NMAX];
static uint32_t in_enc[NMAX];
static volatile int32_t sink;

static void prepare(void)
{
    uint32_t st = 12345;
    for (int k = 0; k < NMAX; k++) {
        st ^= st << 13; st ^= st >> 17; st ^= st << 5;
        uint16_t th = (uint16_t)(k * 397);
        in_th[k] = th;
        /* phase currents of a 5 A q-axis current with a little noise */
        in_a[k] = (-5000 * fm_sin_q15(th)) >> 15;
        in_b[k] = (-5000 * fm_sin_q15((uint16_t)(th - 21845))) >> 15;
        in_c[k] = (int32_t)(st % 2001) - 1000;
        in_enc[k] = (uint32_t)(k * 3);
    }
}

__attribute__((noinline)) void bench_empty(int n)
{
    for (int k = 0; k < n; k++) sink = in_a[k] + in_b[k] + in_th[k];
}

__attribute__((noinline)) void bench_foc_tick(sd_foc_t *f, int n)
{
    for (int k = 0; k < n; k++) {
        sd_foc_step(f, in_a[k], in_b[k], in_th[k], 310000, 3546812u, 0, 5000 + in_c[k]);
        sink = f->duty_q15[0];
    }
}

__attribute__((noinline)) void bench_speed_step(sd_speed_t *s, int n)
{
    for (int k = 0; k < n; k++) sink = sd_speed_step(s, 50000 + in_a[k], 50000 + in_b[k], 10000);
}

__attribute__((noinline)) void bench_pid_step(sd_pid_t *p, int n)
{
    for (int k = 0; k < n; k++) sink = sd_pid_step(p, in_a[k] + in_c[k], 150 << 16);
}

__attribute__((noinline)) void bench_bppid_step(sd_bppid_t *b, int n)
{
    for (int k = 0; k < n; k++) sink = sd_bppid_step(b, in_a[k] * 100, in_b[k] * 100 + in_c[k] * 30, 150 << 16);
}

static sd_tick_in_t tin[NMAX];

__attribute__((noinline)) void bench_drive_tick(sd_drive_t *d, int n)
{
    sd_tick_out_t o;
    for (int k = 0; k < n; k++) {
        sd_drive_tick(d, &tin[k], &o);
        sink = o.duty_q15[0];
    }
}

int main(int argc, char **argv)
{
    if (argc != 3) { fprintf(stderr, "usage: %s NAME N\n", argv[0]); return 2; }
    const char *name = argv[1];
    int n = atoi(argv[2]);
    if (n < 1 || n > NMAX) { fprintf(stderr, "N must be 1..%d\n", NMAX); return 2; }
    prepare();
    static sd_foc_t foc;
    static sd_speed_t spd;
    static sd_pid_t pid;
    static sd_bppid_t bp;
    static sd_drive_t drv;
    sd_drive_config_t cfg;
    sd_drive_default_config(&cfg);
    sd_foc_init(&foc, cfg.cur_kp_q16, cfg.cur_ki_q16, 50);
    sd_speed_init(&spd, cfg.spd_kp_q16, cfg.spd_ki_q16, 200);
    sd_pid_init(&pid, cfg.pid_kp_q16, cfg.pid_ki_q16, cfg.pid_kd_q16, 1000, cfg.pid_d_filter_us);
    int32_t sc[3] = { cfg.bp_kp_scale_q16, cfg.bp_ki_scale_q16, cfg.bp_kd_scale_q16 };
    sd_bppid_init(&bp, sc, cfg.bp_eta_q16, cfg.bp_alpha_q16, cfg.bp_seed, 1000, cfg.pid_d_filter_us);
    for (int k = 0; k < NMAX; k++) {
        tin[k].adc_ia = (uint16_t)(2048 + in_a[k] * 2048 / 20000);
        tin[k].adc_ib = (uint16_t)(2048 + in_b[k] * 2048 / 20000);
        tin[k].adc_vbus = 2822;
        tin[k].enc_count = in_enc[k];
    }
    if (!strcmp(name, "empty")) bench_empty(n);
    else if (!strcmp(name, "foc_tick")) bench_foc_tick(&foc, n);
    else if (!strcmp(name, "speed_step")) bench_speed_step(&spd, n);
    else if (!strcmp(name, "pid_step")) bench_pid_step(&pid, n);
    else if (!strcmp(name, "bppid_step")) bench_bppid_step(&bp, n);
    else if (!strcmp(name, "drive_tick_worst") || !strcmp(name, "drive_tick_mean")) {
        /* worst: every loop on every tick (speed_div = pos_div = 1) with BP-PID, the
         * heaviest tick of the default schedule; mean: default 20 kHz / 5 kHz / 1 kHz */
        cfg.posctrl = SD_POSCTRL_BPPID;
        if (!strcmp(name, "drive_tick_worst")) { cfg.speed_div = 1; cfg.pos_div = 1; }
        if (sd_drive_init(&drv, &cfg) != SD_OK) return 1;
        sd_tick_out_t o;
        sd_drive_tick(&drv, &tin[0], &o);
        sd_drive_enable(&drv, true);
        sd_drive_set_position_um(&drv, 20000, 0, 1000000);
        bench_drive_tick(&drv, n);
        if (sd_drive_faults(&drv)) { fprintf(stderr, "bench: drive faulted (0x%x)\n", sd_drive_faults(&drv)); return 1; }
    } else { fprintf(stderr, "unknown bench %s\n", name); return 2; }
    return 0;
}
