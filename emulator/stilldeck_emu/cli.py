"""stilldeck-emu: run the HIL emulator, compare controllers, solve the IK.

    stilldeck-emu run --scenario NAME --controller {pid,bppid} [--duration S] [--seed N]
                      [--out DIR] [--json] [--hs M] [--tp S] [--heading DEG] [--speed M/S]
                      [--plant {ideal,nonideal} | --ideal-plant] [--plant-seed N]
    stilldeck-emu compare [--duration S] [--plant ... | --ideal-plant]
    stilldeck-emu ik --pose x,y,z,roll,pitch,yaw [--json]     (mm and degrees)
    stilldeck-emu vessel {bem,convert,show,check}             (vessel_cli.py)
    stilldeck-emu campaign [--rows NAME,...] [--duration S] [--seed N] [--json] [--short]   (campaign.py)
    stilldeck-emu sweep --hs LIST --tp LIST --heading LIST ... --out DIR   (sweep.py, on Dask)
    stilldeck-emu operability RESULTS [--out FILE.png] [--limit heave_mm=20,...] [--scatter FILE.csv]

run and compare take --vessel NAME | --vessel-rao FILE (vessel_cli.py).

The CAN parts (serve, --via-can) come from stilldeck_emu.can_cli when it imports.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

PROG = "stilldeck-emu"

from . import vessel_cli as _vessel_cli  # noqa: E402 - the vessel options and sub-command

try:                                    # the CAN engineer's module; optional
    from . import can_cli as _can_cli
except Exception:                       # noqa: BLE001 - missing or broken: no CAN options
    _can_cli = None


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


if __name__ == "__main__":      # python -m stilldeck_emu.cli: the modules that raise it import the package's
    from stilldeck_emu.cli import CliError  # noqa: F811


def _positive_float(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError("not a number: %r" % text) from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError("must be a positive number of seconds, got %r" % text)
    return v


def _seed(text):
    try:
        v = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError("not an integer: %r" % text) from None
    if v < 0 or v > 0xFFFFFFFF:
        raise argparse.ArgumentTypeError("must be in 0..4294967295, got %r" % text)
    return v


def _finite(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError("not a number: %r" % text) from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError("must be finite, got %r" % text)
    return v


def _pose(text):
    parts = text.split(",")
    if len(parts) != 6:
        raise argparse.ArgumentTypeError(
            "expected six comma-separated numbers x,y,z,roll,pitch,yaw (mm, deg), got %r" % text)
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError("not a number in --pose %r" % text) from None
    if not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError("--pose values must be finite, got %r" % text)
    return vals


def _scenario_names():
    try:
        from .scenarios import SCENARIOS
        return SCENARIOS
    except ImportError:
        return ("regular", "irregular", "regular-noise", "irregular-noise")


# ---- sub-commands ------------------------------------------------------------

def _make_scenario(args, name=None):
    from .scenarios import make_scenario
    name = name or args.scenario
    kw = {}
    for opt, key in (("hs", "hs"), ("tp", "tp"), ("heading", "heading_deg"), ("speed", "speed_mps")):
        v = getattr(args, opt, None)
        # compare runs every case: the sea options shape the irregular ones only
        if v is not None and not (getattr(args, "func", None) is cmd_compare and not name.startswith("irregular")):
            kw[key] = v
    kw.update(_vessel_cli.scenario_kwargs(args, name, only_irregular=getattr(args, "func", None) is cmd_compare))
    try:
        return make_scenario(name, seed=args.seed, sensor=getattr(args, "sensor", "ideal"), **kw)
    except ValueError as e:
        raise CliError(str(e)) from None


def _sim_config(args):
    from .sim import SimConfig
    cfg = SimConfig()
    cfg.plant = plant_config(args)
    if getattr(args, "vbus", None) is not None:
        cfg.vbus_v = args.vbus
    if getattr(args, "adc_noise", None) is not None:
        cfg.adc_noise_counts = args.adc_noise
    if getattr(args, "adc_offset", None) is not None:
        cfg.adc_offset_counts = (args.adc_offset,) * 12
    if getattr(args, "encoder_cpr", None) is not None:
        cfg.encoder_cpr = args.encoder_cpr
    if getattr(args, "coulomb", None) is not None:
        cfg.friction.coulomb_nm = args.coulomb
    if getattr(args, "viscous", None) is not None:
        cfg.friction.viscous_nms = args.viscous
    return cfg


# ---- setpoint regimes and controllers (regimes.py) ----------------------------

def _regime_setup(args, cfg):
    """The SimConfig adjusted for --setpoints, and the setpoint source (None: default)."""
    from . import regimes
    regime = getattr(args, "setpoints", "predictive")
    if regime == "paper" and getattr(args, "sensor", "ideal") != "ideal":
        raise CliError("--setpoints paper uses the true deck pose (the paper's idealisation); "
                       "--sensor %s does not apply to it" % args.sensor)
    return regimes.configure(regime, cfg, keep_vbus=getattr(args, "vbus", None) is not None)


def run_direct(args, scenario_name=None, controller=None, progress=None, with_sim=False):
    """One run by direct calls; returns the RunResult (and the Simulation if
    with_sim). ``envelope_stats`` on it: what the workspace limiter did (see
    _add_envelope); None for the paper regime, which sends the paper's setpoints."""
    from .sim import DirectSetpoints, Simulation
    scen = _make_scenario(args, scenario_name)
    cfg = _sim_config(args)
    src = _regime_setup(args, cfg)
    if src is None:
        src = DirectSetpoints(control_hz=cfg.control_hz, ramp_s=cfg.ramp_s, seed=args.seed,
                              feedforward=cfg.feedforward, lookahead_s=cfg.lookahead_s,
                              envelope_policy=getattr(args, "envelope_policy", "saturate"))
    sim = Simulation(scen, controller or args.controller, seed=args.seed, config=cfg, setpoint_source=src)
    res = sim.run(args.duration, progress=progress)
    env = getattr(src, "envelope", None)
    res.envelope_stats = env.stats() if env is not None else None
    return (res, sim) if with_sim else res


