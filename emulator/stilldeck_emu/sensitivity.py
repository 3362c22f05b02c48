"""BP-PID sensitivity: the BP-PID / PID ratio against the network's output scale,
learning rate and momentum (one at a time around the firmware's defaults), and the
gradient / plant-sign forms, in the paper regime and with plain setpoints; and the
fixed-gain PIDs at the corners of the BP-PID's gain box, which show where the
position loop starts to limit-cycle. The long sweep behind docs/bppid-sensitivity.md
(``make sweep-bppid``; not part of make test):

    python -m stilldeck_emu.sensitivity [--duration S] [--jobs N] [--out PATH] [--json]

Each row is one Simulation per case (ideal plant) with the BP-PID so configured,
beside the PID of the same regime and case (the PID does not depend on the
network's settings). The ratio is the paper's (PID - BP-PID) / BP-PID; a row with a
drive fault says so. Besides the RMSE every row has the evidence of a limit cycle:
the top's roll above 10 Hz (RMS) and the share of position-loop periods in which a
leg's speed reference sits at the drive's clamp (the largest of the six legs).
"""
from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from . import regimes
from .report import DIRS, _fault_names, ratio

Q16 = 65536
CASES = ("regular", "irregular", "irregular-noise")
REGIMES = ("paper", "plain")
PID_GAINS = {"kp": 225.0, "ki": 37.5, "kd": 7.5}   # the firmware's PID (section 4.1)
# output scales as multiples of the PID's (Kp, Ki, Kd); the firmware's default is (1.5, 1.5, 1)
SCALES = ((1.0, 1.0, 1.0), (1.5, 1.5, 1.5), (2.0, 2.0, 1.0), (2.0, 2.0, 2.0))
ETAS = (0.01, 0.03, 0.3)               # 0.1: default
ALPHAS = (0.0, 0.6, 0.9)               # 0.3: default
# (bp_grad, bp_sign): (0, 0) default, (1, 1) the paper's. (0, 1), the consistent gradient
# with the paper's sign, unlearned Kp to 0 and tripped four legs on following error in
# the paper regime's regular case (20 s, seed 0); the drive rejects it.
FORMS = ((1, 1), (1, 0))
# fixed-gain PIDs (multiples of the PID's Kp, Ki, Kd), plain setpoints, irregular case:
# the corners of the gain boxes above
CORNERS = ((1.0, 1.0, 1.0), (1.5, 1.5, 1.0), (2.0, 1.0, 1.0), (1.0, 1.0, 2.0), (1.5, 1.5, 1.5),
           (2.0, 2.0, 2.0))
D_FILTER_S = 0.020                     # the firmware's pid_d_filter_us
HF_HZ = 10.0
DEFAULT_RESULTS = Path(__file__).resolve().parents[2] / "docs" / "bppid-sensitivity.md"


def _sc(s):
    return "%g, %g, %g" % s


def rows_to_run():
    """(label, overrides) of every BP-PID row."""
    out = [("default (scales 1.5, 1.5, 1 x PID, eta 0.1, momentum 0.3, consistent gradient, sign +1)", {})]
    out += [("output scales %s x PID%s" % (_sc(s), " (the former default)" if s == (2.0, 2.0, 2.0) else ""),
             {"scale": s}) for s in SCALES]
    out += [("learning rate %g" % e, {"eta": e}) for e in ETAS]
    out += [("momentum %g" % a, {"alpha": a}) for a in ALPHAS]
    names = {(1, 1): "the paper's form (increments, sgn(dy du))", (1, 0): "paper's gradient, sign +1"}
    out += [("form: " + names[f], {"grad": f[0], "sign": f[1]}) for f in FORMS]
    return out


def hf_rms(res, col=1, f_hz=HF_HZ):
    """RMS of the top's motion (col 1: roll) above f_hz over the metric window."""
    w = res.window()
    x = res.top[w, col] - np.mean(res.top[w, col])
    dt = float(np.median(np.diff(res.t)))
    spec = np.fft.rfft(x)
    f = np.fft.rfftfreq(len(x), dt)
    spec[f < f_hz] = 0.0
    return float(np.sqrt(np.mean(np.fft.irfft(spec, len(x)) ** 2)))


