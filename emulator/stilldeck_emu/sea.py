"""Sea state: wave spectra, their discretisation into random-phase components,
and a fast vectorised sum-of-cosines evaluator.

Units: angular frequency omega in rad/s, spectral density S(omega) in m^2 s/rad
(one-sided, so that m0 = integral S d omega = (Hs/4)^2), heights in m.

The spectra follow the usual (DNV-RP-C205 section 3.5) parametrisation by the
significant wave height Hs and the peak period Tp:

    S_PM(w) = 5/16 Hs^2 wp^4 w^-5 exp(-5/4 (w/wp)^-4)              Pierson-Moskowitz
    S_J(w)  = A_g S_PM(w) g^exp(-(w-wp)^2 / (2 s^2 wp^2))            JONSWAP
    A_g = 1 - 0.287 ln(g),  s = 0.07 (w <= wp), 0.09 (w > wp),  g = gamma = 3.3

A record is the sum of N components a_i cos(w_i t + phi_i) with
a_i = sqrt(2 S(w_i) dw) and phases uniform in [0, 2 pi) from the seed. Equal
bins in omega, each component's frequency drawn uniformly inside its bin, so
the frequencies are incommensurate and the record does not repeat (equal
spacing would repeat every 2 pi / dw, a few minutes).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRAVITY = 9.81  # m/s^2
SPECTRA = ("jonswap", "pm")

# Frequency band of the discretisation, as multiples of the peak frequency.
# Below 0.5 wp the PM shape carries exp(-20) of its peak; above 6 wp the
# omega^-5 tail holds 1.25/6^4 = 0.1 % of m0.
BAND_LO = 0.5
BAND_HI = 6.0
DEFAULT_COMPONENTS = 320


def pierson_moskowitz(omega, hs: float, tp: float):
    """Pierson-Moskowitz spectrum S(omega) [m^2 s/rad] for Hs [m], Tp [s]."""
    w = np.asarray(omega, dtype=float)
    wp = 2.0 * np.pi / tp
    out = np.zeros_like(w)
    pos = w > 0
    wr = w[pos] / wp
    out[pos] = 5.0 / 16.0 * hs**2 * wp**4 * w[pos] ** -5 * np.exp(-1.25 * wr**-4)
    return out


def jonswap(omega, hs: float, tp: float, gamma: float = 3.3):
    """JONSWAP spectrum S(omega) [m^2 s/rad]; gamma = 1 gives Pierson-Moskowitz."""
    w = np.asarray(omega, dtype=float)
    wp = 2.0 * np.pi / tp
    sigma = np.where(w <= wp, 0.07, 0.09)
    peak = gamma ** np.exp(-((w - wp) ** 2) / (2.0 * sigma**2 * wp**2))
    a_gamma = 1.0 - 0.287 * np.log(gamma)
    return a_gamma * pierson_moskowitz(w, hs, tp) * peak


def spectrum(name: str, omega, hs: float, tp: float, gamma: float = 3.3):
    """Evaluate the named spectrum ("jonswap" or "pm")."""
    if name == "jonswap":
        return jonswap(omega, hs, tp, gamma)
    if name == "pm":
        return pierson_moskowitz(omega, hs, tp)
    raise ValueError(f"unknown spectrum {name!r}; valid: {', '.join(SPECTRA)}")


def spectral_moment(omega, s, n: int = 0) -> float:
    """n-th spectral moment m_n = integral omega^n S(omega) d omega (trapezoid)."""
    w = np.asarray(omega, dtype=float)
    f = w**n * np.asarray(s, dtype=float)
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(w)))


@dataclass(frozen=True)
class WaveComponents:
    """Discretised sea: component i is amp[i] cos(omega[i] t + phase[i])."""

    omega: np.ndarray  # rad/s, wave (absolute) frequency
    amp: np.ndarray    # m
    phase: np.ndarray  # rad
    d_omega: float     # bin width, rad/s

    @property
    def k(self) -> np.ndarray:
        """Deep-water wave number k = omega^2 / g [rad/m]."""
        return self.omega**2 / GRAVITY

    @property
    def m0(self) -> float:
        """Variance of the discretised elevation, sum a_i^2 / 2 [m^2]."""
        return float(np.sum(self.amp**2) / 2.0)


def discretise(hs: float, tp: float, seed: int, *, name: str = "jonswap",
               gamma: float = 3.3, n: int = DEFAULT_COMPONENTS) -> WaveComponents:
    """Random-phase, random-frequency discretisation of a spectrum.

    The band [BAND_LO wp, BAND_HI wp] is cut into n equal bins; each bin gets
    one component at a frequency uniform inside it, amplitude
    sqrt(2 S(w_i) dw) and a phase uniform in [0, 2 pi). Deterministic for seed.
    """
    wp = 2.0 * np.pi / tp
    edges = np.linspace(BAND_LO * wp, BAND_HI * wp, n + 1)
    dw = float(edges[1] - edges[0])
    rng = np.random.default_rng(seed)
    omega = edges[:-1] + rng.uniform(0.0, 1.0, n) * dw
    phase = rng.uniform(0.0, 2.0 * np.pi, n)
    amp = np.sqrt(2.0 * spectrum(name, omega, hs, tp, gamma) * dw)
    return WaveComponents(omega=omega, amp=amp, phase=phase, d_omega=dw)


def sum_of_cosines_reference(t, omega, phase, coef, *, chunk: int = 4096) -> np.ndarray:
    """y[:, m] = Re sum_n coef[n, m] exp(j (omega[n] t + phase[n])), directly.

    t: (T,) times; omega, phase: (N,); coef: (N, M) complex amplitudes.
    One cos and one sin per sample and component, in chunks of `chunk`
    samples. The readable reference for sum_of_cosines. Returns (T, M).
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    coef = np.asarray(coef, dtype=complex)
    cre = np.ascontiguousarray(coef.real)
    cim = np.ascontiguousarray(coef.imag)
    out = np.empty((t.size, coef.shape[1]))
    for i in range(0, t.size, chunk):
        arg = np.multiply.outer(t[i:i + chunk], omega)
        arg += phase
        out[i:i + chunk] = np.cos(arg) @ cre - np.sin(arg) @ cim
    return out