def _check_via_can(args, regimes, controllers):
    """--via-can runs the CAN master's path: not the paper regime (the true pose at
    1 kHz by direct call), not pid-ff (the master would send its velocity offset on
    top of the drive's own feed-forward)."""
    if not getattr(args, "via_can", False):
        return
    if "paper" in regimes:
        raise CliError("--setpoints paper is a direct-call regime (the true deck pose at 1 kHz); "
                       "not available with --via-can")
    if "pid-ff" in controllers:
        raise CliError("--controller pid-ff is not available with --via-can (the CAN master sends "
                       "its own velocity offset)")


def cmd_run(args):
    _check_via_can(args, (args.setpoints,), (args.controller,))
    if getattr(args, "via_can", False):
        if args.out:
            raise CliError("--out is not available with --via-can")
        if getattr(args, "envelope_policy", None) == "off":
            raise CliError("--envelope-policy off is not available with --via-can (the master always limits)")
        d = _can_cli.run_via_can(args)
        _print_run(d, args.json)
        return 0
    if args.out:                        # fail before the run, not after it
        try:
            Path(args.out).mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise CliError("cannot use --out %s: %s" % (args.out, e.strerror or e)) from None
    res = run_direct(args)
    _warn_faults(res)
    d = res.to_json()
    d["envelope"] = res.envelope_stats
    if args.out:
        from . import report
        report.write_run(res, Path(args.out))
    _print_run(d, args.json)
    return 0


def _warn_faults(res):
    if any(res.faults):
        from .fw import FAULT_NAMES
        legs = ["leg %d: %s" % (i + 1, "+".join(n for b, n in FAULT_NAMES.items() if f & b) or hex(f))
                for i, f in enumerate(res.faults) if f]
        print("%s: warning: drive faults latched during %s/%s (%s)" % (PROG, res.scenario, res.controller,
                                                                       ", ".join(legs)), file=sys.stderr)
    if res.range_errors:
        print("%s: warning: %d setpoints rejected outside the soft limits" % (PROG, res.range_errors),
              file=sys.stderr)


