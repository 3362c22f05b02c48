"""``stilldeck-emu operability``: the operability chart and workable share of a sweep.

    stilldeck-emu operability RESULTS [--out FILE.png] [--limit heave_mm=20,roll_deg=0.5,...]
                              [--scatter FILE.csv] [--metric rmse|max] [--stat max|mean]
                              [--select controller=bppid,...] [--json]

RESULTS: a sweep's --out folder, or its table (.parquet or .csv). The chart has
one row per heading and three panels (residual heave, roll, pitch of the top
platform), each Hs against Tp coloured by the residual (over the seeds: the
largest by default, ``--stat``), with the contour of the limit on that axis.
A cell is workable when every limited axis is within its limit and no drive
faulted (in any seed); a failed point (an error row) is not workable, a sea
steeper than 1/15 (scenarios.MAX_STEEPNESS, breaking waves) is no sea state.

Workable share of a scatter diagram (``--scatter``: Hs rows, Tp columns,
occurrences): each bin is judged at its centre by bilinear interpolation of the
residuals over the swept (Hs, Tp) grid, with a residual of 0 at Hs 0 (the ship
responds linearly to the wave height, so below the lowest swept Hs the residual
is scaled down with Hs); a bin outside the swept Tp range or above the highest
swept Hs, or next to a failed, faulted or missing cell, counts as not workable
(``outside_share`` says how much of the diagram the sweep did not cover).
"""
from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from .cli import CliError
from .sweep import AXES, read_table

DEFAULT_LIMITS = "heave_mm=20,roll_deg=0.5,pitch_deg=0.5"
# inputs a chart holds fixed (one value each, after --select); the seeds are aggregated
CONTEXT = ("scenario", "speed_mps", "controller", "setpoints", "duration_s", "plant", "plant_seed", "sensor",
           "vessel", "envelope_policy")
AXIS_LABELS = {"heave_mm": "heave, mm", "roll_deg": "roll, deg", "pitch_deg": "pitch, deg"}
EXAMPLE_SCATTER = Path(__file__).with_name("data") / "scatter-north-sea-illustrative.csv"


def parse_limits(text):
    out = {}
    for part in (p.strip() for p in text.split(",") if p.strip()):
        k, sep, v = part.partition("=")
        k = k.strip()
        if not sep or k not in AXES:
            raise CliError("--limit: expected AXIS=VALUE with AXIS one of %s, got %r" % (", ".join(AXES), part))
        try:
            x = float(v)
        except ValueError:
            x = float("nan")
        if not (math.isfinite(x) and x > 0):
            raise CliError("--limit %s: must be a positive number, got %r" % (k, v))
        out[k] = x
    if not out:
        raise CliError("--limit: give at least one of %s" % ", ".join(AXES))
    return out


def parse_select(text):
    out = {}
    for part in (p.strip() for p in (text or "").split(",") if p.strip()):
        k, sep, v = part.partition("=")
        if not sep:
            raise CliError("--select: expected FIELD=VALUE, got %r" % part)
        out[k.strip()] = v.strip()
    return out


def _matches(col, value):
    """Mask of a column equal to a --select value (numbers compared as numbers)."""
    if col.dtype.kind in "fi":
        try:
            return np.isclose(col.astype(float), float(value))
        except ValueError:
            raise CliError("--select: %r is not a number" % value) from None
    return np.array([str(x) == value for x in col])


def load_results(path, select=None):
    """The latest row per key of RESULTS, filtered by ``select``, as a dict of
    numpy columns; raises CliError when the chart's context is not one regime."""
    need = ("key", "status", "error", "finished_utc", "heading_deg", "hs_m", "tp_s", "seed", "fault_mask") + \
        CONTEXT + tuple("%s_%s" % (m, a) for m in ("rmse", "max") for a in AXES)
    t = read_table(path, columns=list(need))
    cols = {}
    for name in need:       # numbers: float arrays, NaN for null; text: object arrays, None for null
        cols[name] = np.asarray(t.column(name).to_numpy(zero_copy_only=False))
    # a key run again (--retry-failed, --revision-policy rerun): its latest row counts
    order = np.argsort(np.array([str(x) for x in cols["finished_utc"]]), kind="stable")
    last = {}
    for i in order:
        last[cols["key"][i]] = i
    keep = np.array(sorted(last.values()), dtype=int)
    cols = {k: v[keep] for k, v in cols.items()}
    for k, v in (select or {}).items():
        if k not in cols:
            raise CliError("--select: unknown field %r; valid: %s" % (k, ", ".join(CONTEXT + ("seed",))))
        m = _matches(cols[k], v)
        cols = {n: c[m] for n, c in cols.items()}
    if not len(cols["key"]):
        raise CliError("no results%s in %s" % (" match --select" if select else "", path))
    for k in CONTEXT:
        vals = sorted({str(x) for x in cols[k]})
        if len(vals) > 1:
            raise CliError("the results hold several %s values (%s): choose one with --select %s=%s"
                           % (k, ", ".join(vals), k, vals[0]))
    return cols


