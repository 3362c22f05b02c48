"""The product's kinematics (host/stilldeck/kinematics.py) and the rule that
the product never imports the test bench (stilldeck_emu)."""
import ast
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from stilldeck import kinematics as kin

pytestmark = pytest.mark.timeout(60)

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
HOST = os.path.join(ROOT, "host")


def test_emulator_reexports_the_product_kinematics():
    from stilldeck_emu import stewart
    for name in ("inverse_kinematics", "jacobian", "forward_kinematics", "compensating_pose",
                 "compensating_leg_lengths", "compensating_legs_and_rates", "stroke_um", "check_stroke",
                 "rotation", "StrokeError", "BASE_JOINTS", "TOP_JOINTS", "HOME_HEIGHT_M", "LEG_NEUTRAL_M"):
        assert getattr(stewart, name) is getattr(kin, name), name


def test_vectorised_legs_match_the_scalar_path_and_finite_differences():
    rng = np.random.default_rng(7)
    q = rng.normal(size=(50, 3)) * [0.05, 0.06, 0.06]
    qd = rng.normal(size=(50, 3)) * [0.2, 0.1, 0.1]
    s, v = kin.compensating_strokes_and_rates(q, qd)
    for i in range(0, 50, 7):
        legs, rates = kin.compensating_legs_and_rates(*q[i], *qd[i])
        assert np.allclose(s[i], (np.array(legs) - kin.LEG_NEUTRAL_M) * 1e6, atol=1e-6)
        assert np.allclose(v[i], np.array(rates) * 1e6, atol=1e-6)
    eps = 1e-7
    s2, _ = kin.compensating_strokes_and_rates(q + eps * qd, qd)
    assert np.allclose((s2 - s) / eps, v, rtol=1e-5, atol=1e-3)
    # the heave gain -dL/dh of TiltGeometry.legs
    g = kin.TiltGeometry(q[:, 1], q[:, 2])
    _, _, gain = g.legs(q[:, 0])
    s3, _ = kin.compensating_strokes_and_rates(q + [eps, 0, 0], qd)
    assert np.allclose(-(s3 - s) * 1e-6 / eps, gain, rtol=1e-5)


def test_heave_interval_puts_each_leg_exactly_on_its_limit():
    roll, pitch = math.radians(3.0), math.radians(-4.0)
    lo, hi = kin.heave_interval(roll, pitch, 0.330, 0.520)
    for i in range(6):
        assert kin.compensating_leg_lengths(hi[i], roll, pitch)[i] == pytest.approx(0.330, abs=1e-12)
        assert kin.compensating_leg_lengths(lo[i], roll, pitch)[i] == pytest.approx(0.520, abs=1e-12)
    h_lo, h_hi = lo.max(), hi.min()
    legs = kin.compensating_leg_lengths(np.linspace(h_lo, h_hi, 11), roll, pitch)
    assert legs.min() >= 0.330 - 1e-12 and legs.max() <= 0.520 + 1e-12
    # a tilt that needs more than the stroke on its own leaves no heave at all
    lo, hi = kin.heave_interval(math.radians(25), 0.0, 0.330, 0.520)
    assert lo.max() > hi.min()


def test_motor_speed_clamp_in_stroke_units():
    # 150 rad/s (the former firmware default) is 159 mm/s of stroke
    assert kin.speed_um_s_from_mrad_s(150000) == pytest.approx(159155, abs=1)


def _host_modules():
    out = []
    for dirpath, _, files in os.walk(os.path.join(HOST, "stilldeck")):
        for f in sorted(files):
            if f.endswith(".py"):
                rel = os.path.relpath(os.path.join(dirpath, f), HOST)[:-3].replace(os.sep, ".")
                out.append((os.path.join(dirpath, f), rel[:-len(".__init__")] if rel.endswith(".__init__") else rel))
    return out


def test_host_package_never_imports_the_emulator_ast_scan():
    bad = []
    for path, _ in _host_modules():
        tree = ast.parse(open(path, encoding="utf-8").read(), path)
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            elif isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) in (
                    "import_module", "__import__") and node.args and isinstance(node.args[0], ast.Constant):
                names = [str(node.args[0].value)]
            bad += [f"{os.path.relpath(path, ROOT)}:{node.lineno} {n}" for n in names
                    if n == "stilldeck_emu" or n.startswith("stilldeck_emu.")]
    assert not bad, bad
    assert len(_host_modules()) >= 10


_GUARD = r"""
import importlib, importlib.abc, sys
class Refuse(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "stilldeck_emu" or name.startswith("stilldeck_emu."):
            raise ImportError("the product imported the test bench: " + name)
        return None
sys.meta_path.insert(0, Refuse())
for m in sys.argv[1:]:
    importlib.import_module(m)
from stilldeck import cli
for argv in (["--help"], ["compensate", "--help"]):
    try:
        cli.main(argv)
    except SystemExit:
        pass
print("ok", len(sys.argv) - 1)
"""


def test_host_package_imports_and_runs_with_the_emulator_refused():
    mods = [m for _, m in _host_modules()]
    env = dict(os.environ, PYTHONPATH=HOST)
    p = subprocess.run([sys.executable, "-c", _GUARD] + mods, capture_output=True, text=True, timeout=60,
                       env=env, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.strip().endswith(f"ok {len(mods)}")
    # and the guard does refuse: the emulator itself imports only with it off
    p = subprocess.run([sys.executable, "-c", _GUARD, "stilldeck_emu.stewart"], capture_output=True, text=True,
                       timeout=60, env=env, cwd=ROOT)
    assert p.returncode != 0 and "the product imported the test bench" in p.stderr
