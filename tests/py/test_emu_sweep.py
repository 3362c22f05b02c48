"""stilldeck-emu sweep on Dask and stilldeck-emu operability.

The cluster tests are real: a two-worker LocalCluster, and a `dask scheduler`
with two `dask worker` processes started here on localhost (the OS picks the
port, read from the scheduler file) and stopped at the end. The points are the
paper regime (no online estimator to warm up) at 1 s of simulated sea, so
the whole file costs about half a minute.
"""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from emu_helpers import needs_libs

from stilldeck_emu import operability, sweep

pytestmark = pytest.mark.timeout(240)
BIN = Path(sys.executable).parent


class _Done:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def _cli(*args, timeout=None):
    """stilldeck-emu ARGS in this process (one import for the whole file): exit status, stdout, stderr."""
    import contextlib
    import io
    from stilldeck_emu import cli
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = cli.main(list(args))
        except SystemExit as e:             # argparse
            rc = e.code
    return _Done(rc, out.getvalue(), err.getvalue())


def _args(**kw):
    ap = __import__("stilldeck_emu.cli", fromlist=["build_parser"]).build_parser()
    argv = ["sweep", "--out", "x"]
    for k, v in kw.items():
        argv += ["--" + k.replace("_", "-"), str(v)]
    return ap.parse_args(argv)


# ---- points, keys, files (no cluster) -------------------------------------------------

def test_grid_ranges_include_both_ends_and_keys_are_unique():
    pts, total = sweep.grid_points(_args(hs="0.5:2:0.5", tp="6,8", heading="0:90:45", seeds="2",
                                         controller="pid,bppid"))
    pts = list(pts)
    assert total == len(pts) == 4 * 2 * 3 * 2 * 2
    assert sorted({p["hs_m"] for p in pts}) == [0.5, 1.0, 1.5, 2.0]
    assert sorted({p["heading_deg"] for p in pts}) == [0.0, 45.0, 90.0]
    assert sorted({p["seed"] for p in pts}) == [0, 1]
    assert len({sweep.point_key(p) for p in pts}) == total
    p = pts[0]
    assert sweep.point_key(p) == sweep.point_key(dict(p))
    assert sweep.point_key(p) != sweep.point_key(dict(p, duration_s=p["duration_s"] + 1))
    other = "ideal" if p["plant"] == "nonideal" else "nonideal"
    assert sweep.point_key(p) != sweep.point_key(dict(p, plant=other))


def test_points_file_csv_json_and_its_errors(tmp_path):
    f = tmp_path / "p.csv"
    f.write_text("hs,tp,heading_deg,controller,seed\n1.5,7,30,pid,3\n2,8,,bppid,0x10\n")
    pts = sweep.read_points(f, _args(duration=5))
    assert [(p["hs_m"], p["tp_s"], p["heading_deg"], p["controller"], p["seed"]) for p in pts] == \
        [(1.5, 7.0, 30.0, "pid", 3), (2.0, 8.0, 30.0, "bppid", 16)]
    assert all(p["duration_s"] == 5.0 and p["setpoints"] == "predictive" for p in pts)
    j = tmp_path / "p.json"
    j.write_text(json.dumps({"points": [{"hs_m": 1, "tp_s": 9, "setpoints": "paper"}]}))
    assert sweep.read_points(j, _args())[0]["setpoints"] == "paper"
    for text, needle in (("hs,wind\n1,2\n", "unknown field 'wind'"), ("hs\nabc\n", "line 2: hs_m must be a finite"),
                         ("hs,controller\n1,lqr\n", "controller 'lqr' is not one of"), ("", "empty file"),
                         ("hs,seed\n1,-1\n", "seed must be an integer")):
        f.write_text(text)
        with pytest.raises(sweep.SweepError, match=needle):
            sweep.read_points(f, _args())