_BLOCK_CACHE: dict = {}


def _block_rotations(dt: float, m: int, omega: np.ndarray):
    """exp(j omega k dt) for k < m, split in real and imaginary parts (cached)."""
    key = (dt, m, omega.tobytes())
    hit = _BLOCK_CACHE.get(key)
    if hit is None:
        arg = np.multiply.outer(dt * np.arange(m), omega)
        hit = (np.cos(arg), np.sin(arg))
        if len(_BLOCK_CACHE) >= 4:  # a few grids (scenarios x sample rates)
            _BLOCK_CACHE.pop(next(iter(_BLOCK_CACHE)))
        _BLOCK_CACHE[key] = hit
    return hit


def sum_of_cosines(t, omega, phase, coef, *, chunk: int = 2048) -> np.ndarray:
    """Same as sum_of_cosines_reference, faster on uniformly spaced times.

    On a uniform grid t_i = t_0 + i dt, exp(j w t_{c+k}) = exp(j w t_c)
    exp(j w k dt): the second factor is the same for every chunk, so it is
    computed once and each chunk costs one matrix product instead of a cos and
    a sin per sample and component. Other time vectors use the reference.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    omega = np.ascontiguousarray(omega, dtype=float)
    if t.size < 64:
        return sum_of_cosines_reference(t, omega, phase, coef)
    d = np.diff(t)
    dt = float(d[0])
    if dt <= 0 or np.max(np.abs(d - dt)) > 1e-9 * max(dt, 1e-300) + 1e-12:
        return sum_of_cosines_reference(t, omega, phase, coef)
    # The grid's mean spacing, rounded to 12 digits so that chunks of one grid
    # share the cached rotations (the rounding moves a sample by < 1e-12 dt k).
    dt = float(f"{(t[-1] - t[0]) / (t.size - 1):.12g}")
    coef = np.asarray(coef, dtype=complex)
    m = int(chunk)
    rc, rs = _block_rotations(dt, m, omega)
    out = np.empty((t.size, coef.shape[1]))
    for i in range(0, t.size, m):
        n = min(m, t.size - i)
        z = np.exp(1j * (omega * (t[0] + i * dt) + phase))
        w = coef * z[:, None]
        out[i:i + n] = rc[:n] @ w.real - rs[:n] @ w.imag
    return out