def _simulate(case, controller, regime, duration, seed, opts, on_chunk):
    """One Simulation (ideal plant) of the regime with opts applied; returns the
    Simulation's RunResult with its drive_configs attached."""
    from . import fw as fwmod
    from .plant import PlantConfig
    from .scenarios import make_scenario
    from .sim import SimConfig, Simulation
    fw = fwmod.load()
    ffi, lib = fw
    cfg = SimConfig(plant=PlantConfig.preset("ideal"))
    source = regimes.configure(regime, cfg, fw)
    unit = regimes.PAPER_LOOP_SCALE if regime == "paper" else 1.0
    opts = opts or {}
    ov = dict(cfg.config_overrides)
    if "scale" in opts:
        for f, k, s in zip(("bp_kp_scale_q16", "bp_ki_scale_q16", "bp_kd_scale_q16"), ("kp", "ki", "kd"),
                           opts["scale"]):
            ov[f] = int(round(PID_GAINS[k] * s * unit * Q16))
    if "gains" in opts:                # a fixed-gain PID
        for f, k, s in zip(("pid_kp_q16", "pid_ki_q16", "pid_kd_q16"), ("kp", "ki", "kd"), opts["gains"]):
            ov[f] = int(round(PID_GAINS[k] * s * unit * Q16))
    if "eta" in opts:
        ov["bp_eta_q16"] = int(round(opts["eta"] * Q16))
    if "alpha" in opts:
        ov["bp_alpha_q16"] = int(round(opts["alpha"] * Q16))
    if "grad" in opts:
        ov["bp_grad"], ov["bp_sign"] = opts["grad"], opts["sign"]
    cfg.config_overrides = ov
    sim = Simulation(make_scenario(case, seed=seed), controller, seed=seed, config=cfg,
                     setpoint_source=source, fw=fw, on_chunk=on_chunk)
    res = sim.run(duration, progress=False)
    res.drive_configs = sim.drive_configs
    return res


def _run(args):
    """One run: (case, controller, regime, duration, seed, opts) -> JSON summary."""
    case, controller, regime, duration, seed, opts = args
    from . import fw as fwmod
    ffi, lib = fwmod.load()
    sig = ffi.new("sd_signals_t *")
    clamp = {"n": 0, "hits": np.zeros(6)}

    def on_chunk(sim, t):
        clamp["n"] += 1
        for i, d in enumerate(sim.drives):
            lib.sd_drive_signals(d, sig)
            if abs(sig.speed_ref_mrad_s) >= sim.drive_configs[i].speed_max_mrad_s:
                clamp["hits"][i] += 1

    res = _simulate(case, controller, regime, duration, seed, opts, on_chunk)
    d = res.to_json()
    d["kp_range"] = [float(res.gains[:, 0].min()), float(res.gains[:, 0].max())]
    d["kd_range"] = [float(res.gains[:, 2].min()), float(res.gains[:, 2].max())]
    d["roll_hf_deg"] = hf_rms(res)
    d["clamp_share"] = float(clamp["hits"].max() / max(clamp["n"], 1))
    return d


