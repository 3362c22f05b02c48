"""Realtime-factor benchmark of the full loop (six firmware drives, FOC at 20 kHz,
platform, ship, compensation master): prints one JSON line.

    python -m stilldeck_emu.bench [--duration S] [--scenario NAME] [--controller C]

realtime_factor = simulated seconds / wall seconds of the whole run loop;
kernel_realtime_factor counts only the compiled 20 kHz kernel (hil_run).
"""
from __future__ import annotations

import argparse
import json
import os
import sys


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m stilldeck_emu.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds (default 10)")
    ap.add_argument("--scenario", default="irregular", help="scenario (default irregular)")
    ap.add_argument("--controller", default="bppid", choices=("pid", "bppid"))
    args = ap.parse_args(argv)
    if not args.duration > 0:
        ap.error("--duration must be positive")
    from .scenarios import make_scenario
    from .sim import Simulation
    sim = Simulation(make_scenario(args.scenario, seed=0), args.controller, seed=0)
    res = sim.run(args.duration, progress=False)
    print(json.dumps({
        "bench": "emulator_full_loop", "scenario": args.scenario, "controller": args.controller,
        "legs": 6, "current_loop_hz": sim.cfg.current_hz, "platform_hz": sim.cfg.current_hz / sim.cfg.plat_div,
        "control_hz": sim.cfg.control_hz, "duration_s": res.duration_s, "wall_s": round(res.wall_s, 3),
        "realtime_factor": round(res.duration_s / res.wall_s, 2),
        "kernel_realtime_factor": round(res.duration_s / sim.kernel_wall_s, 2),
        "cpu_count": os.cpu_count(), "loadavg_1m": round(os.getloadavg()[0], 2),
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