def _print_run(d, as_json):
    if as_json:
        print(json.dumps(d))
        return
    print("%s / %s, seed %d, plant %s, %.1f s simulated in %.1f s (realtime x%.1f)" % (
        d["scenario"], d["controller"], d["seed"], d.get("regime", "?"), d["duration_s"], d["wall_s"],
        d["realtime_factor"]))
    pre = d.get("preroll") or {}
    if pre.get("preroll_s"):
        txt = "pre-roll %.1f s before t = 0 (simulated, %.1f s wall): enable %.2f s" % (
            pre["preroll_s"], pre.get("wall_s", 0.0), pre.get("enable_s", 0.0))
        if "homing_s" in pre:
            txt += ", homing %.1f s (legs %.1f .. %.1f mm)" % (pre["homing_s"], pre["stroke_min_mm"],
                                                              pre["stroke_max_mm"])
        if "return_s" in pre:
            txt += ", to mid-stroke %.1f s, ready %.1f s after power-up" % (pre["return_s"], pre["ready_s"])
        if pre.get("homing_error"):
            txt += "; HOMING FAILED: %s" % pre["homing_error"]
        print(txt)
    print("%-10s %12s %12s %12s" % ("", "heave mm", "roll deg", "pitch deg"))
    for key, label in (("rmse", "RMSE"), ("max_abs", "max |err|"), ("uncompensated_rmse", "uncomp RMSE")):
        m = d[key]
        print("%-10s %12.4g %12.4g %12.4g" % (label, m["heave_mm"], m["roll_deg"], m["pitch_deg"]))
    for k in ("bus_load", "latency_ms"):
        if k in d:
            print("%s: %s" % (k, d[k]))
    env = d.get("envelope")
    if env:
        print("envelope (%s): saturated %.2f %% of the cycles, heave given up at most %.1f mm, tilt factor "
              "down to %.2f, safety clips %d" % (env["policy"], 100 * env["saturated_share"],
                                                 env["heave_given_up_max_mm"], env["tilt_scale_min"],
                                                 env["hard_clips"]))


def cmd_compare(args):
    from . import report
    from .regimes import CONTROLLERS
    cases = _scenario_names()
    modes = {"both": ("predictive", "plain"), "all": ("paper", "plain", "predictive")}.get(
        args.setpoints, (args.setpoints,))
    via_can = getattr(args, "via_can", False)
    controllers = args.controllers or (("pid", "bppid") if via_can else CONTROLLERS)
    _check_via_can(args, modes, controllers)
    if not args.no_write:
        # find out now, not after all the runs, that the results cannot be written
        out = Path(args.results).parent
        try:
            (out / "results").mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise CliError("cannot write results to %s: %s" % (args.results, e.strerror or e)) from None
    tables = {}
    for mode in modes:
        results = {}
        for case in cases:
            for ctl in controllers:
                print("running %s / %s, %s setpoints (%g s) ..." % (case, ctl, mode, args.duration),
                      file=sys.stderr)
                ns = argparse.Namespace(**vars(args))
                ns.setpoints = mode
                if getattr(args, "via_can", False):
                    ns.scenario, ns.controller, ns.json, ns.out = case, ctl, True, None
                    results[(case, ctl)] = _can_cli.run_via_can(ns)
                    faults = results[(case, ctl)].get("faults")
                    if faults and any(faults):
                        print("warning: %s / %s over CAN: drive faults %s" % (case, ctl, faults), file=sys.stderr)
                else:
                    results[(case, ctl)] = run_direct(ns, case, ctl)
                    _warn_faults(results[(case, ctl)])
        tables[mode] = results
        print("\n%s setpoints:" % mode)
        print(report.compare_table(results, mode))
    if not args.no_write:
        path = report.write_results(tables, Path(args.results), args)
        print("wrote %s" % path, file=sys.stderr)
    return 0


def cmd_ik(args):
    import numpy as np
    from . import stewart
    x, y, z, r, p, yw = args.pose
    pose = np.array([x / 1e3, y / 1e3, z / 1e3, math.radians(r), math.radians(p), math.radians(yw)])
    legs = stewart.inverse_kinematics(pose)
    try:
        stewart.check_stroke(legs)
    except stewart.StrokeError as e:
        raise CliError("pose unreachable: %s" % e) from None
    mm = [round(float(v) * 1e3, 4) for v in legs]
    if args.json:
        print(json.dumps({"pose": args.pose, "leg_lengths_mm": mm,
                          "stroke_mm": [round(v - stewart.LEG_NEUTRAL_M * 1e3, 4) for v in mm]}))
    else:
        for i, v in enumerate(mm, 1):
            print("leg %d: %9.3f mm  (stroke %+8.3f mm)" % (i, v, v - stewart.LEG_NEUTRAL_M * 1e3))
    return 0


# ---- parser ------------------------------------------------------------------

def _add_sea(p):
    g = p.add_argument_group("sea overrides (irregular cases)")
    g.add_argument("--hs", type=_finite, metavar="M", help="significant wave height, m (default 2.5)")
    g.add_argument("--tp", type=_finite, metavar="S", help="peak period, s (default: the scenario's)")
    g.add_argument("--heading", type=_finite, metavar="DEG", help="encounter angle, deg (default 30)")
    g.add_argument("--speed", type=_finite, metavar="M/S", help="ship speed, m/s (default 0)")