def leg_report(case, regime, controller="bppid", duration=30.0, seed=0, opts=None):
    """Per-leg figures of one run (the evidence behind docs/emulator.md, "BP-PID"):
    position error RMS, peak speed reference and speed, share of 5 ms periods at the
    speed clamp, the gains' ranges over the run after 2 s and their final values;
    and the top's roll/pitch RMS, their share above 10 Hz and the peak frequency there."""
    from . import fw as fwmod
    ffi, lib = fwmod.load()
    rec = []
    sig = ffi.new("sd_signals_t *")

    def on_chunk(sim, t):
        row = [t]
        for d in sim.drives:
            lib.sd_drive_signals(d, sig)
            row += [sig.pos_ref_um - sig.pos_act_um, sig.speed_ref_mrad_s / 1e3, sig.speed_act_mrad_s / 1e3,
                    sig.kp_q16 / Q16, sig.ki_q16 / Q16, sig.kd_q16 / Q16]
        rec.append(row)

    res = _simulate(case, controller, regime, duration, seed, opts, on_chunk)
    rec = np.array(rec)
    w = rec[:, 0] >= res.metric_start_s
    clamp = res.drive_configs[0].speed_max_mrad_s / 1e3
    legs = []
    for i in range(6):
        c = rec[w, 1 + 6 * i:7 + 6 * i]
        legs.append({"leg": i + 1, "err_rms_um": float(np.sqrt(np.mean(c[:, 0] ** 2))),
                     "speed_ref_max": float(np.abs(c[:, 1]).max()), "speed_max": float(np.abs(c[:, 2]).max()),
                     "clamp_share": float(np.mean(np.abs(c[:, 1]) >= clamp - 1e-3)),
                     "kp": [float(c[:, 3].min()), float(c[:, 3].max()), float(c[-1, 3])],
                     "ki": [float(c[:, 4].min()), float(c[:, 4].max()), float(c[-1, 4])],
                     "kd": [float(c[:, 5].min()), float(c[:, 5].max()), float(c[-1, 5])]})
    top = {}
    wt = res.window()
    for col, name in ((0, "heave_mm"), (1, "roll_deg"), (2, "pitch_deg")):
        x = res.top[wt, col] - np.mean(res.top[wt, col])
        f = np.fft.rfftfreq(len(x), float(np.median(np.diff(res.t))))
        p = np.abs(np.fft.rfft(x)) ** 2
        hf = f >= HF_HZ
        top[name] = {"rms": res.to_json()["rmse"][name], "share_above_10hz": float(p[hf].sum() / p.sum()),
                     "peak_above_10hz_hz": float(f[hf][np.argmax(p[hf])])}
    return {"case": case, "regime": regime, "controller": controller, "duration_s": duration,
            "opts": opts or {}, "faults": res.to_json()["faults"], "legs": legs, "top": top}


def sweep(duration=20.0, seed=0, regimes_=REGIMES, cases=CASES, jobs=1, progress=True):
    jobs_list = []
    for regime in regimes_:
        for case in cases:
            jobs_list.append((case, "pid", regime, duration, seed, None))
            jobs_list += [(case, "bppid", regime, duration, seed, opts) for _, opts in rows_to_run()]
    jobs_list += [("irregular", "pid", "plain", duration, seed, {"gains": g}) for g in CORNERS]
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as ex:
            out = []
            for i, r in enumerate(ex.map(_run, jobs_list)):
                out.append(r)
                if progress:
                    print("run %d / %d done" % (i + 1, len(jobs_list)), file=sys.stderr)
    else:
        out = []
        for i, a in enumerate(jobs_list):
            out.append(_run(a))
            if progress:
                print("run %d / %d done" % (i + 1, len(jobs_list)), file=sys.stderr)
    runs = dict(zip(range(len(jobs_list)), out))
    table, corners, k = [], [], 0
    for regime in regimes_:
        for case in cases:
            pid = runs[k]
            k += 1
            for label, opts in rows_to_run():
                bp = runs[k]
                k += 1
                table.append({"regime": regime, "case": case, "setting": label, "opts": opts,
                              "pid": pid["rmse"], "bppid": bp["rmse"],
                              "ratio": {key: ratio(pid["rmse"][key], bp["rmse"][key]) for key, _, _ in DIRS},
                              "faults": bp["faults"], "pid_faults": pid["faults"], "kp_range": bp["kp_range"],
                              "kd_range": bp["kd_range"], "roll_hf_deg": bp["roll_hf_deg"],
                              "clamp_share": bp["clamp_share"], "pid_roll_hf_deg": pid["roll_hf_deg"]})
    for g in CORNERS:
        r = runs[k]
        k += 1
        corners.append({"gains": g, "rmse": r["rmse"], "faults": r["faults"], "roll_hf_deg": r["roll_hf_deg"],
                        "clamp_share": r["clamp_share"]})
    return table, corners


def _faults_txt(f):
    return "none" if not any(f) else ", ".join("leg %d: %s" % (i + 1, _fault_names(b)) for i, b in enumerate(f) if b)