@pytest.mark.parametrize("args, needle", [
    (["sweep", "--hs", "1"], "--out"),
    (["sweep", "--hs", "1:0:1", "--out", "/tmp/x"], "LO:HI:STEP"),
    (["sweep", "--seeds", "-2", "--out", "/tmp/x"], "seeds"),
    (["sweep", "--controller", "pid,lqr", "--out", "/tmp/x"], "unknown controller"),
    (["sweep", "--workers", "0", "--out", "/tmp/x"], ">= 1"),
    (["sweep", "--points", "/nonexistent.csv", "--out", "/tmp/x"], "cannot read --points"),
    (["sweep", "--hs", "1", "--out", "/proc/nope/sweep"], "cannot write to --out"),
    (["operability", "/nonexistent-results"], "no such results"),
    (["operability", "/tmp", "--limit", "wind=3"], "--limit"),
])
def test_bad_input_clear_message(args, needle):
    p = _cli(*args, timeout=60)
    assert p.returncode == 2, p.stderr
    assert needle in p.stderr and "Traceback" not in p.stderr


def test_points_file_and_grid_ranges_do_not_mix(tmp_path):
    f = tmp_path / "p.csv"
    f.write_text("hs\n1\n")
    p = _cli("sweep", "--points", str(f), "--tp", "6,7", "--out", str(tmp_path / "o"), timeout=60)
    assert p.returncode == 2 and "--points gives the points" in p.stderr


def test_unreachable_scheduler_is_a_clear_error(tmp_path):
    p = _cli("sweep", "--hs", "1", "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:1",
             "--wait", "2", timeout=60)
    assert p.returncode == 2 and "cannot reach the Dask scheduler" in p.stderr


# ---- the operability logic on a table of known residuals -------------------------------

def _row(hs, tp, heading, seed=0, heave=1.0, roll=0.01, pitch=0.01, status="ok", error=None, fault=0):
    p = {"scenario": "irregular", "hs_m": hs, "tp_s": tp, "heading_deg": heading, "speed_mps": 0.0,
         "controller": "bppid", "setpoints": "predictive", "seed": seed, "duration_s": 60.0, "plant": "ideal",
         "plant_seed": None, "sensor": "ideal", "vessel": "paper", "envelope_policy": "saturate"}
    r = dict(p, key=sweep.point_key(p), status=status, error=error, finished_utc="2026-12-17T00:00:00+00:00")
    if status == "ok":
        r.update(rmse_heave_mm=heave, rmse_roll_deg=roll, rmse_pitch_deg=pitch, max_heave_mm=3 * heave,
                 max_roll_deg=3 * roll, max_pitch_deg=3 * pitch, fault_mask=fault)
    return r


def _table(tmp_path, rows):
    w = sweep.ResultWriter(tmp_path, csv_too=True)
    for r in rows:
        w.add(r)
    w.flush()
    return tmp_path


