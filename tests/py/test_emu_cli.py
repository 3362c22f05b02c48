"""stilldeck-emu command line: results and bad input (subprocesses with timeouts)."""
import csv
import json
import os
import subprocess
import sys

import pytest
from emu_helpers import needs_libs

pytestmark = pytest.mark.timeout(180)


def _run(*args, timeout=120):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, "-m", "stilldeck_emu.cli", *args], capture_output=True,
                          text=True, timeout=timeout, env=env)


@pytest.mark.parametrize("args, needle", [
    (["run", "--scenario", "no-such-sea", "--controller", "pid"], "invalid choice"),
    (["run", "--scenario", "regular", "--controller", "pid", "--duration", "-2"], "positive"),
    (["run", "--scenario", "regular", "--controller", "pid", "--duration", "nan"], "positive"),
    (["run", "--scenario", "regular", "--controller", "lqr"], "invalid choice"),
    (["run", "--scenario", "irregular", "--controller", "pid", "--hs", "-1"], "hs"),
    (["run", "--scenario", "irregular", "--controller", "pid", "--tp", "1"], "tp"),
    (["ik", "--pose", "0,0,200,0,0,0"], "unreachable"),
    (["ik", "--pose", "0,0,0,0,0,60"], "unreachable"),
    (["ik", "--pose", "1,2,3"], "six comma-separated"),
    (["ik", "--pose", "a,b,c,d,e,f"], "not a number"),
    (["ik", "--pose", "0,0,inf,0,0,0"], "finite"),
    (["compare", "--duration", "0"], "positive"),
    (["run", "--scenario", "regular", "--controller", "pid", "--plant", "perfect"], "invalid choice"),
    (["run", "--scenario", "regular", "--controller", "pid", "--plant", "nonideal", "--ideal-plant"],
     "not allowed with"),
    (["run", "--scenario", "regular", "--controller", "pid", "--plant-seed", "-3"], "0..4294967295"),
    (["run", "--scenario", "regular", "--controller", "pid", "--out", "/dev/null/x"], "cannot use --out"),
])
def test_bad_input_clear_message_nonzero_exit(args, needle):
    p = _run(*args)
    assert p.returncode != 0
    assert needle in p.stderr
    assert "Traceback" not in p.stderr