def _is_breaking(err):
    return isinstance(err, str) and "sea too steep" in err


def cells(cols, metric="rmse", stat="max"):
    """Per heading: the grid of (Hs, Tp) cells: values[axis] (NaN: no ok row),
    faulted, failed, breaking masks, and the error texts of failed cells."""
    agg = np.nanmax if stat == "max" else np.nanmean
    out = {}
    for h in sorted(set(cols["heading_deg"].tolist())):
        sel = cols["heading_deg"] == h
        hs = np.array(sorted(set(cols["hs_m"][sel].tolist())))
        tp = np.array(sorted(set(cols["tp_s"][sel].tolist())))
        shape = (len(hs), len(tp))
        g = {"hs": hs, "tp": tp, "values": {a: np.full(shape, np.nan) for a in AXES},
             "faulted": np.zeros(shape, bool), "failed": np.zeros(shape, bool), "breaking": np.zeros(shape, bool),
             "seeds": np.zeros(shape, int), "errors": []}
        buckets = {}
        for i in np.flatnonzero(sel):
            buckets.setdefault((cols["hs_m"][i], cols["tp_s"][i]), []).append(i)
        for (hv, tv), idx in buckets.items():
            r, c = int(np.searchsorted(hs, hv)), int(np.searchsorted(tp, tv))
            ok = [i for i in idx if cols["status"][i] == "ok"]
            bad = [i for i in idx if cols["status"][i] != "ok"]
            g["seeds"][r, c] = len(idx)
            if bad:
                if all(_is_breaking(cols["error"][i]) for i in bad):
                    g["breaking"][r, c] = True
                else:
                    g["failed"][r, c] = True
                    g["errors"].append({"hs_m": float(hv), "tp_s": float(tv), "error": str(cols["error"][bad[0]])})
            if ok:
                g["faulted"][r, c] = any(cols["fault_mask"][i] for i in ok)
                for a in AXES:
                    v = np.array([cols["%s_%s" % (metric, a)][i] for i in ok], float)
                    g["values"][a][r, c] = agg(v)
        out[float(h)] = g
    return out


def workable(g, limits):
    """Mask of the workable cells of one heading's grid."""
    ok = ~(g["faulted"] | g["failed"] | g["breaking"])
    for a, lim in limits.items():
        v = g["values"][a]
        ok &= np.isfinite(v) & (v <= lim)
    return ok


def read_scatter(path):
    """A scatter diagram CSV: '#' comment lines, a header row 'hs_m\\tp_s,T1,T2,...'
    (Tp bin centres, s), then rows 'Hs,n1,n2,...' (Hs bin centre, m; occurrences)."""
    path = Path(path)
    try:
        lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    except OSError as e:
        raise CliError("cannot read --scatter %s: %s" % (path, e.strerror or e)) from None
    rows = list(csv.reader(lines))
    try:
        tp = np.array([float(x) for x in rows[0][1:]])
        hs = np.array([float(r[0]) for r in rows[1:]])
        occ = np.array([[float(x) for x in r[1:]] for r in rows[1:]])
    except (ValueError, IndexError):
        raise CliError("%s: expected a header row of Tp values and rows of Hs, occurrences (numbers)" % path) \
            from None
    if occ.shape != (len(hs), len(tp)) or not len(tp) or not len(hs):
        raise CliError("%s: every row needs one occurrence per Tp column (%d)" % (path, len(tp)))
    if not (np.all(np.isfinite(occ)) and np.all(occ >= 0) and occ.sum() > 0):
        raise CliError("%s: occurrences must be finite, >= 0 and not all 0" % path)
    return hs, tp, occ


