"""``stilldeck-emu sweep``: many HIL runs over sea states, headings, controllers
and seeds on Dask; one tidy table of results (docs/operability.md).

    stilldeck-emu sweep --hs 0.5:4:0.5 --tp 5:12:1 --heading 0:180:15 --controller pid,bppid \\
                        --seeds 3 --duration 1200 --out DIR [--workers N | --scheduler tcp://HOST:8786]
    stilldeck-emu sweep --points FILE.csv|FILE.json --duration 60 --out DIR

Each point is one direct HIL run (sweep_worker.run_point, the path of
``stilldeck-emu run``). The points go to a ``distributed`` cluster: a
``LocalCluster`` with one single-threaded worker process per core by default,
or an existing scheduler. At most ``--window`` points are in flight; finished
rows are written to DIR as Parquet parts (``part-*.parquet``, one per batch,
each written whole then renamed into place) and, with ``--csv``, appended to
DIR/results.csv, so the driver holds neither futures nor results of the whole
grid. A re-run of the same command skips every point whose key
(point_key: a hash of the inputs, duration included) is already in DIR.
"""
from __future__ import annotations

import argparse
import contextlib
import csv
import hashlib
import itertools
import json
import logging
import math
import os
import sys
import time
import uuid
from pathlib import Path

from .cli import CliError as SweepError

SCHEMA = 1          # bump when a row's meaning changes: old rows then count as not done

# The inputs of a point, in table order; every one is part of the key.
INPUT_FIELDS = ("scenario", "hs_m", "tp_s", "heading_deg", "speed_mps", "controller", "setpoints",
                "seed", "duration_s", "plant", "plant_seed", "sensor", "vessel", "envelope_policy")
AXES = ("heave_mm", "roll_deg", "pitch_deg")
METRIC_FIELDS = tuple("%s_%s" % (m, a) for m in ("rmse", "max", "uncomp_rmse") for a in AXES)
ROW_FIELDS = (("key", "status", "error") + INPUT_FIELDS + METRIC_FIELDS +
              ("fault_mask", "faults", "fault_names", "range_errors", "saturated_share",
               "heave_given_up_max_mm", "tilt_scale_min", "hard_clips", "regime",
               "wall_s", "run_wall_s", "realtime_factor", "git_rev", "worker", "finished_utc"))

PART_GLOB = "part-*.parquet"
SCENARIOS = ("irregular", "irregular-noise")
# --points columns may use the run command's option names
ALIASES = {"hs": "hs_m", "tp": "tp_s", "heading": "heading_deg", "speed": "speed_mps", "duration": "duration_s"}
FLOAT_FIELDS = ("hs_m", "tp_s", "heading_deg", "speed_mps", "duration_s") + METRIC_FIELDS + (
    "saturated_share", "heave_given_up_max_mm", "tilt_scale_min", "wall_s", "run_wall_s", "realtime_factor")
INT_FIELDS = ("seed", "plant_seed", "fault_mask", "range_errors", "hard_clips")