def to_markdown(table, corners, duration, seed, cmd_args=""):
    lines = ["# BP-PID sensitivity", "",
             "Generated by `make sweep-bppid` (`python -m stilldeck_emu.sensitivity --duration %g%s%s`); "
             "do not edit by hand." % (duration, " --seed %d" % seed if seed else "", cmd_args), "",
             "BP-PID / PID in two regimes (docs/emulator.md: paper = the paper's idealisation, plain = "
             "the master's plain setpoints), ideal plant, one setting changed at a time from the firmware's "
             "defaults. ratio = (PID - BP-PID) / BP-PID per direction (positive: BP-PID better). Output "
             "scales: Kp, Ki, Kd = g x scale with g in (0, 1), so the scales bound the gains (in the paper "
             "regime, of the PID's gains read in revolutions). Kp, Kd range: leg 1, over the run. "
             "roll > %g Hz: RMS of the top's roll above %g Hz (a limit cycle of the position loop shows "
             "there; the PID's is in the note under each table). at clamp: share of the setpoint periods (5 ms; 1 ms in the paper regime) in which a "
             "leg's speed reference sits at the drive's clamp (largest leg)." % (HF_HZ, HF_HZ), ""]
    for regime in dict.fromkeys(r["regime"] for r in table):
        lines += ["## %s setpoints" % regime.capitalize(), "",
                  "| case | setting | BP-PID heave mm | PID heave mm | ratio heave | ratio roll | ratio pitch "
                  "| Kp range | Kd range | roll > %g Hz deg | at clamp | drive faults |" % HF_HZ,
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in (r for r in table if r["regime"] == regime):
            lines.append("| %s | %s | %.4g | %.4g | %.3g | %.3g | %.3g | %.0f..%.0f | %.2f..%.2f | %.2g | %.1f %% | %s |" % (
                r["case"], r["setting"], r["bppid"]["heave_mm"], r["pid"]["heave_mm"],
                r["ratio"]["heave_mm"], r["ratio"]["roll_deg"], r["ratio"]["pitch_deg"],
                r["kp_range"][0], r["kp_range"][1], r["kd_range"][0], r["kd_range"][1],
                r["roll_hf_deg"], 100 * r["clamp_share"], _faults_txt(r["faults"])))
        lines += ["", "PID roll > %g Hz: %s." % (HF_HZ, ", ".join(
            "%s %.2g deg" % (r["case"], r["pid_roll_hf_deg"]) for r in table
            if r["regime"] == regime and r["opts"] == {})), ""]
    if corners:
        lines += ["## Fixed-gain PIDs at the corners of the gain box", "",
                  "Plain setpoints, irregular case, a PID with fixed gains (multiples of 225 / 37.5 / 7.5). "
                  "K_hf = Kp + Kd / %g s: the position loop's gain above the derivative filter's corner "
                  "(%.0f rad/s), against the speed loop's 100 Hz (628 rad/s)." % (D_FILTER_S, 1 / D_FILTER_S), "",
                  "| Kp, Ki, Kd x PID | K_hf 1/s | heave mm | roll deg | pitch deg | roll > %g Hz deg | at clamp | drive faults |" % HF_HZ,
                  "|---|---|---|---|---|---|---|---|"]
        for c in corners:
            g = c["gains"]
            khf = PID_GAINS["kp"] * g[0] + PID_GAINS["kd"] * g[2] / D_FILTER_S
            lines.append("| %s | %.0f | %.4g | %.4g | %.4g | %.2g | %.1f %% | %s |" % (
                _sc(g), khf, c["rmse"]["heave_mm"], c["rmse"]["roll_deg"], c["rmse"]["pitch_deg"],
                c["roll_hf_deg"], 100 * c["clamp_share"], _faults_txt(c["faults"])))
        lines.append("")
    worse = [r for r in table if any(v < 0 for v in r["ratio"].values())]
    trips = [r for r in table if any(r["faults"])]
    lines += ["## Reading it", "",
              "* With the known plant sign the gradient of Kp and Ki (e x e, e x T e) is never negative: "
              "the network drives Kp to its output scale within seconds and keeps it there (the Kp range "
              "column). So the ratio follows the output scales -- a PID with gains up to the scales -- "
              "and hardly the learning rate or the momentum.",
              "* The scales must keep that corner a stable loop. The corner table shows where it stops "
              "being one: from K_hf ~ 800 1/s the position loop limit-cycles at 50-60 Hz against the "
              "100 Hz speed loop (roll > 10 Hz, legs at the speed clamp); the PID's own 600 1/s is "
              "stable. In the paper regime the gains are 2 pi smaller and every row is far from it; with "
              "plain setpoints the former default (2 x all three, K_hf 1200 1/s) limit-cycles, which the "
              "large lag residual of the regular case hides and the small irregular roll residual does "
              "not. The default (1.5, 1.5, 1 x the PID's) keeps the corner at 712 1/s.",
              "* Learning rate 0.01 in the paper regime's regular case tripped leg 3 on following error "
              "(4.2 s): its Kp swung between 0.01 and its bound 53.7 within 250 ms, the network's outputs "
              "saturating with the sign of the error (errors of several rad there, against E_N = 1 rad); "
              "with scales 2 x (the former default) the same rate does not trip, with 1.5 x all three it "
              "does. A network that can take Kp to ~0 opens the loop; a floor on the gains is the open "
              "fix (not made).",
              "* Output scales 1 x PID: the gains can only be at or below the PID's (g < 1), so BP-PID is "
              "at best the PID; rows a few % worse than PID are that bound, not a fault.",
              "* The paper's gradient (the increments de, dd) is ~100x weaker than the implemented "
              "law's (e, d): the gains hardly move (Kp range), and with the paper's flipping sign they "
              "wander either way.",
              "* The consistent gradient with the paper's sign (not in the table) unlearned Kp to 0 and "
              "tripped four legs on following error (paper regime, regular, 20 s); the drive rejects "
              "that combination (SD_ERR_PARAM, SDO abort on 0x2002:8).", ""]
    lines += ["## Summary", "",
              "* Rows where BP-PID has a higher RMSE than PID in some direction: %d of %d%s." % (
                  len(worse), len(table), "" if not worse else " (" + "; ".join(
                      "%s/%s %s" % (r["regime"], r["case"], r["setting"]) for r in worse) + ")"),
              "* Rows with a drive fault: %d%s." % (len(trips), "" if not trips else " (" + "; ".join(
                  "%s/%s %s" % (r["regime"], r["case"], r["setting"]) for r in trips) + ")"), ""]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m stilldeck_emu.sensitivity", description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated time per run, s (default 20)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1, help="runs in parallel processes (default 1)")
    ap.add_argument("--out", default=str(DEFAULT_RESULTS), help="markdown file (default %(default)s)")
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON lines")
    ap.add_argument("--legs", nargs=2, metavar=("CASE", "REGIME"),
                    help="instead of the sweep: per-leg figures of one run (JSON), e.g. irregular plain")
    ap.add_argument("--controller", default="bppid", choices=("pid", "bppid"), help="with --legs")
    ap.add_argument("--scales", type=float, nargs=3, metavar=("KP", "KI", "KD"),
                    help="with --legs: BP-PID output scales (bppid) or fixed gains (pid), x the PID's")
    args = ap.parse_args(argv)
    if not args.duration > 0:
        print("error: --duration must be positive", file=sys.stderr)
        return 2
    if args.jobs < 1:
        print("error: --jobs must be at least 1", file=sys.stderr)
        return 2
    if args.legs:
        from .scenarios import SCENARIOS
        case, regime = args.legs
        if case not in SCENARIOS or regime not in regimes.REGIMES:
            print("error: --legs CASE REGIME: case one of %s, regime one of %s" % (
                ", ".join(SCENARIOS), ", ".join(regimes.REGIMES)), file=sys.stderr)
            return 2
        opts = None
        if args.scales:
            opts = {("scale" if args.controller == "bppid" else "gains"): tuple(args.scales)}
        print(json.dumps(leg_report(case, regime, args.controller, args.duration, args.seed, opts), indent=1))
        return 0
    table, corners = sweep(args.duration, args.seed, jobs=args.jobs)
    if args.json:
        for r in table + corners:
            print(json.dumps(r))
    md = to_markdown(table, corners, args.duration, args.seed)
    if not args.json:
        print(md)
    if not args.no_write:
        Path(args.out).write_text(md)
        print("wrote %s" % args.out, file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