def test_operability_cells_contour_and_scatter_share(tmp_path):
    # heave residual = 10 mm per m of Hs at heading 0, 30 mm per m at 90; one faulted, one failed, one breaking
    rows = []
    for h, k in ((0.0, 10.0), (90.0, 30.0)):
        for hs in (1.0, 2.0, 3.0):
            for tp in (6.0, 8.0, 10.0):
                for seed in (0, 1):
                    rows.append(_row(hs, tp, h, seed, heave=k * hs * (1.0 + 0.1 * seed)))
    rows = [r for r in rows if not (r["heading_deg"] == 0 and r["hs_m"] == 3 and r["tp_s"] == 6)]
    rows.append(_row(3.0, 6.0, 0.0, status="error", error="CliError: sea too steep: Hs 3 m with Tp 6 s"))
    rows = [r for r in rows if not (r["heading_deg"] == 90 and r["hs_m"] == 1 and r["tp_s"] == 10)]
    rows.append(_row(1.0, 10.0, 90.0, status="error", error="PlantError: a leg joint beyond its cone"))
    rows.append(_row(1.0, 8.0, 0.0, seed=2, heave=1.0, fault=8))
    _table(tmp_path, rows)
    cols = operability.load_results(tmp_path)
    g = operability.cells(cols, "rmse", "max")
    g0, g90 = g[0.0], g[90.0]
    assert g0["values"]["heave_mm"][1, 1] == pytest.approx(22.0)            # max over seeds: 20 x 1.1
    assert g0["breaking"][2, 0] and not g0["failed"].any() and g0["faulted"][0, 1]
    assert g90["failed"][0, 2] and "cone" in g90["errors"][0]["error"]
    lim = {"heave_mm": 25.0}
    assert operability.workable(g0, lim).sum() == 9 - 3 - 1                 # the Hs 3 row (33 mm or breaking), faulted
    assert operability.workable(g90, lim).sum() == 0                         # 33 mm already at Hs 1
    assert operability.workable(g90, {"heave_mm": 40.0}).sum() == 2          # Hs 1 at Tp 6 and 8; Tp 10 failed
    # a scatter diagram with its sea at Hs 0.5 / 2.5 and Tp 7 / 12, equal shares
    sc = (np.array([0.5, 2.5]), np.array([7.0, 12.0]), np.array([[1.0, 1.0], [1.0, 1.0]]))
    # Tp 12 s is beyond the swept 6..10 s; Hs 0.5 m: half the 33 mm of Hs 1 m (linear below the sweep)
    assert operability.scatter_share(g90, {"heave_mm": 40.0}, sc) == pytest.approx((0.25, 0.5))
    assert operability.scatter_share(g90, {"heave_mm": 16.0}, sc)[0] == 0.0
    assert operability.scatter_share(g90, {"heave_mm": 17.0}, sc)[0] == pytest.approx(0.25)
    # heading 0: each of those bins is next to the faulted (1, 8) or the breaking (3, 6) cell
    assert operability.scatter_share(g0, {"heave_mm": 1e3}, sc)[0] == 0.0
    p = _cli("operability", str(tmp_path), "--limit", "heave_mm=40", "--scatter",
             str(operability.EXAMPLE_SCATTER), "--out", str(tmp_path / "op.png"), "--json", timeout=120)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert [e["heading_deg"] for e in d["headings"]] == [0.0, 90.0]
    h0, h90 = d["headings"]
    assert (h0["workable_cells"], h0["faulted_cells"], h0["breaking_cells"]) == (7, 1, 1)
    assert (h90["workable_cells"], h90["failed_cells"]) == (2, 1)
    assert h0["workable_share"] > h90["workable_share"] > 0
    assert (tmp_path / "op.png").stat().st_size > 10000
    # the CSV table gives the same answer as the Parquet parts
    p2 = _cli("operability", str(tmp_path / "results.csv"), "--limit", "heave_mm=40", "--scatter",
              str(operability.EXAMPLE_SCATTER), "--json", timeout=120)
    assert [e["workable_share"] for e in json.loads(p2.stdout)["headings"]] == \
        [e["workable_share"] for e in d["headings"]]


def test_operability_refuses_mixed_regimes_until_selected(tmp_path):
    _table(tmp_path, [_row(1.0, 6.0, 0.0), dict(_row(1.0, 6.0, 0.0), controller="pid",
                                                 key="k-pid")])
    with pytest.raises(sweep.SweepError, match="several controller values"):
        operability.load_results(tmp_path)
    assert len(operability.load_results(tmp_path, {"controller": "pid"})["key"]) == 1


def test_shipped_scatter_is_the_documented_model(tmp_path):
    hs, tp, occ = operability.read_scatter(operability.EXAMPLE_SCATTER)
    h2, t2, o2 = operability.illustrative_scatter()
    assert np.array_equal(hs, h2) and np.array_equal(tp, t2) and np.array_equal(occ, o2)
    assert 99000 < occ.sum() <= 100000
    assert "ILLUSTRATIVE" in operability.EXAMPLE_SCATTER.read_text().splitlines()[0]


# ---- real clusters --------------------------------------------------------------------

def _rows(out):
    return sweep.read_table(out).to_pylist()


