"""Sea spectra and their discretisation (stilldeck_emu.sea)."""
import math

import numpy as np
import pytest

from stilldeck_emu import sea


@pytest.mark.timeout(30)
@pytest.mark.parametrize("name", ["jonswap", "pm"])
@pytest.mark.parametrize("hs,tp", [(2.5, 7.5), (4.0, 10.0)])
def test_hs_from_long_record(name, hs, tp):
    """Hs = 4 sqrt(m0) of a 3-hour record within 2 % of the requested Hs."""
    c = sea.discretise(hs, tp, seed=0, name=name)
    t = np.arange(0.0, 3 * 3600.0, 0.5)
    eta = sea.sum_of_cosines(t, c.omega, c.phase, c.amp[:, None].astype(complex))[:, 0]
    hs_rec = 4.0 * math.sqrt(np.mean(eta**2))
    assert abs(hs_rec / hs - 1.0) < 0.02, hs_rec
    assert abs(np.mean(eta)) < 0.01 * hs


@pytest.mark.parametrize("name,tol", [("jonswap", 0.02), ("pm", 0.005)])
def test_spectrum_normalisation(name, tol):
    """The analytic spectra integrate to m0 = (Hs/4)^2 (JONSWAP's A_gamma is approximate)."""
    w = np.linspace(1e-3, 30.0, 300001)
    for hs, tp in [(1.0, 5.0), (2.5, 7.5), (6.0, 14.0)]:
        m0 = sea.spectral_moment(w, sea.spectrum(name, w, hs, tp))
        assert abs(4.0 * math.sqrt(m0) / hs - 1.0) < tol


def test_spectral_peak_at_tp():
    w = np.linspace(0.05, 5.0, 200001)
    for tp in (5.0, 7.5, 10.0):
        for name in sea.SPECTRA:
            s = sea.spectrum(name, w, 2.5, tp)
            assert abs(w[np.argmax(s)] / (2 * math.pi / tp) - 1.0) < 1e-3
    # Gamma sharpens the peak: JONSWAP's peak is 3.3 * A_gamma times PM's.
    wp = np.array([2 * math.pi / 7.5])
    ratio = sea.jonswap(wp, 2.5, 7.5)[0] / sea.pierson_moskowitz(wp, 2.5, 7.5)[0]
    assert ratio == pytest.approx(3.3 * (1 - 0.287 * math.log(3.3)))


@pytest.mark.timeout(30)
def test_record_periodogram_peaks_at_tp():
    tp = 7.5
    c = sea.discretise(2.5, tp, seed=3)
    dt, n = 0.5, 1024
    t = np.arange(0.0, 4 * 3600.0, dt)
    eta = sea.sum_of_cosines(t, c.omega, c.phase, c.amp[:, None].astype(complex))[:, 0]
    segs = eta[: eta.size // n * n].reshape(-1, n)
    p = np.mean(np.abs(np.fft.rfft(segs * np.hanning(n), axis=1)) ** 2, axis=0)
    p = np.convolve(p, np.ones(3) / 3, mode="same")  # light smoothing of the estimate
    f = np.fft.rfftfreq(n, dt)
    assert abs(1.0 / f[np.argmax(p)] / tp - 1.0) < 0.05


def test_discretisation_reproducible_and_seeded():
    a = sea.discretise(2.5, 7.5, seed=7)
    b = sea.discretise(2.5, 7.5, seed=7)
    c = sea.discretise(2.5, 7.5, seed=8)
    assert np.array_equal(a.omega, b.omega) and np.array_equal(a.phase, b.phase)
    assert not np.allclose(a.phase, c.phase)
    assert not np.allclose(a.omega, c.omega)


def test_frequencies_randomised_so_record_does_not_repeat():
    """Equal spacing dw would repeat after 2 pi / dw; jittered frequencies do not."""
    c = sea.discretise(2.5, 7.5, seed=0)
    steps = np.diff(c.omega)
    assert steps.std() > 0.2 * steps.mean()
    period = 2 * math.pi / c.d_omega
    t = np.arange(0.0, 600.0, 0.5)
    coef = c.amp[:, None].astype(complex)
    x0 = sea.sum_of_cosines(t, c.omega, c.phase, coef)[:, 0]
    x1 = sea.sum_of_cosines(t + period, c.omega, c.phase, coef)[:, 0]
    assert abs(np.corrcoef(x0, x1)[0, 1]) < 0.5
    # The same amplitudes on an equally spaced grid (multiples of dw) do repeat:
    # the check can tell the two apart.
    centres = (round(c.omega[0] / c.d_omega) + np.arange(c.omega.size)) * c.d_omega
    y0 = sea.sum_of_cosines(t, centres, c.phase, coef)[:, 0]
    y1 = sea.sum_of_cosines(t + period, centres, c.phase, coef)[:, 0]
    assert np.corrcoef(y0, y1)[0, 1] > 0.99


def test_fast_sum_of_cosines_matches_reference():
    rng = np.random.default_rng(1)
    omega = rng.uniform(0.3, 5.0, 200)
    phase = rng.uniform(0, 2 * math.pi, 200)
    coef = rng.normal(size=(200, 3)) + 1j * rng.normal(size=(200, 3))
    for t in (1234.5 + 0.001 * np.arange(5000),           # uniform: block method
              np.sort(rng.uniform(0, 100, 3000)),          # irregular: reference path
              np.array([0.25])):
        fast = sea.sum_of_cosines(t, omega, phase, coef)
        ref = sea.sum_of_cosines_reference(t, omega, phase, coef)
        assert np.max(np.abs(fast - ref)) < 1e-10 * np.max(np.abs(ref))


def test_bad_spectrum_name():
    with pytest.raises(ValueError, match="valid: jonswap, pm"):
        sea.spectrum("bretschneider", [1.0], 2.5, 7.5)
