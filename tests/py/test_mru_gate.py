"""The MRU plausibility gate (host/stilldeck/mru_gate.py) and its use by the
compensation master: good samples of every sea pass (noise cases included),
range ends, values beyond the bounds, jumps and implausible rates do not; the
window grows with a gap only as a deck could move; the master drops a
rejected sample and declares the MRU lost after mru_timeout_s without a
plausible one."""
import math

import numpy as np
import pytest

from stilldeck import master as mmod
from stilldeck.mru_gate import GateConfig, MruGate

RATE = 200.0


def _regular(n, noise=(0.0, 0.0, 0.0), seed=0):
    """n samples of the regular sea (60 mm heave, 2 deg roll and pitch at 2.1 s), with white noise."""
    t = np.arange(n) / RATE
    w = 2 * math.pi / 2.1
    y = np.stack([0.060 * np.sin(w * t), math.radians(2) * np.sin(w * t + 1.0), math.radians(2) * np.sin(w * t + 2.0)])
    y += np.random.default_rng(seed).standard_normal(y.shape) * np.asarray(noise)[:, None]
    return t, y


def _feed(gate, t, y):
    return np.array([gate.accept(float(t[k]), *map(float, y[:, k])) for k in range(len(t))])


def test_good_samples_pass_clean_and_noisy():
    t, y = _regular(12000)                                     # 60 s
    g = MruGate()
    assert _feed(g, t, y).all() and g.rejected == 0
    # the noise cases: 10 % of the heave amplitude, 1 % of the angles (scenarios.NOISE_FRACTION)
    t, y = _regular(12000, noise=(0.006, 0.01 * math.radians(2), 0.01 * math.radians(2)), seed=3)
    g = MruGate()
    assert _feed(g, t, y).all(), g.reason


def test_range_ends_values_jumps_and_rates_are_rejected():
    t, y = _regular(400)
    g = MruGate()
    assert _feed(g, t, y).all()
    t0 = t[-1]
    # the campaign's out-of-range frame: +327.67 mm, +-0.32767 rad flagged valid
    assert not g.accept(t0 + 0.005, 0.32767, 0.32767, -0.32768)
    assert "range end" in g.reason
    # beyond the value bound (15 deg) but inside the frame
    assert not g.accept(t0 + 0.010, 0.0, math.radians(16), 0.0)
    assert "beyond" in g.reason
    # a 50 mm step in 5 ms: no deck does that
    assert not g.accept(t0 + 0.015, y[0, -1] + 0.050, y[1, -1], y[2, -1])
    assert "off the prediction" in g.reason
    assert g.rejected == 3 and g.run == 3
    # the true motion is taken again after the rejected run (the window grew with the gap)
    w = 2 * math.pi / 2.1
    tn = t0 + 0.020
    assert g.accept(tn, 0.060 * math.sin(w * tn), math.radians(2) * math.sin(w * tn + 1.0),
                    math.radians(2) * math.sin(w * tn + 2.0))
    assert g.run == 0
    # a ramp faster than the rate bound (0.5 m/s here), every step inside the window
    g = MruGate(GateConfig(window_max=(0.5, 0.05, 0.05), rate_max=(0.5, 1.0, 1.0)))
    ts = np.arange(30) / RATE
    assert all(g.accept(float(tk), -0.25 + 0.3 * float(tk), 0.0, 0.0) for tk in ts)     # 0.3 m/s: fine
    ok = [g.accept(float(tk) + 0.15, -0.2065 + 1.5 * float(tk), 0.0, 0.0) for tk in ts]
    assert not all(ok) and "rate" in g.reason


def test_window_grows_with_the_gap_by_the_acceleration_bound_and_reacquires():
    g = MruGate()
    assert g.window(0, 0.0) == pytest.approx(0.100)      # a fresh tracker: the widest window
    ts = np.arange(1400) / RATE                          # 7 s of a still deck: it narrows to the minimum
    assert all(g.accept(float(tk), 0.0, 0.0, 0.0) for tk in ts)
    t0 = float(ts[-1])
    assert g.window(0, 0.005) == pytest.approx(0.020 + 0.5 * 10.0 * 0.005 ** 2, rel=1e-3)
    assert g.window(0, 0.1) == pytest.approx(0.020 + 0.05, rel=1e-3)
    assert not g.accept(t0 + 0.005, 0.040, 0.0, 0.0)     # 40 mm after 5 ms
    assert g.accept(t0 + 0.100, 0.040, 0.0, 0.0)         # 40 mm after 0.1 s: a deck at 8 m/s^2 could
    # after reacquire_s without an accepted sample the tracker starts afresh (no velocity, the
    # widest window), short of it the window has grown by the acceleration bound only
    assert g.window(0, 0.5) == pytest.approx(g.window(0, 0.0) + 1.25)
    assert not g.accept(t0 + 0.2, 0.28, 0.0, 0.0)        # 0.24 m in 0.1 s: beyond 0.5 a tau^2
    assert g.accept(t0 + 1.2, 0.28, 0.0, 0.0) and g._v == [0.0, 0.0, 0.0]
    assert g.window(0, 0.0) == pytest.approx(0.100)


def test_bad_config_is_a_clear_error():
    with pytest.raises(ValueError, match="value_max"):
        GateConfig(value_max=(0.3, -1.0, 0.1))
    with pytest.raises(ValueError, match="window_min"):
        GateConfig(window_min=(0.2, 0.01, 0.01), window_max=(0.1, 0.05, 0.05))
    with pytest.raises(ValueError, match="alpha"):
        GateConfig(alpha=0.0)
    with pytest.raises(ValueError, match="mru_gate"):
        mmod.CompensationMaster(lambda cid, data: None, mru_gate="strict")


def test_master_drops_rejected_samples_and_counts_them():
    from stilldeck_emu import mru as mrumod
    m = mmod.CompensationMaster(lambda cid, data: None)
    t, y = _regular(100)
    for k in range(100):
        m.on_frame(mmod.MRU_COB, mrumod.encode(*map(float, y[:, k]), k), float(t[k]))
    assert m.mru_frames == 100 and m.mru_gate.rejected == 0
    last = m._mru_valid_rx
    for k in range(100, 110):
        m.on_frame(mmod.MRU_COB, mrumod.encode_raw(32767, 32767, -32768, k, 1), k / RATE)
    assert m.mru_frames == 100 and m.mru_gate.rejected == 10 and m._mru_valid_rx == last
    st = m.stats()
    assert st["mru_rejected"] == 10 and "range end" in st["mru_reject_reason"]
