"""Speed of the direct run (issue 15, ``make bench``): real-time factors of
``stilldeck-emu run`` and the instructions per simulated second under callgrind.

    python -m stilldeck_emu.bench_direct [--durations 600,20] [--plant ideal] [--no-callgrind] [--json]

* Real-time factor, start-up included: the simulated seconds over the wall time
  of the whole ``stilldeck-emu run --scenario irregular --controller bppid --json``
  process (interpreter start, imports, library loading, the drives' set-up, the
  estimator's warm-up, the run, the metrics), measured around the child process.
  Start-up excluded: the same process's own run-loop figure (its ``wall_s``: from
  the first control cycle to the last). Both come from one process, so the ratio
  between them is not skewed by the load of this shared machine; the CPU-time
  figure (the child's user + system time) is printed beside the wall figure, as
  the machine is shared and its wall clock stretches under load.
* Legs (1, 2, 6): see ``legs_bench``: the kernel stepping N drive + cylinder
  pairs, each cylinder carrying its share of the platform (its reflected mass),
  with the same setpoint path (sensor, estimator, limiter) per control cycle.
* Instructions: callgrind (valgrind) counts the instructions of a window of the
  steady run loop (``--cg-window``: simulated seconds after ``--cg-skip``),
  instrumentation switched on and off from the loop itself (tools/bench/cgmark.c),
  so start-up is not in the count. Split: the compiled side (every cffi call:
  hil_run with the firmware's sd_drive_tick and the platform, and the drive
  calls) and the rest (the interpreter and numpy: sensor, estimator, limiter).  Comparable across machines, unlike the
  wall figures (machines differ 2-3x).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
CGMARK_LIB = REPO / "build" / "host" / "libstilldeck_cgmark.so"
GOALS = {600.0: 100.0, 20.0: 50.0}      # issue 15: >= 100x for 600 s, >= 50x for 20 s, start-up included


def _emu_cmd():
    exe = Path(sys.executable).with_name("stilldeck-emu")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "stilldeck_emu.cli"]


def direct_run(duration, plant="ideal", scenario="irregular", controller="bppid", seed=0):
    """One ``stilldeck-emu run`` child process: its figures (see the module docstring)."""
    cmd = _emu_cmd() + ["run", "--scenario", scenario, "--controller", controller, "--duration", "%g" % duration,
                        "--plant", plant, "--seed", str(seed), "--json"]
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise RuntimeError("%s failed (%d): %s" % (" ".join(cmd), p.returncode, p.stderr.strip()[-2000:]))
    d = json.loads(p.stdout.strip().splitlines()[-1])
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    sim_s = float(d["duration_s"])
    return {
        "scenario": scenario, "controller": controller, "plant": d.get("regime", plant), "duration_s": sim_s,
        "wall_s": round(wall, 3), "cpu_s": round(cpu, 3), "run_loop_wall_s": d["wall_s"],
        "outside_loop_wall_s": round(wall - d["wall_s"], 3),    # start-up + the metrics at the end
        "rtf_incl_startup": round(sim_s / wall, 2),
        "rtf_excl_startup": round(sim_s / d["wall_s"], 2),
        "cpu_rtf_incl_startup": round(sim_s / cpu, 2) if cpu > 0 else None,
        "goal_incl_startup": GOALS.get(sim_s),
        "rmse": d["rmse"], "faults": d["faults"],
    }


# -- callgrind ---------------------------------------------------------------------------
def _cg_child(args):
    """Inside valgrind: one direct run; instrumentation on for the window."""
    import cffi
    ffi = cffi.FFI()
    ffi.cdef("void cgmark_start(void); void cgmark_stop(void); int cgmark_running_on_valgrind(void);")
    mark = ffi.dlopen(str(CGMARK_LIB))
    from .plant import PlantConfig
    from .scenarios import make_scenario
    from .sim import SimConfig, Simulation
    t_on, t_off = args.cg_skip, args.cg_skip + args.cg_window
    state = {"on": False}

    def on_chunk(sim, t):
        if not state["on"] and t >= t_on - 1e-9 and t < t_off - 1e-9:
            state["on"] = True
            mark.cgmark_start()
        elif state["on"] and t >= t_off - 1e-9:
            mark.cgmark_stop()
            state["on"] = False

    scen = make_scenario(args.scenario, seed=0)
    sim = Simulation(scen, args.controller, seed=0, config=SimConfig(plant=PlantConfig.preset(args.plant)),
                     on_chunk=on_chunk)
    sim.run(t_off + 0.01, progress=False)
    print(json.dumps({"valgrind": bool(mark.cgmark_running_on_valgrind())}))
    return 0


CG_FUNCS = ("ffi_call_int", "sd_drive_tick", "hil_platform_step_checked")


def _cg_totals(path):
    """Total Ir of a callgrind dump and the inclusive Ir of CG_FUNCS (callgrind_annotate):
    ffi_call_int is the compiled side, every call from Python into C through cffi
    (hil_run with the firmware's ticks and the platform, and the setpoint path's
    drive calls; callgrind attributes hil_run's own body to it, the library has no
    debug information); sd_drive_tick the firmware's 20 kHz tick (all legs);
    hil_platform_step_checked the platform dynamics."""
    text = Path(path).read_text(errors="replace")
    m = re.search(r"^(?:summary|totals):\s+(\d+)", text, re.M)
    total = int(m.group(1)) if m else None
    incl = {}
    ann = shutil.which("callgrind_annotate")
    if ann:
        out = subprocess.run([ann, "--inclusive=yes", "--threshold=100", str(path)], capture_output=True,
                             text=True).stdout
        for line in out.splitlines():
            for f in CG_FUNCS:
                n = re.match(r"\s*([\d,]+)", line)
                if f not in incl and n and re.search(r":%s\s" % f, line):
                    incl[f] = int(n.group(1).replace(",", ""))
    return total, incl


def callgrind_figures(scenario="irregular", controller="bppid", plant="ideal", skip=0.5, window=1.0):
    vg = shutil.which("valgrind")
    if vg is None:
        return {"error": "valgrind not installed (make setup installs it)"}
    if not CGMARK_LIB.exists():
        return {"error": "%s not built (make bench builds it)" % CGMARK_LIB}
    keep = REPO / "build" / "bench"
    keep.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="sd-cg-") as tmp:
        out = Path(tmp) / "cg.out"
        cmd = [vg, "--tool=callgrind", "--instr-atstart=no", "--callgrind-out-file=%s" % out,
               sys.executable, "-m", "stilldeck_emu.bench_direct", "--cg-child", "--scenario", scenario,
               "--controller", controller, "--plant", plant, "--cg-skip", str(skip), "--cg-window", str(window)]
        t0 = time.perf_counter()
        p = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            return {"error": "callgrind run failed (%d): %s" % (p.returncode, p.stderr.strip()[-1500:])}
        dumps = sorted(Path(tmp).glob("cg.out.*"))
        if not dumps:
            return {"error": "no callgrind dump of the window (files: %s)" % [f.name for f in Path(tmp).iterdir()]}
        saved = keep / "callgrind.direct.out"
        shutil.copyfile(dumps[0], saved)         # for callgrind_annotate / kcachegrind
        total, incl = _cg_totals(saved)
    if not total:
        return {"error": "no instruction total in the callgrind dump"}
    compiled = incl.get("ffi_call_int")
    tick = incl.get("sd_drive_tick")
    return {"window_s": window, "after_s": skip, "scenario": scenario, "controller": controller, "plant": plant,
            "instr_per_sim_s": round(total / window),
            "compiled_instr_per_sim_s": round(compiled / window) if compiled else None,
            "compiled_share": round(compiled / total, 3) if compiled else None,
            "python_side_instr_per_sim_s": round((total - compiled) / window) if compiled else None,
            "firmware_tick_instr_per_sim_s": round(tick / window) if tick else None,
            "instr_per_drive_tick": round(tick / (window * 20000 * 6)) if tick else None,
            "platform_instr_per_sim_s": round(incl["hil_platform_step_checked"] / window)
            if "hil_platform_step_checked" in incl else None,
            "valgrind_wall_s": round(wall, 1), "dump": str(saved.relative_to(REPO))}


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m stilldeck_emu.bench_direct", description=__doc__.splitlines()[0])
    ap.add_argument("--durations", default="600,20", help="simulated seconds of the direct runs (default 600,20)")
    ap.add_argument("--scenario", default="irregular")
    ap.add_argument("--controller", default="bppid", choices=("pid", "bppid", "pid-ff"))
    ap.add_argument("--plant", default="ideal", choices=("ideal", "nonideal"),
                    help="plant regime of every figure (default ideal: the paper comparison's, the lead's profile)")
    ap.add_argument("--legs", default="1,2,6", help="leg counts of the kernel figures (default 1,2,6; '' none)")
    ap.add_argument("--legs-duration", type=float, default=20.0, help="simulated seconds per leg figure")
    ap.add_argument("--no-callgrind", action="store_true", help="skip the callgrind count")
    ap.add_argument("--cg-skip", type=float, default=0.5, help="callgrind: simulated s before the window")
    ap.add_argument("--cg-window", type=float, default=1.0, help="callgrind: simulated s counted")
    ap.add_argument("--json", action="store_true", help="print one JSON object only")
    ap.add_argument("--cg-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.cg_child:
        return _cg_child(args)
    try:
        durations = [float(x) for x in args.durations.split(",") if x.strip()]
        legs = [int(x) for x in args.legs.split(",") if x.strip()]
    except ValueError:
        ap.error("--durations and --legs are comma-separated numbers")
    if any(not d > 0 for d in durations) or any(n not in range(1, 7) for n in legs):
        ap.error("durations must be positive, legs 1..6")
    if not (args.cg_skip >= 0 and args.cg_window > 0):
        ap.error("--cg-skip >= 0 and --cg-window > 0")
    out = {"bench": "direct_run", "plant": args.plant, "cpu_count": os.cpu_count(),
           "loadavg_1m_start": round(os.getloadavg()[0], 2), "runs": []}
    say = (lambda *a: None) if args.json else (lambda *a: print(*a, flush=True))
    for d in durations:
        r = direct_run(d, args.plant, args.scenario, args.controller)
        out["runs"].append(r)
        goal = r["goal_incl_startup"]
        say("direct %s/%s %g s (plant %s): x%.1f real time incl. start-up (%.1f s outside the run loop), x%.1f excl.; "
            "CPU x%.1f incl.%s" % (args.scenario, args.controller, d, r["plant"], r["rtf_incl_startup"],
                                    r["outside_loop_wall_s"], r["rtf_excl_startup"], r["cpu_rtf_incl_startup"],
                                    "; goal x%g: %s" % (goal, "met" if r["rtf_incl_startup"] >= goal else "NOT met")
                                    if goal else ""))
    if legs:
        from .bench_legs import legs_bench
        out["legs"] = legs_bench(legs, args.legs_duration, args.plant, args.scenario, args.controller)
        for row in out["legs"]:
            say("legs %d: kernel x%.1f real time (%.2f s wall for %g s), whole loop x%.1f; CPU time: kernel x%.1f "
                "(%.2f us per leg tick), whole loop x%.1f" % (
                    row["legs"], row["kernel_rtf"], row["kernel_wall_s"], row["duration_s"], row["loop_rtf"],
                    row["kernel_cpu_rtf"], row["kernel_cpu_us_per_leg_tick"], row["loop_cpu_rtf"]))
    if not args.no_callgrind:
        say("callgrind: %g s of simulated time after %g s (takes a few minutes) ..." % (args.cg_window, args.cg_skip))
        cg = callgrind_figures(args.scenario, args.controller, args.plant, args.cg_skip, args.cg_window)
        out["callgrind"] = cg
        if "error" in cg:
            say("callgrind: " + cg["error"])
        else:
            say("callgrind: %.3g instructions per simulated second (compiled kernel + drive calls %.3g = %.0f %%, "
                "Python side %.3g)" % (
                cg["instr_per_sim_s"], cg["compiled_instr_per_sim_s"] or 0, 100 * (cg["compiled_share"] or 0),
                cg["python_side_instr_per_sim_s"] or 0))
            say("callgrind: firmware sd_drive_tick %.3g per simulated s (%s per drive tick), platform %.3g" % (
                cg["firmware_tick_instr_per_sim_s"] or 0, cg["instr_per_drive_tick"], cg["platform_instr_per_sim_s"] or 0))
    out["loadavg_1m_end"] = round(os.getloadavg()[0], 2)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