def _add_common(p):
    p.add_argument("--seed", type=_seed, default=0, help="random seed (waves, noise, BP weights); default 0")
    p.add_argument("--sensor", choices=("ideal", "mru"), default="ideal",
                   help="motion sensor model (default ideal, as in the paper)")
    p.add_argument("--vbus", type=_positive_float, metavar="V", default=None,
                   help="DC-bus voltage of the drives, V (default 310)")


def _nonneg_float(text):
    v = _finite(text)
    if v < 0:
        raise argparse.ArgumentTypeError("must be >= 0, got %r" % text)
    return v


def _cpr(text):
    try:
        v = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError("not an integer: %r" % text) from None
    if not 20 <= v <= (1 << 24):
        raise argparse.ArgumentTypeError("must be in 20..16777216 counts per revolution, got %r" % text)
    return v


def _add_plant(p):
    g = p.add_argument_group("plant options")
    g.add_argument("--adc-noise", type=_nonneg_float, metavar="COUNTS",
                   help="Gaussian noise std on each phase-current sample, ADC counts (default 0)")
    g.add_argument("--adc-offset", type=_finite, metavar="COUNTS",
                   help="offset on every phase-current channel, ADC counts (default 0)")
    g.add_argument("--encoder-cpr", type=_cpr, metavar="N",
                   help="encoder counts per motor revolution (default: the drive's, 16384)")
    g.add_argument("--coulomb", type=_nonneg_float, metavar="NM",
                   help="Coulomb friction on each motor shaft, N m (default 0)")
    g.add_argument("--viscous", type=_nonneg_float, metavar="NMS",
                   help="extra viscous friction on each motor shaft, N m s/rad (default 0; B is always on)")


# ---- plant regime (run, compare, serve, --via-can) ------------------------------

def plant_config(args):
    """The PlantConfig the options ask for: --plant / --ideal-plant, --plant-seed.
    Without --plant: DEFAULT_PLANT (the non-ideal plant), except for --setpoints
    paper, the paper's idealisation, which runs on the ideal plant (its figures
    come from an ideal simulated plant); --plant nonideal runs it there too."""
    from .plant import DEFAULT_PLANT, PlantConfig
    name = getattr(args, "plant", None)
    if name is None:
        name = "ideal" if getattr(args, "setpoints", None) == "paper" else DEFAULT_PLANT
    seed = getattr(args, "plant_seed", None)
    return PlantConfig.preset(name, seed=seed)


def add_plant_regime(p):
    from .plant import DEFAULT_PLANT, PLANT_REGIMES
    g = p.add_argument_group("plant regime (docs/emulator.md, \"Plant regimes\")")
    m = g.add_mutually_exclusive_group()
    m.add_argument("--plant", choices=PLANT_REGIMES, default=None,
                   help="ideal: the paper comparison's plant (encoder zero = rotor zero = mid-stroke, exact current "
                   "sensing, no brakes); nonideal: rotor offset, current-sensor offsets and gains, random power-up "
                   "stroke, index, home switch and holding brakes, drawn per leg from the seed; the drives "
                   "calibrate, align and home in a pre-roll before t = 0 (default %s; --setpoints paper: ideal)"
                   % DEFAULT_PLANT)
    m.add_argument("--ideal-plant", dest="plant", action="store_const", const="ideal",
                   help="same as --plant ideal")
    g.add_argument("--plant-seed", type=_seed, default=None, metavar="N",
                   help="seed of the plant's per-leg values (default: --seed)")


def _add_setpoints(p, both=False):
    choices = ("predictive", "plain", "paper") + (("both", "all") if both else ())
    p.add_argument("--setpoints", choices=choices, default="predictive",
                   help="predictive (default): deck motion predicted one CSP cycle ahead plus velocity "
                   "feed-forward; plain: position targets of the latest estimate only, no feed-forward; "
                   "paper: the paper's idealisation -- the TRUE deck pose at the 1 kHz position-loop rate, "
                   "no estimator, prediction or feed-forward, the paper's gains read in revolutions, "
                   "an ideal (380 V) bus (docs/emulator.md, \"Paper regime\")"
                   + ("; both: predictive and plain; all: paper, plain and predictive" if both else ""))


def _controllers(text):
    from .regimes import CONTROLLERS
    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [n for n in names if n not in CONTROLLERS]
    if bad or not names:
        raise argparse.ArgumentTypeError("unknown controller(s) %s; valid: %s"
                                         % (", ".join(bad) or "(none)", ", ".join(CONTROLLERS)))
    return tuple(dict.fromkeys(names))


