"""The worker side of ``stilldeck-emu sweep`` (sweep.py is the driver).

A Dask worker process runs points one at a time: ``run_point(point)`` builds
the run through ``cli.run_direct`` (Simulation / SimConfig / RunResult, the
same path as ``stilldeck-emu run``) and returns one flat row (ROW_FIELDS).
It never raises for a point: an exception becomes a row with ``status``
"error" and the exception's text, so one bad point never loses the others.

The firmware library and the HIL kernel are loaded once per worker process:
``FirmwarePlugin`` (a ``distributed.WorkerPlugin``, registered by the driver)
loads both when the worker joins; ``fw.load`` / ``kernel.load`` cache them at
module level, so later points reuse them. ``worker_state()`` reports how many
times this process actually loaded each library (the tests check 1).
"""
from __future__ import annotations

import argparse
import datetime
import hashlib
import os
import socket
import subprocess
import threading
import time
from pathlib import Path

from distributed import WorkerPlugin

from .sweep import AXES, INPUT_FIELDS, ROW_FIELDS, point_key

_REPO = Path(__file__).resolve().parents[2]
_state = {"fw_loads": 0, "hil_loads": 0, "points": 0}
_rev = None
_lock = threading.Lock()       # one run at a time per process, even on a multi-thread worker


def git_revision(repo: Path = _REPO) -> str:
    """'<commit 12>' of the checkout the code runs from; '<commit>-dirty-<8 hex of the
    diff>' with uncommitted changes to tracked files; 'unknown' outside git."""
    def git(*a):
        return subprocess.run(("git", "-C", str(repo)) + a, capture_output=True, timeout=20, check=True).stdout
    try:
        head = git("rev-parse", "--short=12", "HEAD").decode().strip()
        diff = git("diff", "HEAD", "--no-ext-diff", "--binary")
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head if not diff else "%s-dirty-%s" % (head, hashlib.sha256(diff).hexdigest()[:8])


def ensure_libraries():
    """Load the firmware library and the HIL kernel into this process (once)."""
    from . import fw, kernel
    with _lock:
        if fw._cache is None:
            fw.load()
            _state["fw_loads"] += 1
        before = kernel.load.cache_info().currsize
        kernel.load()
        _state["hil_loads"] += kernel.load.cache_info().currsize - before


def _revision():
    global _rev
    if _rev is None:
        _rev = git_revision()
    return _rev


class FirmwarePlugin(WorkerPlugin):
    """Loads the firmware library and the HIL kernel when a worker starts."""
    name = "stilldeck-firmware"

    def setup(self, worker):
        ensure_libraries()
        _revision()


def worker_state() -> dict:
    """This process: library loads, points run, pid (client.run(worker_state))."""
    return dict(_state, pid=os.getpid())


def empty_row(point) -> dict:
    row = dict.fromkeys(ROW_FIELDS)
    row.update({f: point.get(f) for f in INPUT_FIELDS})
    row["key"] = point_key(point)
    return row


def error_row(point, exc, *, worker=None, wall_s=None, git_rev=None) -> dict:
    row = empty_row(point)
    row.update(status="error", error="%s: %s" % (type(exc).__name__, exc), worker=worker, wall_s=wall_s,
               git_rev=git_rev, finished_utc=_now())
    return row


def _now():
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _namespace(p) -> argparse.Namespace:
    """The arguments `stilldeck-emu run` would have for this point."""
    return argparse.Namespace(
        scenario=p["scenario"], controller=p["controller"], seed=int(p["seed"]),
        duration=float(p["duration_s"]), hs=p["hs_m"], tp=p["tp_s"], heading=p["heading_deg"],
        speed=p["speed_mps"], setpoints=p["setpoints"], sensor=p["sensor"], plant=p["plant"],
        plant_seed=p["plant_seed"], vessel=p["vessel"], vessel_rao=None,
        envelope_policy=p["envelope_policy"], vbus=None, adc_noise=None, adc_offset=None,
        encoder_cpr=None, coulomb=None, viscous=None, func=None, out=None, json=True)


def run_point(point) -> dict:
    """One HIL run of the point -> one row (never raises for the point's sake)."""
    worker = "%s:%d" % (socket.gethostname(), os.getpid())
    t0 = time.perf_counter()
    try:
        ensure_libraries()
        from . import cli
        from .fw import FAULT_NAMES
        with _lock:
            res = cli.run_direct(_namespace(point), progress=False)
            _state["points"] += 1
    except Exception as e:   # noqa: BLE001 - the point's error goes into the table
        return error_row(point, e, worker=worker, wall_s=round(time.perf_counter() - t0, 3), git_rev=_revision())
    row = empty_row(point)
    m = res.metrics()
    for name, src in (("rmse", "rmse"), ("max", "max_abs"), ("uncomp_rmse", "uncompensated_rmse")):
        for a in AXES:
            row["%s_%s" % (name, a)] = m[src][a]
    mask = 0
    for f in res.faults:
        mask |= int(f)
    env = res.envelope_stats or {}
    row.update(status="ok", fault_mask=mask, faults=",".join(str(int(f)) for f in res.faults),
               fault_names="+".join(n for b, n in FAULT_NAMES.items() if mask & b),
               range_errors=int(res.range_errors), saturated_share=env.get("saturated_share"),
               heave_given_up_max_mm=env.get("heave_given_up_max_mm"),
               tilt_scale_min=env.get("tilt_scale_min"), hard_clips=env.get("hard_clips"),
               regime=res.regime, wall_s=round(time.perf_counter() - t0, 3), run_wall_s=round(res.wall_s, 3),
               realtime_factor=round(res.duration_s / res.wall_s, 3) if res.wall_s > 0 else None,
               git_rev=_revision(), worker=worker, finished_utc=_now())
    return row