def _interp_ok(g, limits, h, t):
    """Is a sea (h, t) inside this heading's sweep workable? (None: outside it)."""
    hs, tp = g["hs"], g["tp"]
    if not (tp[0] - 1e-9 <= t <= tp[-1] + 1e-9) or h > hs[-1] + 1e-9:
        return None
    bad = g["faulted"] | g["failed"] | g["breaking"]
    j = min(max(int(np.searchsorted(tp, t)) - 1, 0), max(len(tp) - 2, 0))
    jj = [j] if len(tp) == 1 else [j, j + 1]
    ft = 0.0 if len(tp) == 1 else (t - tp[j]) / (tp[j + 1] - tp[j])
    # Hs axis with a zero row below the lowest swept Hs
    hz = np.concatenate([[0.0], hs])
    i = min(max(int(np.searchsorted(hz, h)) - 1, 0), len(hz) - 2)
    fh = (h - hz[i]) / (hz[i + 1] - hz[i])
    rows = [r - 1 for r in (i, i + 1)]           # -1: the zero row
    for r in rows:
        for c in jj:
            if r >= 0 and (bad[r, c] or not all(np.isfinite(g["values"][a][r, c]) for a in limits)):
                return False
    for a, lim in limits.items():
        def at(r, c):
            return 0.0 if r < 0 else g["values"][a][r, c]
        lo = at(rows[0], jj[0]) * (1 - ft) + at(rows[0], jj[-1]) * ft
        hi = at(rows[1], jj[0]) * (1 - ft) + at(rows[1], jj[-1]) * ft
        if lo * (1 - fh) + hi * fh > lim:
            return False
    return True


def scatter_share(g, limits, scatter):
    """(workable share, outside share) of a scatter diagram for one heading."""
    hs, tp, occ = scatter
    total = occ.sum()
    good = outside = 0.0
    for i, h in enumerate(hs):
        for j, t in enumerate(tp):
            if occ[i, j] <= 0:
                continue
            r = _interp_ok(g, limits, float(h), float(t))
            if r is None:
                outside += occ[i, j]
            elif r:
                good += occ[i, j]
    return good / total, outside / total


def _edges(v):
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def plot(grids, limits, path, *, metric, stat, context, shares):
    from matplotlib.colors import LogNorm

    from .report import _plt
    from .scenarios import MAX_STEEPNESS
    from .sea import GRAVITY
    plt = _plt()
    heads = list(grids)
    fig, axes = plt.subplots(len(heads), 3, figsize=(12.5, 3.0 * len(heads) + 0.9), squeeze=False,
                             constrained_layout=True)
    for c, a in enumerate(AXES):
        allv = np.concatenate([grids[h]["values"][a].ravel() for h in heads])
        allv = allv[np.isfinite(allv) & (allv > 0)]
        lim = limits.get(a)
        vmax = max(float(allv.max()) if len(allv) else 1.0, lim or 0.0)
        vmin = max(min(float(allv.min()) if len(allv) else vmax / 100, (lim or vmax) / 10), vmax * 1e-4)
        norm = LogNorm(vmin=vmin, vmax=vmax)
        for r, h in enumerate(heads):
            g, ax = grids[h], axes[r][c]
            v = np.where(g["values"][a] > 0, g["values"][a], vmin)
            mesh = ax.pcolormesh(_edges(g["tp"]), _edges(g["hs"]), np.ma.masked_invalid(v), norm=norm,
                                 cmap="viridis", shading="flat")
            vv = np.ma.masked_invalid(g["values"][a])        # no contour through cells without a result
            if lim is not None and min(len(g["hs"]), len(g["tp"])) >= 2 and vv.min() < lim < vv.max():
                ax.contour(g["tp"], g["hs"], vv, levels=[lim], colors="white", linewidths=2.4)
                ax.contour(g["tp"], g["hs"], vv, levels=[lim], colors="red", linewidths=1.0, linestyles="--")
            for mask, mk, col, lab in ((g["faulted"], "s", "red", "drive fault"),
                                       (g["failed"], "x", "red", "run failed"),
                                       (g["breaking"], "x", "0.6", "sea too steep")):
                rr, cc = np.nonzero(mask)
                if len(rr):
                    style = {"facecolors": "none", "edgecolors": col} if mk == "s" else {"c": col}
                    ax.scatter(g["tp"][cc], g["hs"][rr], marker=mk, s=30, linewidths=1.2, label=lab, **style)
            tt = np.linspace(*_edges(g["tp"])[[0, -1]], 50)
            ax.plot(tt, MAX_STEEPNESS * GRAVITY * tt ** 2 / (2 * math.pi), color="0.4", lw=0.8, ls=":")
            ax.set_xlim(*_edges(g["tp"])[[0, -1]])
            ax.set_ylim(*_edges(g["hs"])[[0, -1]])
            if r == len(heads) - 1:
                ax.set_xlabel("Tp, s")
            if c == 0:
                ax.set_ylabel("heading %g deg: workable\n%s\nHs, m" % (h, shares.get(h)), fontsize=9)
            if r == 0:
                ax.set_title("%s residual %s%s" % (metric.upper(), AXIS_LABELS[a],
                             "  (limit %g)" % lim if lim else "  (no limit)"), fontsize=10)
        fig.colorbar(mesh, ax=[axes[r][c] for r in range(len(heads))], shrink=0.9 / max(1, len(heads)) ** 0.3,
                     label="%s of %s over seeds" % (stat, AXIS_LABELS[a]))
    handles, labels = [], []
    for row in axes:
        for ax in row:
            for hnd, lab in zip(*ax.get_legend_handles_labels()):
                if lab not in labels:
                    handles.append(hnd)
                    labels.append(lab)
    fig.suptitle("Operability: %s / %s setpoints, %s plant, %g s per point, speed %g m/s, %s sea, sensor %s"
                 % (context["controller"], context["setpoints"], context["plant"], float(context["duration_s"]),
                    float(context["speed_mps"]), context["scenario"], context["sensor"]), fontsize=10)
    if handles:
        fig.legend(handles, labels, loc="lower right", fontsize=8, ncol=len(labels))
    fig.savefig(path, dpi=90)
    plt.close(fig)


