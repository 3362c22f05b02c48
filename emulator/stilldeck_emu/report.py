"""Time series, plots (figures 7-21 of the paper, our runs) and the comparison table.

The paper's numbers below are from Li et al. 2024, J. Mar. Sci. Eng. 12(12) 2160,
section 4 (RMSE of the top platform's residual motion), as cleaned up in
/work/shared/reference/README.md.
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from .kernel import REPO

DEFAULT_RESULTS = REPO / "docs" / "results.md"

DIRS = (("heave_mm", "heave", "mm"), ("roll_deg", "roll", "deg"), ("pitch_deg", "pitch", "deg"))

# Li et al. 2024, section 4: RMSE (heave mm, roll deg, pitch deg) for PID and BP-PID.
PAPER_RMSE = {
    "regular": {"pid": (4.009, 0.1415, 0.1331), "bppid": (0.2586, 3.8549e-4, 1.7209e-4)},
    "irregular": {"pid": (0.85, 0.0283, 0.045), "bppid": (0.1123, 0.0241, 0.035)},
    "regular-noise": {"pid": (3.87, 0.2023, 0.2183), "bppid": (0.2821, 0.1699, 0.17)},
    "irregular-noise": {"pid": (0.7846, 0.0741, 0.0686), "bppid": (0.1108, 0.0714, 0.0651)},
}


def ratio(pid, bp):
    """The paper's "reduces the deviation by N times": (PID - BP-PID) / BP-PID."""
    return (pid - bp) / bp if bp > 0 else float("inf")


# ---- one run -----------------------------------------------------------------

