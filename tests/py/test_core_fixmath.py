"""Fixed-point approximations (firmware/core/fixmath.c) against numpy float64."""
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from core_helpers import lib

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.mark.timeout(60)
def test_sin_cos_within_2_lsb_everywhere():
    ffi, lb = lib()
    a = np.arange(65536)
    s = np.array([lb.sd_host_sin_q15(int(x)) for x in a]) / 32768.0
    c = np.array([lb.sd_host_cos_q15(int(x)) for x in a]) / 32768.0
    th = a * 2 * np.pi / 65536
    assert np.max(np.abs(s - np.sin(th))) <= 2 / 32768
    assert np.max(np.abs(c - np.cos(th))) <= 2 / 32768


@pytest.mark.timeout(60)
def test_tanh_and_g_bounds():
    ffi, lb = lib()
    x = np.linspace(-10, 10, 40001)
    xq = np.round(x * 65536).astype(np.int64)
    t = np.array([lb.sd_host_tanh_q16(int(v)) for v in xq]) / 65536.0
    g = np.array([lb.sd_host_g_q16(int(v)) for v in xq]) / 65536.0
    assert np.max(np.abs(t - np.tanh(xq / 65536.0))) <= 2 / 65536
    assert np.max(np.abs(g - 0.5 * (1 + np.tanh(xq / 65536.0)))) <= 1.25 / 65536
    assert np.all(np.diff(t) >= 0)                      # monotonic


@pytest.mark.timeout(30)
def test_sqrt_recip_saturation():
    ffi, lb = lib()
    rng = np.random.default_rng(0)
    for v in rng.integers(0, 2**63, 2000, dtype=np.uint64):
        r = lb.sd_host_isqrt64(int(v))
        assert r * r <= int(v) < (r + 1) ** 2
    for v in rng.integers(256, 2**31, 2000):
        exact = 2**40 / int(v)
        assert abs(lb.sd_host_recip_q40(int(v)) - exact) <= 1 + exact * 2**-29
    assert lb.sd_host_add_sat(2**31 - 1, 1) == 2**31 - 1
    assert lb.sd_host_sub_sat(-2**31, 1) == -2**31
    assert lb.sd_host_mul_q16(-2**31, -2**31) == 2**31 - 1


@pytest.mark.timeout(30)
def test_tables_match_generator():
    """firmware/core/fixmath_tab.c is what fixmath_tab.py generates (no drift)."""
    gen = subprocess.run([sys.executable, str(ROOT / "firmware/core/fixmath_tab.py"), "--stdout"],
                         capture_output=True, text=True, timeout=20, check=True).stdout
    assert gen == (ROOT / "firmware/core/fixmath_tab.c").read_text()