def cmd_operability(args):
    limits = parse_limits(args.limit)
    cols = load_results(args.results, parse_select(args.select))
    context = {k: cols[k][0] for k in CONTEXT}
    grids = cells(cols, args.metric, args.stat)
    scatter = read_scatter(args.scatter) if args.scatter else None
    report = {"results": str(args.results), "metric": args.metric, "stat": args.stat, "limits": limits,
              "context": {k: (v.item() if hasattr(v, "item") else v) for k, v in context.items()},
              "scatter": str(args.scatter) if args.scatter else None, "headings": []}
    shares = {}
    for h, g in grids.items():
        ok = workable(g, limits)
        swept = ~g["breaking"]
        entry = {"heading_deg": h, "cells": int(swept.sum()), "workable_cells": int(ok.sum()),
                 "workable_cell_share": round(float(ok.sum() / max(swept.sum(), 1)), 4),
                 "faulted_cells": int(g["faulted"].sum()), "failed_cells": int(g["failed"].sum()),
                 "breaking_cells": int(g["breaking"].sum()), "errors": g["errors"][:5]}
        if scatter is not None:
            share, outside = scatter_share(g, limits, scatter)
            entry["workable_share"] = round(share, 4)
            entry["outside_share"] = round(outside, 4)
            shares[h] = "%.1f %% of the scatter diagram" % (100 * share)
        else:
            entry["workable_share"] = None
            shares[h] = "%d of %d swept cells" % (ok.sum(), swept.sum())
        report["headings"].append(entry)
    if args.out:
        out = Path(args.out)
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise CliError("cannot write %s: %s" % (out, e.strerror or e)) from None
        plot(grids, limits, out, metric=args.metric, stat=args.stat, context=context, shares=shares)
        report["chart"] = str(out)
    if args.json:
        print(json.dumps(report))
        return 0
    print("operability of %s (%s residual, %s over seeds; limits %s)" % (
        args.results, args.metric, args.stat, ", ".join("%s <= %g" % kv for kv in limits.items())))
    for e in report["headings"]:
        line = "heading %6.1f deg: %d of %d swept cells workable" % (e["heading_deg"], e["workable_cells"], e["cells"])
        if e["workable_share"] is not None:
            line += "; %.1f %% of the scatter diagram (%.1f %% outside the sweep)" % (
                100 * e["workable_share"], 100 * e["outside_share"])
        if e["faulted_cells"] or e["failed_cells"]:
            line += "; %d faulted, %d failed" % (e["faulted_cells"], e["failed_cells"])
        print(line)
    if args.out:
        print("wrote %s" % args.out, file=sys.stderr)
    return 0