@needs_libs
def test_six_points_on_a_two_worker_local_cluster_then_a_rerun_does_no_work(tmp_path):
    from stilldeck_emu.sweep_worker import worker_state
    out = tmp_path / "res"
    out.mkdir()
    # Hs 4 m at Tp 5 and 6 s is steeper than 1/15: those runs raise and must be in the table
    args = _args(hs="1,4", tp="5:7:1", setpoints="paper", duration=1)
    points, total = sweep.grid_points(args)
    counts = sweep.new_counts(total)
    writer = sweep.ResultWriter(out, batch=4)
    with sweep.dask_client(workers=2) as client:
        assert len(client.nthreads()) == 2 and set(client.nthreads().values()) == {1}
        sweep.run_sweep(client, sweep.pending_points(points, set(), counts), counts, writer, window=3,
                        progress=False)
        states = list(client.run(worker_state).values())
    assert counts["ran"] == 6 and counts["ok"] == 4 and counts["failed"] == 2
    assert len(writer.files) == 2                       # batches of 4: streamed, not written at the end
    rows = _rows(out)
    assert len(rows) == 6 and len({r["key"] for r in rows}) == 6
    bad = sorted((r["hs_m"], r["tp_s"]) for r in rows if r["status"] == "error")
    assert bad == [(4.0, 5.0), (4.0, 6.0)]
    assert all("sea too steep" in r["error"] for r in rows if r["status"] == "error")
    for r in rows:
        if r["status"] == "ok":
            assert r["error"] is None and r["rmse_heave_mm"] > 0 and r["max_pitch_deg"] > 0
            assert r["faults"] == "0,0,0,0,0,0" and r["regime"] == "ideal" and r["git_rev"]
            assert r["setpoints"] == "paper" and r["duration_s"] == 1.0
    # every worker loaded the firmware library and the kernel once, however many points it ran
    assert [(s["fw_loads"], s["hil_loads"]) for s in states] == [(1, 1), (1, 1)]
    assert sum(s["points"] for s in states) == 4
    # the same command again: every point is already there, no cluster, no new file
    p = _cli("sweep", "--hs", "1,4", "--tp", "5:7:1", "--setpoints", "paper", "--duration", "1",
             "--out", str(out), "--json", "--workers", "2")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert (d["skipped"], d["ran"], d["workers"], d["files"], d["rows_in_dir"]) == (6, 0, 0, [], 6)


@needs_libs
def test_four_points_on_a_dask_scheduler_and_two_dask_workers(tmp_path):
    sched_file = tmp_path / "scheduler.json"
    procs = []
    env = dict(os.environ, PYTHONUNBUFFERED="1")

    def start(*cmd):
        procs.append(subprocess.Popen([str(BIN / "dask"), *cmd], stdout=subprocess.DEVNULL,
                                      stderr=open(tmp_path / ("dask-%d.log" % len(procs)), "w"), env=env))
    try:
        start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file))
        t0 = time.monotonic()
        while not sched_file.exists() and time.monotonic() - t0 < 60:
            assert procs[0].poll() is None, (tmp_path / "dask-0.log").read_text()
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for _ in range(2):
            start("worker", "--scheduler-file", str(sched_file), "--nthreads", "1", "--nworkers", "1",
                  "--no-dashboard", "--host", "127.0.0.1")
        pts = tmp_path / "points.json"
        pts.write_text(json.dumps([{"hs": 1.0, "tp": 7.0, "heading": 0}, {"hs": 1.5, "tp": 8.0, "heading": 45},
                                   {"hs": 2.0, "tp": 9.0, "heading": 90},
                                   {"hs": 9.0, "tp": 9.0, "heading": 90}]))     # beyond the sea model: raises
        out = tmp_path / "res"
        argv = ("sweep", "--points", str(pts), "--setpoints", "paper", "--duration", "1", "--out", str(out),
                "--scheduler", address, "--csv", "--json")
        p = _cli(*argv)
        assert p.returncode == 0, p.stderr
        d = json.loads(p.stdout)
        assert (d["ran"], d["ok"], d["failed"], d["scheduler"]) == (4, 3, 1, address)
        assert d["workers"] >= 1
        rows = _rows(out)
        assert len(rows) == 4
        err = [r for r in rows if r["status"] == "error"]
        assert len(err) == 1 and err[0]["hs_m"] == 9.0 and "out of range" in err[0]["error"]
        assert (out / "results.csv").read_text().count("\n") == 5
        p = _cli(*argv)
        assert p.returncode == 0, p.stderr
        assert (json.loads(p.stdout)["ran"], json.loads(p.stdout)["skipped"]) == (0, 4)
        assert len(_rows(out)) == 4
    finally:
        for pr in reversed(procs):
            pr.terminate()
        for pr in procs:
            try:
                pr.wait(timeout=20)
            except subprocess.TimeoutExpired:
                pr.kill()
                pr.wait()