def test_ik_json():
    p = _run("ik", "--pose", "0,0,0,0,0,0", "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["leg_lengths_mm"] == [426.0] * 6
    p = _run("ik", "--pose=-10,5,20,1,-2,3", "--json")
    legs = json.loads(p.stdout)["leg_lengths_mm"]
    assert len(legs) == 6 and all(326 < v < 526 for v in legs) and len(set(legs)) == 6


def test_help_everywhere():
    for sub in ([], ["run"], ["compare"], ["ik"]):
        p = _run(*sub, "--help")
        assert p.returncode == 0 and "usage" in p.stdout


@needs_libs
def test_run_json_keys_and_out(tmp_path):
    p = _run("run", "--scenario", "irregular", "--controller", "bppid", "--duration", "2", "--seed", "5",
             "--json", "--out", str(tmp_path))
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert set(d) == {"scenario", "controller", "seed", "regime", "duration_s", "wall_s", "realtime_factor",
                      "rmse", "max_abs", "uncompensated_rmse", "faults", "range_errors", "envelope", "preroll"}
    assert d["envelope"]["policy"] == "saturate" and d["envelope"]["hard_clips"] == 0
    from stilldeck_emu.plant import DEFAULT_PLANT
    assert d["regime"] == DEFAULT_PLANT == "nonideal"
    # the default plant: the legs stood anywhere at power-up; they homed together in the
    # pre-roll (two homings, the index at the same count), clear of the end stops (-100 mm),
    # and stood at mid-stroke before t = 0
    pre = d["preroll"]
    assert not pre.get("homing_error") and pre["homing_s"] > 5 and pre["return_s"] > 1, pre
    assert all(abs(c) <= 1 for c in pre["home_count_repeat"]), pre
    assert all(-91_000 < o < -83_000 for o in pre["home_offset_um"]), pre
    assert -100 < pre["stroke_min_mm"] < -90 and pre["ready_s"] < pre["preroll_s"], pre
    assert d["faults"] == [0] * 6 and d["range_errors"] == 0
    for k in ("rmse", "max_abs", "uncompensated_rmse"):
        assert set(d[k]) == {"heave_mm", "roll_deg", "pitch_deg"}
    assert d["scenario"] == "irregular" and d["seed"] == 5 and d["duration_s"] == 2.0
    assert d["rmse"]["heave_mm"] < d["uncompensated_rmse"]["heave_mm"] / 10
    with open(tmp_path / "timeseries.csv") as f:
        rows = list(csv.DictReader(f))
    need = ["t_s", "wave_elevation_m", "deck_heave_mm", "deck_roll_deg", "deck_pitch_deg", "top_heave_mm",
            "top_roll_deg", "top_pitch_deg"] + ["leg%d_mm" % i for i in range(1, 7)] + ["kp1", "ki1", "kd1"]
    assert all(c in rows[0] for c in need)
    assert len(rows) == 400
    assert 326 < float(rows[-1]["leg3_mm"]) < 526
    for png in ("deviation.png", "gains.png"):
        assert (tmp_path / png).stat().st_size > 1000


@needs_libs
def test_compare_writes_results(tmp_path):
    out = tmp_path / "results.md"
    p = _run("compare", "--duration", "2", "--setpoints", "paper", "--results", str(out), timeout=400)
    assert p.returncode == 0, p.stderr
    assert "paper BP-PID" in p.stdout and "PID+FF RMSE" in p.stdout and p.stdout.count("heave [mm]") == 4
    text = out.read_text()
    for case in ("regular", "irregular", "regular-noise", "irregular-noise"):
        assert "| %s | heave [mm] |" % case in text
        assert (tmp_path / "results" / ("paper_%s_deviation.png" % case)).stat().st_size > 1000
    assert "0.1123" in text      # the paper's irregular BP-PID heave figure beside ours, in its regime
    assert "idealisation" in text and "voltage use" in text


@needs_libs
def test_compare_prints_no_paper_figures_beside_other_regimes(tmp_path):
    p = _run("compare", "--duration", "1", "--setpoints", "plain", "--controllers", "pid,bppid", "--no-write",
             "--ideal-plant", timeout=300)
    assert p.returncode == 0, p.stderr
    assert "paper" not in p.stdout.split("plain setpoints:")[1] and "ratio vs PID" in p.stdout


@needs_libs
def test_bench_prints_one_json_line():
    p = subprocess.run([sys.executable, "-m", "stilldeck_emu.bench", "--duration", "0.5"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.strip().splitlines()
    assert len(lines) == 1
    d = json.loads(lines[0])
    assert d["realtime_factor"] > 0 and d["cpu_realtime_factor"] > 0
    assert set(d["by_scenario"]) == {"regular", "irregular"}
    assert d["current_loop_hz"] == 20000 and d["legs"] == 6


@needs_libs
def test_run_json_reports_drive_faults():
    # 24 V on a 310 V drive: every leg latches bus under-voltage, and the JSON says so
    p = _run("run", "--scenario", "regular", "--controller", "pid", "--duration", "1", "--vbus", "24", "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert all(f & 32 for f in d["faults"]), d["faults"]
    assert "vbus_under" in p.stderr


def test_compare_refuses_an_unwritable_results_path_before_running():
    p = _run("compare", "--duration", "0.2", "--results", "/proc/nope/results.md", timeout=60)
    assert p.returncode != 0 and "cannot write results" in p.stderr
    assert "running" not in p.stderr


@needs_libs
def test_plant_regime_options_label_the_result():
    p = _run("run", "--scenario", "regular", "--controller", "pid", "--duration", "0.5", "--ideal-plant", "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["regime"] == "ideal"
    # on the non-ideal plant (another plant seed) the drives calibrate, align and home in the
    # pre-roll and the run ends normally; the output names the plant and the pre-roll
    p = _run("run", "--scenario", "regular", "--controller", "pid", "--duration", "0.5", "--plant", "nonideal",
             "--plant-seed", "7")
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    assert "plant nonideal" in p.stdout and "homing" in p.stdout and "HOMING FAILED" not in p.stdout
    p = _run("serve", "--help")
    assert p.returncode == 0 and "--ideal-plant" in p.stdout and "--plant-seed" in p.stdout


@needs_libs
def test_sea_beyond_the_stroke_ends_in_a_clear_error_not_impossible_angles():
    """Issue 10's reproduction (ideal plant, no brakes, no workspace limiter:
    --envelope-policy off): before the fix the JSON reported roll 152 deg and
    pitch 86 deg; now the run stops where the platform leaves its valid
    configurations, with one error line and exit status 1. (With the limiter,
    the default, the same sea runs to the end: test_can_via.py, docs/host-tool.md.)"""
    p = _run("run", "--scenario", "irregular", "--controller", "pid", "--hs", "6", "--tp", "9", "--duration", "33",
             "--ideal-plant", "--envelope-policy", "off", "--json", timeout=170)
    assert p.returncode == 1, (p.returncode, p.stderr[-500:])
    assert "error: platform left its valid configurations at t = " in p.stderr and "(plant ideal)" in p.stderr
    assert "joint" in p.stderr and "Traceback" not in p.stderr and p.stdout == ""