def point_key(point) -> str:
    """The key of a point: sha256 over the schema and its inputs (canonical JSON,
    floats rounded to 1e-9), first 20 hex digits. The git revision is not part
    of it (sweep.py's --revision-policy decides what another revision's rows mean)."""
    canon = {"schema": SCHEMA}
    for f in INPUT_FIELDS:
        v = point.get(f)
        canon[f] = round(float(v), 9) if isinstance(v, float) else v
    text = json.dumps(canon, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def arrow_schema():
    import pyarrow as pa
    return pa.schema([(f, pa.float64() if f in FLOAT_FIELDS else pa.int64() if f in INT_FIELDS else pa.string())
                      for f in ROW_FIELDS])


# ---- the points ------------------------------------------------------------------

def _int_list(text):
    """--seeds: N (seeds 0..N-1), A:B[:STEP] (both ends included) or a comma list."""
    try:
        if ":" in text:
            parts = [int(x, 0) for x in text.split(":")]
            if len(parts) not in (2, 3):
                raise ValueError
            lo, hi, step = parts[0], parts[1], parts[2] if len(parts) == 3 else 1
            if step <= 0 or hi < lo:
                raise ValueError
            vals = tuple(range(lo, hi + 1, step))
        elif "," in text:
            vals = tuple(int(x, 0) for x in text.split(","))
        else:
            n = int(text, 0)
            if n <= 0:
                raise ValueError
            vals = tuple(range(n))
    except ValueError:
        raise argparse.ArgumentTypeError("expected N (seeds 0..N-1), A:B[:STEP] or a comma list of "
                                         "integers, got %r" % text) from None
    if not vals or any(not 0 <= v <= 0xFFFFFFFF for v in vals):
        raise argparse.ArgumentTypeError("seeds must be in 0..4294967295, got %r" % text)
    return vals


def _names(valid, what):
    def parse(text):
        names = tuple(dict.fromkeys(t.strip() for t in text.split(",") if t.strip()))
        bad = [n for n in names if n not in valid]
        if bad or not names:
            raise argparse.ArgumentTypeError("unknown %s %s; valid: %s" % (what, ", ".join(bad) or "(none)",
                                                                        ", ".join(valid)))
        return names
    return parse


def _defaults(args):
    """The single-valued inputs every point shares unless --points gives them
    (plant None: resolved per point by _resolve_plant)."""
    return {"scenario": args.scenario, "duration_s": float(args.duration),
            "plant": args.plant, "plant_seed": args.plant_seed, "sensor": args.sensor,
            "vessel": args.vessel or "paper", "envelope_policy": args.envelope_policy}


def _resolve_plant(p):
    """A point without a plant runs where `stilldeck-emu run` would
    (cli.plant_config): the paper regime on the ideal plant, the others on
    DEFAULT_PLANT; the table records the resolved name."""
    if p.get("plant") is None:
        from .plant import DEFAULT_PLANT
        p["plant"] = "ideal" if p.get("setpoints") == "paper" else DEFAULT_PLANT
    return p


GRID_AXES = (("heading_deg", "heading"), ("hs_m", "hs"), ("tp_s", "tp"), ("speed_mps", "speed"),
             ("controller", "controller"), ("setpoints", "setpoints"), ("seed", "seeds"))


def _grid_values(args):
    from .scenarios import DEFAULT_HEADING_DEG, DEFAULT_HS_M, DEFAULT_SPEED_MPS, DEFAULT_TP_S
    dflt = {"hs": (DEFAULT_HS_M,), "tp": (DEFAULT_TP_S,), "heading": (DEFAULT_HEADING_DEG,),
            "speed": (DEFAULT_SPEED_MPS,), "controller": ("bppid",), "setpoints": ("predictive",), "seeds": (0,)}
    return [(field, getattr(args, opt) or dflt[opt]) for field, opt in GRID_AXES]


def grid_points(args):
    """(iterator of point dicts, count): the product of the axes, made lazily."""
    base = _defaults(args)
    axes = _grid_values(args)
    total = math.prod(len(v) for _, v in axes)

    def gen():
        for combo in itertools.product(*(v for _, v in axes)):
            p = dict(base)
            for (field, _), v in zip(axes, combo):
                p[field] = float(v) if field.endswith(("_m", "_s", "_deg", "_mps")) else v
            yield _resolve_plant(p)
    return gen(), total


def _check_choice(field, v, where):
    from .plant import PLANT_REGIMES
    from .regimes import CONTROLLERS, REGIMES
    from .vessel import NAMES
    valid = {"controller": CONTROLLERS, "setpoints": REGIMES, "scenario": SCENARIOS, "sensor": ("ideal", "mru"),
             "plant": PLANT_REGIMES, "vessel": NAMES, "envelope_policy": ("saturate", "neutral", "off")}[field]
    if v not in valid:
        raise SweepError("%s: %s %r is not one of %s" % (where, field, v, ", ".join(valid)))
    return v


def _coerce(field, v, where):
    """A value from a points file, typed as the field wants; SweepError names the place."""
    if field in ("seed", "plant_seed"):
        if v in (None, "") and field == "plant_seed":
            return None
        try:
            n = int(v, 0) if isinstance(v, str) else v
            if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= 0xFFFFFFFF:
                raise ValueError
        except ValueError:
            raise SweepError("%s: %s must be an integer in 0..4294967295, got %r" % (where, field, v)) from None
        return n
    if field in FLOAT_FIELDS:
        try:
            x = float(v)
            if isinstance(v, bool) or not math.isfinite(x):
                raise ValueError
        except (TypeError, ValueError):
            raise SweepError("%s: %s must be a finite number, got %r" % (where, field, v)) from None
        if field == "duration_s" and x <= 0:
            raise SweepError("%s: duration_s must be positive, got %r" % (where, v))
        return x
    return _check_choice(field, str(v).strip(), where)


def read_points(path, args):
    """The points of a CSV (header row = field names) or JSON file (a list of
    objects, or {"points": [...]}); fields it leaves out come from the options.
    Range and physics checks (Hs, steepness, ...) are the run's: such a point
    fails alone, with its error in the table."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise SweepError("cannot read --points %s: %s" % (path, e.strerror or e)) from None
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except ValueError as e:
            raise SweepError("%s: not JSON: %s" % (path, e)) from None
        rows = data.get("points") if isinstance(data, dict) else data
        if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
            raise SweepError("%s: expected a list of objects (or {\"points\": [...]})" % path)
        places = ["%s: point %d" % (path, i + 1) for i in range(len(rows))]
    else:
        reader = csv.DictReader(text.splitlines())
        if not reader.fieldnames:
            raise SweepError("%s: empty file (expected a header row of field names)" % path)
        rows = list(reader)
        places = ["%s: line %d" % (path, i + 2) for i in range(len(rows))]
    if not rows:
        raise SweepError("%s: no points" % path)
    grid = dict(_grid_values(args))
    base = _defaults(args)
    for field, vals in grid.items():
        base[field] = float(vals[0]) if field.endswith(("_m", "_s", "_deg", "_mps")) else vals[0]
    points = []
    for row, where in zip(rows, places):
        p = dict(base)
        for k, v in row.items():
            field = ALIASES.get(str(k).strip(), str(k).strip())
            if field not in INPUT_FIELDS:
                raise SweepError("%s: unknown field %r; valid: %s" % (where, k, ", ".join(INPUT_FIELDS)))
            if v is None or (isinstance(v, str) and not v.strip() and field != "plant_seed"):
                continue          # an empty cell: the option's value
            p[field] = _coerce(field, v, where)
        points.append(_resolve_plant(p))
    return points


# ---- the results folder ------------------------------------------------------------

def part_files(out: Path):
    return sorted(Path(out).glob(PART_GLOB))


def read_table(path, columns=None):
    """The results as a pyarrow Table: a sweep folder (its Parquet parts), a
    .parquet file or a .csv file (the --csv table)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq
    path = Path(path)
    schema = arrow_schema()
    if path.is_dir():
        parts = part_files(path)
        if not parts:
            if (path / "results.csv").exists():
                return read_table(path / "results.csv", columns)
            raise SweepError("%s holds no sweep results (%s)" % (path, PART_GLOB))
        try:
            tables = [pq.read_table(p, columns=columns) for p in parts]
            return pa.concat_tables(tables, promote_options="default")
        except (pa.ArrowInvalid, OSError) as e:
            raise SweepError("cannot read the results in %s: %s" % (path, e)) from None
    if not path.exists():
        raise SweepError("no such results file or folder: %s" % path)
    try:
        if path.suffix.lower() == ".csv":
            opts = pacsv.ConvertOptions(column_types=schema, include_columns=columns, strings_can_be_null=True)
            return pacsv.read_csv(path, convert_options=opts)
        return pq.read_table(path, columns=columns)
    except (pa.ArrowInvalid, OSError) as e:
        raise SweepError("cannot read results %s: %s" % (path, e)) from None


def done_keys(out: Path, *, revision=None, retry_failed=False):
    """Keys of the points DIR already holds (the rows that count as done)."""
    if not part_files(out):
        return set()
    t = read_table(out, columns=["key", "status", "git_rev"]).to_pydict()
    done = set()
    for k, st, rev in zip(t["key"], t["status"], t["git_rev"]):
        if retry_failed and st != "ok":
            continue
        if revision is not None and rev != revision:
            continue
        done.add(k)
    return done


class ResultWriter:
    """Rows -> DIR/part-<stamp>-<n>.parquet every ``batch`` rows or ``flush_s``
    seconds (and at close); with csv, also appended to DIR/results.csv."""

    def __init__(self, out: Path, *, batch=32, flush_s=30.0, csv_too=False):
        self.out = Path(out)
        self.batch, self.flush_s, self.csv_too = int(batch), float(flush_s), csv_too
        self.rows = []
        self.files = []
        self.written = 0
        self._t = time.monotonic()
        self._stamp = time.strftime("%Y%m%dT%H%M%S") + "-" + uuid.uuid4().hex[:6]

    def add(self, row):
        self.rows.append(row)
        if len(self.rows) >= self.batch or time.monotonic() - self._t >= self.flush_s:
            self.flush()

    def flush(self):
        self._t = time.monotonic()
        if not self.rows:
            return
        import pyarrow as pa
        import pyarrow.parquet as pq
        table = pa.Table.from_pylist([{f: r.get(f) for f in ROW_FIELDS} for r in self.rows], schema=arrow_schema())
        path = self.out / ("part-%s-%05d.parquet" % (self._stamp, len(self.files)))
        tmp = path.with_suffix(".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, path)          # a part is there whole or not at all
        self.files.append(path.name)
        if self.csv_too:
            c = self.out / "results.csv"
            new = not c.exists() or c.stat().st_size == 0
            with c.open("a", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=ROW_FIELDS, extrasaction="ignore")
                if new:
                    w.writeheader()
                w.writerows(self.rows)
        self.written += len(self.rows)
        self.rows = []


# ---- the cluster ---------------------------------------------------------------------

@contextlib.contextmanager
def dask_client(scheduler=None, workers=None, wait_s=60.0):
    """A distributed.Client: on a new LocalCluster (``workers`` single-threaded
    processes, default one per core) or on the scheduler at ``scheduler``. The
    firmware plugin is registered on every worker."""
    from distributed import Client, LocalCluster
    from .sweep_worker import FirmwarePlugin
    cluster = None
    try:
        if scheduler:
            try:
                client = Client(scheduler, timeout=wait_s)
            except (OSError, TimeoutError) as e:
                raise SweepError("cannot reach the Dask scheduler %s: %s" % (scheduler, e)) from None
            try:
                client.wait_for_workers(1, timeout=wait_s)
            except TimeoutError:
                client.close()
                raise SweepError("the Dask scheduler %s has no workers (waited %g s)" % (scheduler, wait_s)) from None
        else:
            n = workers or os.cpu_count() or 1
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                                   silence_logs=logging.ERROR)
            client = Client(cluster)
        client.register_plugin(FirmwarePlugin())
        try:
            yield client
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


def pending_points(points, skip, counts):
    """The points not in ``skip`` and not seen before in this run (a grid may
    repeat a value); counts["skipped"] / ["duplicates"] count the others."""
    seen = set()
    for p in points:
        k = point_key(p)
        if k in skip:
            counts["skipped"] += 1
        elif k in seen:
            counts["duplicates"] += 1
        else:
            seen.add(k)
            yield p


def new_counts(total):
    return {"points": total, "skipped": 0, "duplicates": 0, "ran": 0, "ok": 0, "failed": 0, "simulated_s": 0.0,
            "sweep_wall_s": 0.0}


def run_sweep(client, pending, counts, writer, *, window=None, progress=None):
    """Submit the ``pending`` points (an iterator), at most ``window`` in flight;
    every finished row goes to ``writer``; ``counts`` (new_counts) is updated."""
    from distributed import as_completed
    from tqdm import tqdm
    from .sweep_worker import error_row, run_point
    nthreads = sum(client.nthreads().values()) or 1
    window = window or 2 * nthreads
    inflight = {}
    if progress is None:
        progress = sys.stderr.isatty()
    bar = tqdm(total=counts["points"], unit="pt", file=sys.stderr, disable=not progress, desc="sweep")
    ac = as_completed()

    def submit_next():
        p = next(pending, None)
        bar.n = counts["ran"] + counts["skipped"] + counts["duplicates"]
        if p is None:
            return False
        fut = client.submit(run_point, p, key="stilldeck-point-%s-%s" % (point_key(p), uuid.uuid4().hex[:8]),
                            pure=False)
        inflight[fut.key] = p
        ac.add(fut)
        return True

    t0 = time.perf_counter()
    try:
        for _ in range(window):
            if not submit_next():
                break
        for fut in ac:
            p = inflight.pop(fut.key)
            try:
                row = fut.result()
            except Exception as e:   # noqa: BLE001 - a lost worker, a cancelled task: recorded, not fatal
                row = error_row(p, e)
            fut.release()
            counts["ran"] += 1
            if row["status"] == "ok":
                counts["ok"] += 1
                counts["simulated_s"] += float(p["duration_s"])
            else:
                counts["failed"] += 1
            writer.add(row)
            bar.set_postfix(failed=counts["failed"], refresh=False)
            submit_next()
            bar.refresh()
    finally:
        for key in list(inflight):
            client.cancel(key)
        writer.flush()
        bar.close()
    counts["sweep_wall_s"] = round(time.perf_counter() - t0, 3)
    return counts


# ---- the command -------------------------------------------------------------------------

def cmd_sweep(args):
    from .sweep_worker import git_revision
    out = Path(args.out)
    grid_given = [opt for _, opt in GRID_AXES if getattr(args, opt) is not None and len(getattr(args, opt)) > 1]
    if args.points and grid_given:
        raise SweepError("--points gives the points; --%s with several values does not apply to it"
                         % grid_given[0])
    if args.points:
        pts = read_points(args.points, args)
        points, total = iter(pts), len(pts)
    else:
        points, total = grid_points(args)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / (".write-test-%d" % os.getpid())
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise SweepError("cannot write to --out %s: %s" % (out, e.strerror or e)) from None
    revision = git_revision()
    skip = done_keys(out, revision=revision if args.revision_policy == "rerun" else None,
                     retry_failed=args.retry_failed)
    wall0 = time.perf_counter()
    writer = ResultWriter(out, batch=args.batch, csv_too=args.csv)
    counts = new_counts(total)
    pending = pending_points(points, skip, counts)
    first = next(pending, None)
    nworkers = 0
    if first is not None:          # nothing left to do: no cluster either
        with dask_client(args.scheduler, args.workers, args.wait) as client:
            nworkers = len(client.nthreads())
            run_sweep(client, itertools.chain([first], pending), counts, writer, window=args.window,
                      progress=None if args.progress else False)
    wall = time.perf_counter() - wall0
    sw = counts["sweep_wall_s"]
    summary = dict(counts, out=str(out), workers=nworkers, scheduler=args.scheduler or "LocalCluster",
                   git_rev=revision, revision_policy=args.revision_policy, wall_s=round(wall, 3),
                   files=writer.files, rows_in_dir=None,
                   point_min_per_wall_min=round(counts["simulated_s"] / sw, 3) if sw > 0 and counts["ok"] else None)
    summary["simulated_s"] = round(summary["simulated_s"], 3)
    summary["rows_in_dir"] = read_table(out, columns=["key"]).num_rows if part_files(out) else 0
    options = {k: v for k, v in vars(args).items() if k not in ("func", "cmd")}
    (out / "sweep.json").write_text(json.dumps({"options": options, "summary": summary}, indent=1) + "\n")
    if args.json:
        print(json.dumps(summary))
    else:
        print("sweep: %d points, %d skipped (already in %s), %d run: %d ok, %d failed; %.1f s wall on %d workers"
              % (total, counts["skipped"], out, counts["ran"], counts["ok"], counts["failed"], wall, nworkers))
        if summary["point_min_per_wall_min"]:
            print("throughput: %.2f point-minutes of simulated sea per wall minute" % summary["point_min_per_wall_min"])
    return 0


def _count(text):
    try:
        v = int(text, 0)
    except ValueError:
        raise argparse.ArgumentTypeError("not an integer: %r" % text) from None
    if v < 1:
        raise argparse.ArgumentTypeError("must be >= 1, got %r" % text)
    return v


def register(sub, positive_float):
    from . import cli
    p = sub.add_parser("sweep", help="many HIL runs over sea states x headings x controllers on Dask",
                       description="Run one direct HIL run per point of a grid (or of --points FILE) on a Dask "
                       "cluster and write one tidy table (Parquet parts in --out; --csv too). A re-run of the same "
                       "command skips the points already in --out (docs/operability.md).")
    g = p.add_argument_group("the grid (LO:HI:STEP with both ends included, or a comma list)")
    from .vessel_cli import _range
    g.add_argument("--hs", type=_range, metavar="M", help="significant wave height, m (default 2.5)")
    g.add_argument("--tp", type=_range, metavar="S", help="peak period, s (default 7.5)")
    g.add_argument("--heading", type=_range, metavar="DEG", help="encounter angle, deg (default 30)")
    g.add_argument("--speed", type=_range, metavar="M/S", help="ship speed, m/s (default 0)")
    from .regimes import CONTROLLERS, REGIMES
    g.add_argument("--controller", type=_names(CONTROLLERS, "controller"), metavar="LIST",
                   help="of %s (default bppid)" % ",".join(CONTROLLERS))
    g.add_argument("--setpoints", type=_names(REGIMES, "setpoint regime"), metavar="LIST",
                   help="of %s (default predictive)" % ",".join(REGIMES))
    g.add_argument("--seeds", type=_int_list, metavar="N|A:B|LIST",
                   help="N: seeds 0..N-1; A:B[:STEP]; or a comma list (default 0)")
    p.add_argument("--points", metavar="FILE", help="the points as CSV (a header of field names: hs_m or hs, tp_s "
                   "or tp, heading_deg, speed_mps, controller, setpoints, seed, ...) or JSON (a list of objects); "
                   "fields it leaves out take the options' values")
    p.add_argument("--duration", type=positive_float, default=60.0, metavar="S",
                   help="simulated time per point, s (default 60)")
    p.add_argument("--out", required=True, metavar="DIR", help="results folder (Parquet parts, sweep.json)")
    p.add_argument("--scenario", choices=SCENARIOS, default="irregular",
                   help="irregular (default) or irregular-noise (the paper's sensor noise)")
    p.add_argument("--sensor", choices=("ideal", "mru"), default="ideal", help="motion sensor model (default ideal)")
    from .vessel import NAMES
    p.add_argument("--vessel", choices=NAMES, default=None,
                   help="vessel model (default paper)")
    p.add_argument("--envelope-policy", choices=("saturate", "neutral", "off"), default="saturate",
                   help="the workspace limiter's policy (default saturate)")
    cli.add_plant_regime(p)
    c = p.add_argument_group("cluster and output")
    c.add_argument("--workers", type=_count, default=None, metavar="N",
                   help="LocalCluster worker processes (default: one per core, %d here)" % (os.cpu_count() or 1))
    c.add_argument("--scheduler", metavar="tcp://HOST:8786", default=None,
                   help="run on an existing Dask cluster instead of a LocalCluster")
    c.add_argument("--wait", type=positive_float, default=60.0, metavar="S",
                   help="with --scheduler: how long to wait for the scheduler and a first worker (default 60)")
    c.add_argument("--window", type=_count, default=None, metavar="N",
                   help="points in flight at most (default 2 x the workers' threads)")
    c.add_argument("--batch", type=_count, default=32, metavar="N", help="rows per Parquet part (default 32; "
                   "a part is also written every 30 s and at the end)")
    c.add_argument("--csv", action="store_true", help="also append every row to DIR/results.csv")
    c.add_argument("--revision-policy", choices=("reuse", "rerun"), default="reuse",
                   help="reuse (default): a point already in DIR is done whatever git revision ran it (the "
                   "revision is a column); rerun: only rows of the current revision count as done")
    c.add_argument("--retry-failed", action="store_true", help="run again the points whose row is an error")
    c.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=cmd_sweep)
    return p
