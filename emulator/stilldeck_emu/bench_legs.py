"""The benchmark's 1-, 2- and 6-leg figures (stilldeck_emu.bench_direct, make bench).

What an N-leg run is here: the compiled kernel ticks N drive + cylinder pairs
at 20 kHz (hil_run_legs: the same per-leg path as hil_run -- ADC and encoder
models, the firmware's sd_drive_tick, inverter, dq motor), each cylinder alone,
its shaft carrying its share of the platform (platform mass / 6, reflected
through the screw) against that share's weight; there is no six-leg platform
dynamics. The setpoint path per control cycle is the direct run's
(DirectSetpoints: sensor, online estimator, workspace limiter, the six
set-position calls), the same for every N: it is per platform, not per leg.
So the kernel figure scales with N, and the 6-leg row of this table differs
from the real direct run by the platform dynamics (printed beside it by
bench_direct).
"""
from __future__ import annotations

import math
import time


def legs_run(nlegs, duration_s, plant="ideal", scenario="irregular", controller="bppid", seed=0):
    from . import stewart
    from .plant import PlantConfig
    from .scenarios import make_scenario
    from .sim import SimConfig, Simulation
    sim = Simulation(make_scenario(scenario, seed=seed), controller, seed=seed,
                     config=SimConfig(plant=PlantConfig.preset(plant)))
    hffi, hlib = sim.hil
    c = sim.cfg
    chunk_s = 1.0 / c.control_hz
    nchunk = int(round(chunk_s * c.current_hz))
    nchunks = int(math.ceil(duration_s / chunk_s - 1e-9))
    m_leg = c.platform.mass_total / 6.0
    sim.start_kernel(0.0)
    sp = sim.setpoint_source
    sp.start(sim)
    # wall and thread CPU time: on a shared machine the CPU figure is the steadier one
    wall0, cpu0 = time.perf_counter(), time.thread_time()
    kernel_s = kernel_cpu = 0.0
    for k in range(nchunks):
        t0 = k * chunk_s
        sp.step(sim, t0)
        sim._ensure_deck(t0 + chunk_s)
        tk, ck = time.perf_counter(), time.thread_time()
        r = hlib.hil_run_legs(sim.params, sim.state, sim.drive_ptrs, nlegs, nchunk, m_leg)
        kernel_s += time.perf_counter() - tk
        kernel_cpu += time.thread_time() - ck
        if r != 0:
            raise RuntimeError("hil_run_legs returned %d" % r)
    wall, cpu = time.perf_counter() - wall0, time.thread_time() - cpu0
    ffi, lib = sim.fw
    faults = [int(lib.sd_drive_faults(d)) for d in sim.drives[:nlegs]]
    err_mm = [abs(sim.state.leg_m[i] - (stewart.LEG_NEUTRAL_M + sim.leg_targets_um[i] * 1e-6)) * 1e3 for i in range(nlegs)]
    sim_s = nchunks * chunk_s
    return {"legs": nlegs, "duration_s": round(sim_s, 6), "kernel_wall_s": round(kernel_s, 3),
            "loop_wall_s": round(wall, 3), "kernel_rtf": round(sim_s / kernel_s, 1),
            "loop_rtf": round(sim_s / wall, 1), "kernel_cpu_rtf": round(sim_s / kernel_cpu, 1),
            "loop_cpu_rtf": round(sim_s / cpu, 1),
            "kernel_cpu_us_per_leg_tick": round(1e6 * kernel_cpu / (nlegs * nchunks * nchunk), 3),
            "faults": faults, "final_tracking_error_mm_max": round(float(max(err_mm)), 4)}


def legs_bench(legs, duration_s, plant="ideal", scenario="irregular", controller="bppid"):
    return [legs_run(n, duration_s, plant, scenario, controller) for n in legs]