def write_run(res, out: Path):
    """timeseries.csv (control rate) and PNG plots into out/."""
    out.mkdir(parents=True, exist_ok=True)
    # CSV at the control rate: pick the 1 kHz log rows nearest the control instants
    idx = np.searchsorted(res.t, res.t_ctl - 1e-9).clip(0, len(res.t) - 1)
    with open(out / "timeseries.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "wave_elevation_m", "deck_heave_mm", "deck_roll_deg", "deck_pitch_deg",
                    "top_heave_mm", "top_roll_deg", "top_pitch_deg"]
                   + ["leg%d_mm" % i for i in range(1, 7)] + ["kp1", "ki1", "kd1"])
        for j, i in enumerate(idx):
            w.writerow(["%.4f" % res.t[i], "%.5f" % res.wave[i]]
                       + ["%.5f" % v for v in res.deck[i]] + ["%.6f" % v for v in res.top[i]]
                       + ["%.4f" % v for v in res.legs_mm[i]] + ["%.5f" % v for v in res.gains[j]])
    plot_deviation({res.controller: res}, out / "deviation.png",
                   "%s, %s" % (res.scenario, res.controller))
    plot_gains(res, out / "gains.png")
    plot_legs(res, out / "legs.png")


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _decimated(mask, max_points=6000):
    """Indices of the True entries of mask, thinned to at most max_points (plots only)."""
    idx = np.flatnonzero(mask)
    step = max(1, len(idx) // max_points)
    return idx[::step]


COLORS = {"pid": "tab:red", "bppid": "tab:blue", "pid-ff": "tab:green"}
LABELS = {"pid": "PID", "bppid": "BP-PID", "pid-ff": "PID+FF"}


def readable_window_s(scenario: str) -> float:
    """A few wave periods: 3 x 2.1 s (regular cases), 3 x ~8 s (irregular)."""
    return 6.3 if scenario.startswith("regular") else 25.0


def plot_deviation(runs: dict, path: Path, title: str):
    """Figures 8-10 style, per direction: the top platform's motion without
    compensation (grey, right axis) and the residual with each controller;
    left the whole run after the ramp-in, right the last few wave periods."""
    plt = _plt()
    fig, axes = plt.subplots(3, 2, figsize=(14, 8), sharex="col", gridspec_kw={"width_ratios": [3, 2]})
    any_run = next(iter(runs.values()))
    win = any_run.window()
    t_end = float(any_run.t[-1])
    t_win = max(float(any_run.metric_start_s), t_end - readable_window_s(any_run.scenario))
    for col, mask in enumerate((win, win & (any_run.t >= t_win))):
        w = _decimated(mask)
        for k, (key, name, unit) in enumerate(DIRS):
            ax = axes[k, col]
            ax2 = ax.twinx()
            ax2.plot(any_run.t[w], any_run.uncomp[w, k], color="0.6", lw=0.8, label="no compensation")
            if col == 1:
                ax2.set_ylabel("uncompensated %s [%s]" % (name, unit), color="0.4")
            for ctl, r in runs.items():
                ww = _decimated(mask if r is any_run else (r.window() & (r.t >= (t_win if col else 0))))
                ax.plot(r.t[ww], r.top[ww, k], color=COLORS.get(ctl), lw=0.8, label=LABELS.get(ctl, ctl))
            if col == 0:
                ax.set_ylabel("residual %s [%s]" % (name, unit))
            ax.grid(alpha=0.3)
            if k == 0:
                h1, l1 = ax.get_legend_handles_labels()
                h2, l2 = ax2.get_legend_handles_labels()
                ax.legend(h1 + h2, l1 + l2, loc="upper right", fontsize=8)
                ax.set_title("whole run" if col == 0 else "last %.0f s" % (t_end - t_win), fontsize=9)
    for col in range(2):
        axes[-1, col].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_gains(res, path: Path):
    """Figures 7/12 style: leg 1's position-loop gains over time."""
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(8, 6), sharex=True)
    for k, name in enumerate(("Kp", "Ki", "Kd")):
        axes[k].plot(res.t_ctl, res.gains[:, k], lw=0.9)
        axes[k].set_ylabel(name)
        axes[k].grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("leg 1 position-loop gains, %s, %s" % (res.scenario, res.controller))
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_legs(res, path: Path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    for i in range(6):
        ax.plot(res.t, res.legs_mm[:, i], lw=0.8, label="leg %d" % (i + 1))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("leg length [mm]")
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


# ---- comparison --------------------------------------------------------------

def _metrics(r):
    return r if isinstance(r, dict) else r.to_json()


def _cases_and_controllers(results):
    cases, ctls = [], []
    for (case, ctl) in results:
        if case not in cases:
            cases.append(case)
        if ctl not in ctls:
            ctls.append(ctl)
    return cases, ctls


def compare_rows(results, regime="predictive"):
    """One row per case and direction: each controller's RMSE and max |error|, the
    ratios BP-PID against PID and against PID+FF (the paper's "N times",
    (other - BP-PID) / BP-PID; negative: BP-PID worse), and -- in the paper regime
    only -- the paper's figures beside them."""
    cases, ctls = _cases_and_controllers(results)
    rows = []
    for case in cases:
        m = {ctl: _metrics(results[(case, ctl)]) for ctl in ctls if (case, ctl) in results}
        first = next(iter(m.values()))
        for k, (key, name, unit) in enumerate(DIRS):
            row = {"case": case, "direction": "%s [%s]" % (name, unit), "key": key,
                   "uncomp": first["uncompensated_rmse"][key]}
            for ctl, d in m.items():
                row[ctl] = d["rmse"][key]
                row[ctl + "_max"] = d["max_abs"][key]
            if "bppid" in m and "pid" in m:
                row["ratio"] = ratio(row["pid"], row["bppid"])
            if "bppid" in m and "pid-ff" in m:
                row["ratio_ff"] = ratio(row["pid-ff"], row["bppid"])
            if regime == "paper" and case in PAPER_RMSE:
                p_pid, p_bp = PAPER_RMSE[case]["pid"][k], PAPER_RMSE[case]["bppid"][k]
                row.update(paper_pid=p_pid, paper_bppid=p_bp, paper_ratio=ratio(p_pid, p_bp))
                if "pid" in m:
                    row["pid_vs_paper"] = row["pid"] / p_pid
            rows.append(row)
    return rows


def _columns(results, regime):
    _, ctls = _cases_and_controllers(results)
    cols = [("case", "case"), ("direction", "direction"), ("uncomp", "uncomp RMSE")]
    cols += [(c, LABELS.get(c, c) + " RMSE") for c in ctls]
    if "pid" in ctls and "bppid" in ctls:
        cols.append(("ratio", "ratio vs PID"))
    if "pid-ff" in ctls and "bppid" in ctls:
        cols.append(("ratio_ff", "ratio vs PID+FF"))
    if regime == "paper":
        cols += [("paper_pid", "paper PID"), ("paper_bppid", "paper BP-PID"), ("paper_ratio", "paper ratio")]
        if "pid" in ctls:
            cols.append(("pid_vs_paper", "PID / paper PID"))
    return cols


def _fmt(v):
    if v is None:
        return "-"
    if v == float("inf"):
        return "inf"
    return "%.4g" % v


def plant_regimes(results):
    """The plant regime labels of the runs (PlantConfig.label(): ideal, ...), in order of
    first appearance. (Not the setpoint regime -- paper, plain, predictive -- of the tables.)"""
    out = []
    for r in results.values():
        g = r.get("regime", "?") if isinstance(r, dict) else getattr(r, "regime", "?")
        if g not in out:
            out.append(g)
    return out


def plant_regime_note(results):
    """One line naming the plant regime; says so when it is not the ideal plant
    the paper's figures are compared with."""
    g = plant_regimes(results)
    note = "plant regime: %s" % ", ".join(g)
    if g != ["ideal"]:
        note += (" -- not the ideal plant: the paper's figures (an ideal simulated plant) are "
                 "printed beside these runs for reference only")
    return note


def compare_table(results, regime="predictive"):
    """Plain-text table of compare_rows (ratios as the paper's 'N times')."""
    cols = _columns(results, regime)
    cells = [tuple(h for _, h in cols)] + [tuple(r[k] if isinstance(r.get(k), str) else _fmt(r.get(k))
                                                 for k, _ in cols) for r in compare_rows(results, regime)]
    width = [max(len(c[i]) for c in cells) for i in range(len(cols))]
    lines = ["  ".join(c[i].ljust(width[i]) for i in range(len(cols))) for c in cells]
    lines.insert(1, "  ".join("-" * w for w in width))
    return "\n".join([plant_regime_note(results)] + lines)


def _md_table(results, regime):
    cols = _columns(results, regime)
    _, ctls = _cases_and_controllers(results)
    cols_max = [(c + "_max", LABELS.get(c, c) + " max") for c in ctls]
    lines = ["| " + " | ".join(h for _, h in cols + cols_max) + " |",
             "|" + "---|" * (len(cols) + len(cols_max))]
    for r in compare_rows(results, regime):
        lines.append("| " + " | ".join(r[k] if isinstance(r.get(k), str) else _fmt(r.get(k))
                                         for k, _ in cols + cols_max) + " |")
    return lines


REGIME_TEXT = {
    "paper": "**The paper's idealisation** (Li et al. 2024, sections 3-4), not a system that "
             "could be built: the TRUE deck pose (an oracle input, as the paper's Simulink "
             "Transform Sensor) sampled at the 1 kHz position-loop rate, inverse kinematics, "
             "leg targets stepped into the drives; no estimator, no prediction, no feed-forward "
             "from the master, no CSP hold. Noise cases: the case's sensor through the online "
             "estimator for the present instant (the noise stepped in unfiltered trips the drives). "
             "The paper's gains read as acting on revolutions (all gains / 2 pi; "
             "docs/emulator.md, \"Paper regime\"), an ideal voltage source (380 V bus: no leg "
             "reaches the voltage limit, peak use in the run table). The only table with the "
             "paper's figures beside ours.",
    "plain": "Plain setpoints: the deck estimator's latest estimate, inverse kinematics, CSP "
             "targets every 5 ms; no prediction and no velocity feed-forward from the master, "
             "so the position loop does the tracking. 310 V bus.",
    "predictive": "Predictive setpoints (the shipped path): the deck motion predicted one CSP "
                  "cycle (5 ms) ahead by the deck estimator, CSP targets plus the master's "
                  "velocity feed-forward. 310 V bus.",
}


def _fault_names(bits):
    from .fw import FAULT_NAMES
    return "+".join(n for b, n in FAULT_NAMES.items() if bits & b) or hex(bits)


def _verdict(rows, regime):
    """Where BP-PID beats PID and PID+FF in this regime, and by how much (heave)."""
    out = []
    for other, label in (("pid", "PID"), ("pid-ff", "PID+FF")):
        rr = [r for r in rows if other in r and "bppid" in r]
        if not rr:
            continue
        wins = [r for r in rr if r["bppid"] < r[other]]
        heave = ", ".join("%s %+.0f %%" % (r["case"], 100.0 * (r["bppid"] / r[other] - 1.0))
                          for r in rr if r["key"] == "heave_mm")
        out.append("* %s: BP-PID has the lower RMSE than %s in %d of %d rows; heave, BP-PID against %s: %s."
                   % (regime.capitalize(), label, len(wins), len(rr), label, heave))
    return out


NOTES = [
    "## Reading the tables", "",
    "* Only the paper-regime table has the paper's figures beside it; the other two regimes are "
    "this system's own setpoint paths and are not the paper's experiment.",
    "* Why our figures differ from the paper's: the loop stiffness and the setpoint path, not "
    "friction (the plant here has none by default, the paper's model none either). Read in "
    "radians the paper's PID gains give a tracking lag of ~5 ms and a regular-heave RMSE 6x below "
    "the paper's; read in revolutions (the paper regime) ~28 ms, within 10 % of the paper's regular "
    "case. Plain and predictive setpoints use the firmware's gains in radians (the stiff loop), and "
    "predictive setpoints add the prediction and the velocity feed-forward, which leave the "
    "position loop little to correct: there the residual is set by the 310 V voltage limit "
    "(regular), the deck estimator (noise cases) or is already at the micrometre level.",
    "* The paper's own BP-PID figures fail a consistency check that its PID figures pass. A residual "
    "set by a tracking lag tau scales with the deck motion: the paper's PID heave / roll error "
    "ratio is 4.009 mm / 0.1415 deg = 28 mm/deg for a 60 mm / 2 deg motion (30 mm/deg), i.e. both "
    "directions see the same ~30 ms lag. Its BP-PID regular figures, 0.2586 mm heave against "
    "3.85e-4 deg roll (671 mm/deg), would need a roll lag about 22x shorter than the heave lag "
    "(0.1 ms against 2 ms) on the same six legs, where roll and heave are only different "
    "combinations of the same leg motions: the 366x and 772x roll and pitch ratios are not what "
    "six identical position loops can produce.",
    "* BP-PID against PID: with the known plant sign the network raises Kp to its output scale "
    "(1.5x the PID's; Ki 1.5x, Kd 1x) within seconds and keeps it there (the gain plots; "
    "docs/bppid-sensitivity.md), so it behaves as a PID with up to those gains: less lag-set "
    "residual where the loop tracks (paper and plain regimes), level where the prediction and "
    "feed-forward leave the loop nothing to track (predictive). The scales are the largest whose "
    "corner is a stable loop: with 2x the PID's (the former default) the loop limit-cycled at "
    "50-60 Hz with plain setpoints, 4.6x the PID's roll residual in the irregular case "
    "(docs/emulator.md, \"BP-PID\").",
    "* PID+FF is what an industrial servo drive offers out of the box: the same PID plus the speed "
    "and acceleration of its own reference fed forward (firmware/core/ff.h). It removes the "
    "tracking lag that the position gains set, which BP-PID's learning can only shorten by raising "
    "the gains: it beats BP-PID in every row of the paper and plain regimes (by 1-15x), and in the "
    "predictive regime, where the master's prediction and velocity offset already remove the lag, "
    "the three are within a few % (PID+FF halves the micrometre-level irregular residual).",
]


def write_results(tables, path: Path, args=None):
    """docs/results.md: one table per regime, the run facts and the plots
    (docs/results/*.png). tables: {regime: {(case, controller): RunResult or dict}}."""
    path = Path(path)
    pdir = path.parent / "results"
    pdir.mkdir(parents=True, exist_ok=True)
    cmd = "stilldeck-emu compare"
    if args is not None:
        cmd += " --duration %g" % args.duration
        if getattr(args, "setpoints", "predictive") != "predictive":
            cmd += " --setpoints %s" % args.setpoints
        if getattr(args, "controllers", None):
            cmd += " --controllers %s" % ",".join(args.controllers)
        if getattr(args, "vbus", None):
            cmd += " --vbus %g" % args.vbus
        if getattr(args, "via_can", False):
            cmd += " --via-can"
        if getattr(args, "seed", 0):
            cmd += " --seed %d" % args.seed
        if getattr(args, "sensor", "ideal") != "ideal":
            cmd += " --sensor %s" % args.sensor
        if getattr(args, "vessel", None) or getattr(args, "vessel_rao", None):
            cmd += " --vessel %s" % args.vessel if args.vessel else " --vessel-rao %s" % args.vessel_rao
        if getattr(args, "plant", None):
            cmd += " --plant %s" % args.plant
    vessel_txt = "irregular cases: vessel %s (docs/ship-motion.md)" % (
        (getattr(args, "vessel", None) or getattr(args, "vessel_rao", None) or "paper, the closed form with "
         "the MSS roll as in the paper") if args is not None else "paper")
    first = next((r for res in tables.values() for r in res.values()), None)
    skip_s = getattr(first, "metric_start_s", None)
    skip_s = 2.0 if skip_s is None else skip_s
    sensor = getattr(args, "sensor", "ideal") if args is not None else "ideal"
    sensor_txt = "ideal sensor as in the paper" if sensor == "ideal" else "%s motion sensor" % sensor
    lines = ["# Results: PID, BP-PID and PID+FF in the emulator", "",
             "Generated by `%s` (`make demo`); do not edit by hand." % cmd, "",
             "RMSE (eq. 44) of the top platform's residual motion in the inertial frame, "
             "from 1 kHz samples after the compensation ramp-in (the first %g s are skipped; "
             "see docs/emulator.md). \"uncomp\" is the top platform riding the deck with the "
             "legs at mid-stroke. ratio = (other - BP-PID) / BP-PID, the paper's \"reduces the "
             "deviation by N times\" (negative: BP-PID worse). Controllers: PID 225 / 37.5 / 7.5, "
             "BP-PID 3-5-3 (eta 0.1, momentum 0.3, output scales 1.5, 1.5, 1x the PID's, the firmware's "
             "gradient and plant-sign defaults), PID+FF the same PID with the drive's velocity and "
             "acceleration feed-forward (docs/emulator.md, \"Regimes and controllers\"). Deck estimator: "
             "the online one (host/stilldeck/estimator.py, identifies the motion from the sensor "
             "samples; docs/ship-motion.md); in the paper regime only in the noise cases, for the "
             "present instant. Sensor: %s, plus the case's noise in the noise cases; %s."
             % (skip_s, sensor_txt, vessel_txt), ""]
    for regime, results in tables.items():
        rows = compare_rows(results, regime)
        lines += ["## %s setpoints" % regime.capitalize(), "", REGIME_TEXT.get(regime, ""), "",
                  "Plant: " + plant_regime_note(results)[len("plant regime: "):] + ".", ""]
        lines += _md_table(results, regime)
        lines += ["", "| case | controller | plant | duration s | wall s | realtime factor | peak voltage use | drive faults |",
                  "|---|---|---|---|---|---|---|---|"]
        for (case, ctl), r in results.items():
            d = _metrics(r)
            faults = r.get("faults") if isinstance(r, dict) else getattr(r, "faults", None)
            ftxt = "none" if not faults or not any(faults) else ", ".join(
                "leg %d: %s" % (i + 1, _fault_names(f)) for i, f in enumerate(faults) if f)
            vuse = d.get("voltage_use_max")
            lines.append("| %s | %s | %s | %g | %.2f | %.1f | %s | %s |" % (
                case, ctl, d.get("regime", "?"), d["duration_s"], d["wall_s"], d["realtime_factor"] or 0,
                "-" if vuse is None else "%.2f" % vuse, ftxt))
        lines += [""] + _verdict(rows, regime) + [""]
    lines += NOTES + [""]
    for regime, results in tables.items():
        cases, ctls = _cases_and_controllers(results)
        lines += ["## Plots, %s setpoints" % regime, ""]
        for case in cases:
            runs = {c: results[(case, c)] for c in ctls if (case, c) in results}
            if any(isinstance(r, dict) for r in runs.values()):
                continue
            dev = pdir / ("%s_%s_deviation.png" % (regime, case))
            plot_deviation(runs, dev, "%s, %s setpoints: residual motion of the top platform" % (case, regime))
            lines += ["### %s" % case, "", "![%s deviation](results/%s)" % (case, dev.name), ""]
            if "bppid" in runs:
                gains = pdir / ("%s_%s_bppid_gains.png" % (regime, case))
                plot_gains(runs["bppid"], gains)
                lines += ["![%s BP-PID gains](results/%s)" % (case, gains.name), ""]
    path.write_text("\n".join(lines) + "\n")
    return path