def _add_envelope(p):
    g = p.add_argument_group("workspace (the master's limiter, stilldeck.workspace)")
    g.add_argument("--envelope-policy", choices=("saturate", "neutral", "off"), default="saturate",
                   help="a sea beyond the workspace: saturate (default: the pose is limited, roll and pitch kept, "
                   "heave given up first) or neutral (ramp to mid-stroke and hold: the reduced mode); off: no "
                   "limiter, each leg its compensating stroke (direct path only: the issue-10 reproduction)")


def build_parser():
    parser_class = _can_cli.SignedParser if _can_cli is not None else argparse.ArgumentParser
    ap = parser_class(prog=PROG, description="StillDeck hardware-in-the-loop emulator: "
                                 "six firmware drives, PMSM cylinders, Stewart platform, ship motion.")
    sub = ap.add_subparsers(dest="cmd", metavar="COMMAND")
    sub.required = True

    run = sub.add_parser("run", help="run one scenario with one controller",
                         description="Run one scenario with one position controller and print the "
                         "residual motion of the top platform (RMSE, max |error|, eq. 44).")
    run.add_argument("--scenario", required=True, choices=_scenario_names(), metavar="NAME",
                     help="one of: %s" % ", ".join(_scenario_names()))
    run.add_argument("--controller", required=True, choices=("pid", "bppid", "pid-ff"),
                     help="position-loop controller (pid-ff: the PID with the drive's velocity and "
                     "acceleration feed-forward, the industrial baseline)")
    run.add_argument("--duration", type=_positive_float, default=30.0, metavar="S",
                     help="simulated time, s (default 30)")
    run.add_argument("--out", metavar="DIR", help="write timeseries.csv and PNG plots into DIR")
    run.add_argument("--json", action="store_true", help="print one JSON object")
    _add_common(run)
    _add_setpoints(run)
    _add_plant(run)
    add_plant_regime(run)
    _add_sea(run)
    _vessel_cli.add_vessel_options(run)
    _add_envelope(run)
    run.set_defaults(func=cmd_run)

    cmp_ = sub.add_parser("compare", help="4 cases x PID/BP-PID table beside the paper's",
                          description="Run the four cases with both controllers, print the RMSE table "
                          "beside the paper's (section 4) and write it with plots to docs/results.md.")
    cmp_.add_argument("--duration", type=_positive_float, default=30.0, metavar="S",
                      help="simulated time per run, s (default 30)")
    from .report import DEFAULT_RESULTS
    cmp_.add_argument("--results", default=str(DEFAULT_RESULTS), metavar="PATH",
                      help="markdown file to write; plots go to <dir>/results/ (default %(default)s)")
    cmp_.add_argument("--no-write", action="store_true", help="print the table only")
    cmp_.add_argument("--controllers", type=_controllers, metavar="LIST",
                      help="comma-separated subset of pid,bppid,pid-ff (default all three)")
    _add_common(cmp_)
    _add_setpoints(cmp_, both=True)
    _add_plant(cmp_)
    add_plant_regime(cmp_)
    _add_sea(cmp_)
    _vessel_cli.add_vessel_options(cmp_)
    cmp_.set_defaults(func=cmd_compare)

    ik = sub.add_parser("ik", help="leg lengths for a top-platform pose",
                        description="Inverse kinematics (eq. 2): six leg lengths in mm, leg order 1..6, "
                        "for a pose relative to neutral in the base frame.")
    ik.add_argument("--pose", required=True, type=_pose, metavar="x,y,z,roll,pitch,yaw",
                    help="mm and degrees from neutral, e.g. 0,0,20,1,0,0 or -8,12,-35,0,0,0")
    ik.add_argument("--json", action="store_true", help="print JSON {leg_lengths_mm: [...]}")
    ik.set_defaults(func=cmd_ik)

    _vessel_cli.register(sub)

    from . import campaign
    campaign.register(sub, _positive_float, _seed)

    from . import operability, sweep
    sweep.register(sub, _positive_float)
    operability.register(sub)

    if _can_cli is not None:
        add_plant_regime(_can_cli.register(sub))     # serve
        _can_cli.add_via_can_option(run)
        _can_cli.add_via_can_option(cmp_)
    return ap


def main(argv=None):
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except CliError as e:
        print("%s: error: %s" % (PROG, e), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("%s: interrupted" % PROG, file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 - one clear line instead of a traceback
        from .kernel import KernelMissing
        if isinstance(e, (KernelMissing, FileNotFoundError, OSError, RuntimeError, ValueError)):
            print("%s: error: %s" % (PROG, e), file=sys.stderr)
            return 1
        raise


if __name__ == "__main__":
    sys.exit(main())
