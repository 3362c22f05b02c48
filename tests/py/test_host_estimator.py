"""The online deck estimator (host/stilldeck/estimator.py): it identifies the motion's
components from the samples alone and predicts ahead. Synthetic motion: sums of
sines with noise, at the MRU's 200 Hz."""
import math

import numpy as np
import pytest

from stilldeck.estimator import OnlineDeckEstimator

RATE_HZ = 200.0


def _feed(est, t, y):
    for i in range(t.size):
        est.update(t[i], y[0, i], y[1, i], y[2, i])


def _sines(t, comps):
    return sum(a * np.sin(w * t + p) for w, a, p in comps)


# three components per dof, none of them on the estimator's start grid, with
# white noise of 10 % (heave) and 5 % (roll, pitch) of the largest amplitude
HEAVE = ((0.55, 0.030, 0.3), (0.90, 0.016, 1.9), (1.45, 0.009, 4.0))
ROLL = ((0.63, 0.020, 2.2), (1.05, 0.012, 0.1), (1.70, 0.006, 5.1))
PITCH = ((0.48, 0.018, 1.0), (0.80, 0.011, 3.3), (1.30, 0.007, 0.7))
NOISE = (0.003, 0.001, 0.0009)


@pytest.fixture(scope="module")
def synthetic():
    rng = np.random.default_rng(11)
    t = np.arange(0.0, 240.0, 1.0 / RATE_HZ)
    clean = np.array([_sines(t, HEAVE), _sines(t, ROLL), _sines(t, PITCH)])
    y = clean + rng.standard_normal(clean.shape) * np.array(NOISE)[:, None]
    est = OnlineDeckEstimator()
    _feed(est, t, y)
    return est, t, clean


@pytest.mark.timeout(300)
def test_identifies_the_component_frequencies_within_2_percent(synthetic):
    est, _, _ = synthetic
    for dof, comps in enumerate((HEAVE, ROLL, PITCH)):
        found = [w for w, _ in est.components(dof)[:3]]
        for w_true, _, _ in comps:
            best = min(found, key=lambda w: abs(w - w_true))
            assert abs(best - w_true) <= 0.02 * w_true, (dof, w_true, found)


@pytest.mark.timeout(300)
def test_measures_the_noise_it_was_not_told(synthetic):
    est, _, _ = synthetic
    assert np.allclose(np.sqrt(est._r), NOISE, rtol=0.1)


@pytest.mark.timeout(120)
def test_pure_sine_predicted_100_ms_ahead():
    """The regular case's 2.1 s, 60 mm sine, clean: after 90 s the prediction 100 ms
    ahead is within 0.1 % of the amplitude (the quadratic fit of the master: 0.5 %)."""
    w, a = 2 * math.pi / 2.1, 0.060
    t = np.arange(0.0, 120.0, 1.0 / RATE_HZ)
    est = OnlineDeckEstimator()
    err = []
    for ti in t:
        est.update(ti, a * math.sin(w * ti), 0.0, 0.0)
        if ti >= 90.0:
            err.append(est.predict(0.1)[0] - a * math.sin(w * (ti + 0.1)))
    assert math.sqrt(np.mean(np.square(err))) < 1e-3 * a
    assert abs(est.components(0)[0][0] - w) < 1e-3 * w


@pytest.mark.timeout(60)
def test_velocity_is_the_derivative_of_the_prediction(synthetic):
    est, _, _ = synthetic
    p0, p1 = np.array(est.predict(0.05)), np.array(est.predict(0.05 + 1e-5))
    assert np.allclose((p1[:3] - p0[:3]) / 1e-5, p0[3:], rtol=1e-3, atol=1e-7)


def test_master_interface_and_latency():
    est = OnlineDeckEstimator(latency_s=0.005)
    assert not est.ready and est.predict(0.0) == (0.0,) * 6
    est.update(1.0, 0.01, 0.0, 0.0)
    assert est.ready and est.t_last == 1.0
    assert est.predict_at(1.02) == est.predict(0.02)


def test_bad_input_is_rejected():
    est = OnlineDeckEstimator()
    est.update(0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="time must increase"):
        est.update(0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="non-finite"):
        est.update(0.005, float("nan"), 0.0, 0.0)
    with pytest.raises(ValueError, match="latency"):
        OnlineDeckEstimator(latency_s=-1.0)
    with pytest.raises(ValueError, match="components"):
        OnlineDeckEstimator(components=0)
    with pytest.raises(ValueError, match="betas"):
        OnlineDeckEstimator(betas=(0.1, -1.0))


def test_host_does_not_import_the_emulator():
    import ast
    import pathlib
    import stilldeck.estimator as mod
    tree = ast.parse(pathlib.Path(mod.__file__).read_text())
    names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert not any(x.startswith("stilldeck_emu") for x in names)


class _ReferenceEstimator(OnlineDeckEstimator):
    """The filter step as first written (np.mean, np.clip, exp every step): the
    estimator's speed rewrites (issue 15) must give the same numbers bit for bit."""

    def _propagate(self, dt):
        self._rho_cache.clear()
        super()._propagate(dt)

    def _correct(self, yb, n_mean, dts):
        x, p, k = self._x, self._p, self.k
        off = (np.arange(n_mean) - 0.5 * (n_mean - 1)) * dts
        g = np.cos(x[:, self._sw][:, :, None] * off).mean(axis=2)
        ph = (p[:, :, :k] * g[:, None, :]).sum(axis=2) + p[:, :, -1]
        r = (np.maximum(np.asarray(self._r), self._r_floor) / n_mean)[self._dof_b]
        gain = ph / ((ph[:, :k] * g).sum(axis=1) + ph[:, -1] + r)[:, None]
        x += gain * (yb - (x[:, :k] * g).sum(axis=1) - x[:, -1])[:, None]
        p -= gain[:, :, None] * ph[:, None, :]
        self._p = 0.5 * (p + p.transpose(0, 2, 1))
        lo, hi = self.OMEGA_BAND
        np.clip(x[:, self._sw], lo, hi, out=x[:, self._sw])


@pytest.mark.timeout(300)
def test_speed_rewrites_are_bit_identical_to_the_reference():
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 40.0, 1.0 / RATE_HZ)
    y = np.array([_sines(t, HEAVE), _sines(t, ROLL), _sines(t, PITCH)])
    y += rng.standard_normal(y.shape) * np.array(NOISE)[:, None]
    fast, ref = OnlineDeckEstimator(latency_s=0.01), _ReferenceEstimator(latency_s=0.01)
    for i in range(t.size):
        fast.update(t[i], y[0, i], y[1, i], y[2, i])
        ref.update(t[i], y[0, i], y[1, i], y[2, i])
        if i % 97 == 0:
            assert fast.predict(0.05) == ref.predict(0.05)
    assert np.array_equal(fast._x, ref._x) and np.array_equal(fast._p, ref._p)
    assert fast.steps == ref.steps > 0