def register(sub):
    p = sub.add_parser("operability", help="operability chart and workable share of a sweep's results",
                       description="Per heading, Hs against Tp coloured by the residual heave / roll / pitch of a "
                       "sweep, with the limit contour; the workable share of a scatter diagram (docs/operability.md).")
    p.add_argument("results", metavar="RESULTS", help="a sweep's --out folder, or its .parquet / .csv table")
    p.add_argument("--out", metavar="FILE.png", help="write the chart here")
    p.add_argument("--limit", default=DEFAULT_LIMITS, metavar="AXIS=V,...",
                   help="workability limits on the residual: heave_mm, roll_deg, pitch_deg (default %(default)s)")
    p.add_argument("--metric", choices=("rmse", "max"), default="rmse",
                   help="the residual: RMSE (default, eq. 44) or max |error| over the metric window")
    p.add_argument("--stat", choices=("max", "mean"), default="max",
                   help="over the seeds of a cell: the largest (default, conservative) or the mean")
    p.add_argument("--scatter", metavar="FILE.csv",
                   help="Hs/Tp occurrence table (e.g. %s) for the workable share" % EXAMPLE_SCATTER.name)
    p.add_argument("--select", metavar="FIELD=V,...",
                   help="use only these rows, e.g. controller=bppid,setpoints=predictive (a chart is one regime)")
    p.add_argument("--json", action="store_true", help="print the workable share per heading as JSON")
    p.set_defaults(func=cmd_operability)
    return p


def illustrative_scatter(hs_step=0.5, hs_max=10.0, tp_lo=3.0, tp_hi=20.0, total=100000):
    """The shipped example scatter diagram (data/scatter-north-sea-illustrative.csv),
    computed from a joint model of the form of DNV-RP-C205 section 3.6: Hs a
    3-parameter Weibull (scale 2.259 m, shape 1.285, location 0.701 m), ln Tp given
    Hs normal with mean 1.069 + 0.898 Hs^0.243 and standard deviation
    0.025 + 0.263 exp(-0.148 Hs), the parameters quoted in the literature for the
    northern North Sea. Illustrative: not a site's hindcast. -> (hs, tp, counts)."""
    a, b, g0 = 2.259, 1.285, 0.701

    def f_hs(h):
        return 0.0 if h <= g0 else 1.0 - math.exp(-(((h - g0) / a) ** b))

    def f_tp(t, h):
        mu, s = 1.069 + 0.898 * h ** 0.243, 0.025 + 0.263 * math.exp(-0.148 * h)
        return 0.5 * (1.0 + math.erf((math.log(t) - mu) / (s * math.sqrt(2.0))))

    hs_e = np.arange(0.0, hs_max + 1e-9, hs_step)
    tp_e = np.arange(tp_lo, tp_hi + 1e-9, 1.0)
    p = np.zeros((len(hs_e) - 1, len(tp_e) - 1))
    for i in range(len(hs_e) - 1):
        sub = np.linspace(hs_e[i], hs_e[i + 1], 21)
        for k in range(20):
            w = f_hs(sub[k + 1]) - f_hs(sub[k])
            if w > 0:
                hm = 0.5 * (sub[k] + sub[k + 1])
                p[i] += w * np.array([f_tp(tp_e[j + 1], hm) - f_tp(tp_e[j], hm) for j in range(len(tp_e) - 1)])
    return 0.5 * (hs_e[1:] + hs_e[:-1]), 0.5 * (tp_e[1:] + tp_e[:-1]), np.round(p * total).astype(int)


def write_illustrative_scatter(path=EXAMPLE_SCATTER):
    hs, tp, n = illustrative_scatter()
    lines = ["# ILLUSTRATIVE Hs/Tp scatter diagram, northern North Sea type: occurrences per 100000 sea states.",
             "# Not measured data: computed by stilldeck_emu.operability.illustrative_scatter() from a joint",
             "# Weibull (Hs) / log-normal (Tp given Hs) model of the form of DNV-RP-C205 section 3.6 with",
             "# parameters quoted in the literature for the northern North Sea. Rows: Hs bin centre (m, bins",
             "# of 0.5 m); columns: Tp bin centre (s, bins of 1 s). Use a site's hindcast for real work.",
             "hs_m\\tp_s," + ",".join("%g" % t for t in tp)]
    lines += ["%g," % h + ",".join(str(int(x)) for x in row) for h, row in zip(hs, n)]
    Path(path).write_text("\n".join(lines) + "\n")
    return path


if __name__ == "__main__":
    print(write_illustrative_scatter())
