"""Motion sensor (ideal or a motion reference unit) and the deck-motion
estimator of the setpoint path.

MotionSensor.measure(t, true) turns the true deck motion at sample time t into
what the sensor reports at t: the motion at t - latency, plus a constant bias,
plus white Gaussian noise drawn once per sample, quantised. Sensors:

    ideal  200 Hz, exact, no latency (the paper's Simulink Transform Sensor)
    mru    200 Hz, 5 ms latency, quantised to the CAN frame's 10 um / 10 urad,
           noise std 1 mm heave (model units) and 0.01 deg roll/pitch,
           roll/pitch bias drawn per seed with std 0.02 deg (MRU-class figures,
           assumed, not a particular product)

The noise cases add the case's Gaussian noise (scenarios.NOISE_FRACTION) on
top of either.

DeckEstimator: one steady-state Kalman filter per degree of freedom on a
"wave oscillator" model -- a bank of lightly damped second-order oscillators
whose centre frequencies and variances tile the motion's own encounter
spectrum (one narrow oscillator for the regular cases), plus a slowly
wandering level for offsets and bias. The model follows the sea, so the filter
rejects noise outside the motion's band while passing the motion with little
phase lag; `lag_s(dof)` and `noise_gain(dof)` report both from the filter's
frequency response. `predict(t_ahead)` propagates the oscillators ahead
(exact for the model) and compensates the sensor latency.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DOFS = ("heave", "roll", "pitch")
SENSOR_RATE_HZ = 200.0

MRU_LATENCY_S = 0.005
MRU_NOISE_STD = (1.0e-3, math.radians(0.01), math.radians(0.01))  # heave m, roll rad, pitch rad
MRU_BIAS_STD = (0.0, math.radians(0.02), math.radians(0.02))
MRU_QUANTUM = (1.0e-5, 1.0e-5, 1.0e-5)  # CAN frame: 10 um, 10 urad

# Floors for the estimator's measurement noise (keeps the ideal-sensor filter
# well-posed): 1 um, 1 urad.
MEAS_STD_FLOOR = (1.0e-6, 1.0e-6, 1.0e-6)


def _split_motion(true_motion):
    if hasattr(true_motion, "heave_m"):
        return true_motion.heave_m, true_motion.roll_rad, true_motion.pitch_rad
    h, r, p = true_motion
    return h, r, p


class MotionSensor:
    """A sampled motion sensor: latency, bias, white noise, quantisation."""

    def __init__(self, *, name="ideal", rate_hz=SENSOR_RATE_HZ, latency_s=0.0,
                 noise_std=(0.0, 0.0, 0.0), bias_std=(0.0, 0.0, 0.0), quantum=None, seed=0):
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be positive, got {rate_hz!r}")
        if not (math.isfinite(latency_s) and latency_s >= 0):
            raise ValueError(f"latency_s must be >= 0, got {latency_s!r}")
        self.name = name
        self.rate_hz = float(rate_hz)
        self.latency_s = float(latency_s)
        self.noise_std = np.asarray(noise_std, dtype=float)
        self.quantum = None if quantum is None else np.asarray(quantum, dtype=float)
        self._rng = np.random.default_rng([int(seed), 0x5E450])
        self.bias = self._rng.standard_normal(3) * np.asarray(bias_std, dtype=float)
        self._hist_t = np.empty(0)
        self._hist_x = np.empty((0, 3))

    def total_noise_std(self) -> np.ndarray:
        """Per-sample error std (noise and quantisation) of (heave, roll, pitch)."""
        var = self.noise_std**2
        if self.quantum is not None:
            var = var + self.quantum**2 / 12.0
        return np.sqrt(var)

    def _delayed(self, t, x):
        """The motion at t - latency, from the history of true samples."""
        if self.latency_s == 0.0:
            return x
        if self._hist_t.size and t[0] <= self._hist_t[-1]:
            raise ValueError("MotionSensor.measure: sample times must increase")
        ht = np.concatenate([self._hist_t, t])
        hx = np.concatenate([self._hist_x, x])
        td = t - self.latency_s
        out = np.stack([np.interp(td, ht, hx[:, d]) for d in range(3)], axis=1)
        keep = ht >= ht[-1] - self.latency_s - 1.0
        self._hist_t, self._hist_x = ht[keep], hx[keep]
        return out

    def measure(self, t_sample, true_motion_at_t):
        """What the sensor reports at t_sample (scalar or array).

        true_motion_at_t: the true deck motion at t_sample, a DeckMotion or a
        (heave_m, roll_rad, pitch_rad) triple (scalars or arrays like t_sample).
        Returns (heave_m, roll_rad, pitch_rad) of the same shape. Successive
        calls must have increasing times (the noise stream and the latency
        buffer advance with them).
        """
        scalar = np.ndim(t_sample) == 0
        t = np.atleast_1d(np.asarray(t_sample, dtype=float))
        h, r, p = _split_motion(true_motion_at_t)
        x = np.stack([np.broadcast_to(np.asarray(v, dtype=float).ravel() if np.ndim(v) else
                                      np.asarray(v, dtype=float), t.shape) for v in (h, r, p)], axis=1)
        y = self._delayed(t, x)
        y = y + self.bias + self._rng.standard_normal(y.shape) * self.noise_std
        if self.quantum is not None:
            y = np.round(y / self.quantum) * self.quantum
        if scalar:
            return float(y[0, 0]), float(y[0, 1]), float(y[0, 2])
        return y[:, 0], y[:, 1], y[:, 2]


def make_sensor(kind: str = "ideal", *, seed: int = 0, extra_noise_std=(0.0, 0.0, 0.0)) -> MotionSensor:
    """The named sensor ("ideal" or "mru") with extra white noise added."""
    extra = np.asarray(extra_noise_std, dtype=float)
    if kind == "ideal":
        return MotionSensor(name="ideal", noise_std=extra, seed=seed)
    if kind == "mru":
        noise = np.sqrt(np.asarray(MRU_NOISE_STD) ** 2 + extra**2)
        return MotionSensor(name="mru", latency_s=MRU_LATENCY_S, noise_std=noise,
                            bias_std=MRU_BIAS_STD, quantum=MRU_QUANTUM, seed=seed)
    raise ValueError(f"unknown sensor {kind!r}; valid: ideal, mru")


# ---------------------------------------------------------------------------
# Deck-motion estimator
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class OscillatorBank:
    """Model of one degree of freedom: sum of oscillators x'' + 2 z w x' + w^2 x = noise."""

    omega: np.ndarray     # rad/s, centre frequencies
    zeta: np.ndarray      # relative damping
    variance: np.ndarray  # stationary variance of each oscillator

    BANK_SIZE = 16

    @classmethod
    def from_components(cls, omega_abs, variance, *, narrow=False, size=BANK_SIZE):
        """Bank matching a line spectrum (component |omega| and variance a^2/2).

        narrow: a single oscillator at the mean frequency (regular motion).
        Otherwise `size` oscillators, log-spaced over the band holding 99.8 %
        of the variance, each with the variance of its band and a damping
        whose half-power bandwidth spans the band.
        """
        w = np.asarray(omega_abs, dtype=float)
        v = np.asarray(variance, dtype=float)
        total = float(v.sum())
        if narrow or w.size == 1:
            wc = float(np.sum(w * v) / total) if total > 0 else float(np.mean(w))
            z = np.array([0.005])
            return cls(np.array([wc]), z, np.array([max(total, 1e-18)]))
        order = np.argsort(w)
        w, v = w[order], v[order]
        if total > 0:
            cum = np.cumsum(v) / total
            lo = w[min(np.searchsorted(cum, 0.001), w.size - 1)]
            hi = w[min(np.searchsorted(cum, 0.999), w.size - 1)]
        else:
            lo, hi = w[0], w[-1]
        hi = max(hi, lo * 1.5)
        edges = np.geomspace(lo, hi, size + 1)
        r = edges[1] / edges[0]
        centres = np.sqrt(edges[:-1] * edges[1:])
        zeta = np.full(size, (math.sqrt(r) - 1.0 / math.sqrt(r)) / 2.0)
        idx = np.clip(np.searchsorted(edges, w) - 1, 0, size - 1)
        var = np.bincount(idx, weights=v, minlength=size)
        var = np.maximum(var, 1e-9 * max(total, 1e-18))
        return cls(centres, zeta, var)


def _phi_blocks(omega, zeta, tau):
    """Transition of x'' + 2 z w x' + w^2 x = 0 over tau: 2x2 blocks (f11, f12, f21, f22)."""
    s = zeta * omega
    wd = omega * np.sqrt(1.0 - zeta**2)
    e = np.exp(-s * tau)
    c, sn = np.cos(wd * tau), np.sin(wd * tau)
    return e * (c + s / wd * sn), e * sn / wd, -e * omega**2 / wd * sn, e * (c - s / wd * sn)


class DeckEstimator:
    """Steady-state Kalman filters (heave, roll, pitch) on oscillator-bank models.

    update(t, heave_m, roll_rad, pitch_rad) at the sensor's samples;
    predict(t_ahead) -> (heave_m, roll_rad, pitch_rad, heave_v, roll_v, pitch_v)
    at (time of the last update) + t_ahead, the sensor latency compensated.
    """

    LEVEL_PRIOR_STD = (5e-3, math.radians(0.5), math.radians(0.5))
    LEVEL_WALK = (1e-5, 1e-5, 1e-5)  # level random walk, units per sqrt(s)

    def __init__(self, banks, *, dt, meas_std, latency_s=0.0):
        if len(banks) != 3:
            raise ValueError("need one oscillator bank per dof (heave, roll, pitch)")
        sizes = {b.omega.size for b in banks}
        if len(sizes) != 1:
            raise ValueError("oscillator banks must have equal sizes")
        self.dt = float(dt)
        self.latency_s = float(latency_s)
        self.omega = np.stack([b.omega for b in banks])   # (3, K)
        self.zeta = np.stack([b.zeta for b in banks])
        self.variance = np.stack([b.variance for b in banks])
        self.meas_std = np.maximum(np.asarray(meas_std, dtype=float), MEAS_STD_FLOOR)
        K = self.omega.shape[1]
        self.n = 2 * K + 1
        self._phi = np.stack([self._phi_matrix(d, self.dt) for d in range(3)])
        self._q = np.stack([self._q_matrix(d, self.dt) for d in range(3)])
        self._c = np.zeros(self.n)
        self._c[:K] = 1.0
        self._c[-1] = 1.0
        self._r = self.meas_std**2
        self._p_prior_ss = np.stack([self._dare(d) for d in range(3)])
        self._k_ss = np.stack([self._gain(self._p_prior_ss[d], d) for d in range(3)])
        self.reset()

    # -- model matrices -------------------------------------------------------
    def _phi_matrix(self, d, tau):
        K = self.omega.shape[1]
        f11, f12, f21, f22 = _phi_blocks(self.omega[d], self.zeta[d], tau)
        m = np.zeros((self.n, self.n))
        i = np.arange(K)
        m[i, i], m[i, K + i], m[K + i, i], m[K + i, K + i] = f11, f12, f21, f22
        m[-1, -1] = 1.0
        return m

    def _q_matrix(self, d, tau):
        K = self.omega.shape[1]
        w, z, v = self.omega[d], self.zeta[d], self.variance[d]
        q = 4.0 * z * w**3 * v  # white-noise intensity giving the stationary variance v
        m = np.zeros((self.n, self.n))
        i = np.arange(K)
        m[i, i] = q * tau**3 / 3.0
        m[i, K + i] = m[K + i, i] = q * tau**2 / 2.0
        m[K + i, K + i] = q * tau
        m[-1, -1] = self.LEVEL_WALK[d] ** 2 * tau
        return m

    def _stationary(self, d):
        K = self.omega.shape[1]
        p = np.zeros((self.n, self.n))
        i = np.arange(K)
        p[i, i] = self.variance[d]
        p[K + i, K + i] = self.variance[d] * self.omega[d] ** 2
        p[-1, -1] = self.LEVEL_PRIOR_STD[d] ** 2
        return p

    def _gain(self, p_prior, d):
        pc = p_prior @ self._c
        return pc / (self._c @ pc + self._r[d])

    def _dare(self, d):
        """Prior covariance of the steady-state filter (structure-preserving doubling)."""
        a = self._phi[d].T.copy()
        g = np.outer(self._c, self._c) / self._r[d]
        h = self._q[d].copy()
        eye = np.eye(self.n)
        for _ in range(80):
            w = np.linalg.solve(eye + g @ h, np.hstack([a, g @ a.T]))
            wa, wg = w[:, :self.n], w[:, self.n:]
            h_new = h + a.T @ h @ wa
            g = g + a @ wg
            a = a @ wa
            if np.max(np.abs(h_new - h)) <= 1e-13 * max(np.max(np.abs(h_new)), 1e-300):
                h = h_new
                break
            h = h_new
        return 0.5 * (h + h.T)

    # -- filtering ------------------------------------------------------------
    def reset(self):
        """Forget all measurements."""
        self._x = np.zeros((3, self.n))
        self._p = np.stack([self._stationary(d) for d in range(3)])  # prior at the first sample
        self._steady = False
        self._t = None

    @property
    def t_last(self):
        """Time of the last update (s), or None."""
        return self._t

    def update(self, t, heave_m, roll_rad, pitch_rad):
        """Fuse the measurement taken at time t (scalars, or equal-length arrays)."""
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        ys = np.stack(np.broadcast_arrays(*[np.atleast_1d(np.asarray(v, dtype=float))
                                            for v in (heave_m, roll_rad, pitch_rad)]), axis=1)
        if ys.shape[0] != ts.size:
            raise ValueError("update: t and the measurements must have equal lengths")
        for i in range(ts.size):
            self._update1(float(ts[i]), ys[i])

    def _update1(self, t, y):
        if self._t is not None:
            dt = t - self._t
            if not dt > 0:
                raise ValueError(f"DeckEstimator.update: time must increase (got {t} after {self._t})")
            if abs(dt - self.dt) <= 1e-9 * max(1.0, self.dt):
                phi, q = self._phi, self._q
            else:
                phi = np.stack([self._phi_matrix(d, dt) for d in range(3)])
                q = np.stack([self._q_matrix(d, dt) for d in range(3)])
            self._x = np.einsum("dij,dj->di", phi, self._x)
            if not self._steady:
                self._p = phi @ self._p @ phi.transpose(0, 2, 1) + q
        self._t = t
        innov = y - self._x @ self._c
        if self._steady:
            gain = self._k_ss
        else:
            pc = self._p @ self._c                      # (3, n)
            gain = pc / (pc @ self._c + self._r)[:, None]
            self._p = self._p - gain[:, :, None] * pc[:, None, :]
            if np.max(np.abs(gain - self._k_ss)) <= 1e-4 * np.max(np.abs(self._k_ss)):
                self._steady = True
        self._x = self._x + gain * innov[:, None]

    def predict(self, t_ahead=0.0):
        """Deck motion at t_last + t_ahead: (heave_m, roll_rad, pitch_rad, heave_v, roll_v, pitch_v).

        Scalars for a scalar t_ahead, arrays for an array. Before the first
        update everything is zero.
        """
        tau = np.asarray(t_ahead, dtype=float) + self.latency_s
        K = self.omega.shape[1]
        pos, vel, lev = self._x[:, :K], self._x[:, K:2 * K], self._x[:, -1]
        ex = (Ellipsis,) + (None,) * tau.ndim
        f11, f12, f21, f22 = _phi_blocks(self.omega[ex], self.zeta[ex], tau)
        p = np.sum(f11 * pos[ex] + f12 * vel[ex], axis=1) + lev[ex[:2]]
        v = np.sum(f21 * pos[ex] + f22 * vel[ex], axis=1)
        if tau.ndim == 0:
            return tuple(float(a) for a in (*p, *v))
        return (*p, *v)

    # -- characterisation -----------------------------------------------------
    def frequency_response(self, dof: int, omega, t_ahead=0.0):
        """Complex response of the steady-state filter, measurement -> estimate at
        the measurement's own time + t_ahead (latency not included), at omega (rad/s)."""
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        k = self._k_ss[dof]
        m = (np.eye(self.n) - np.outer(k, self._c)) @ self._phi[dof]
        c_out = self._c @ self._phi_matrix(dof, t_ahead)
        out = np.empty(w.size, dtype=complex)
        for i, wi in enumerate(w):
            zinv = np.exp(-1j * wi * self.dt)
            out[i] = c_out @ np.linalg.solve(np.eye(self.n) - m * zinv, k)
        return out

    def lag_s(self, dof: int, omega: float) -> float:
        """Time lag of the filtered estimate (t_ahead = 0) at omega: -phase/omega."""
        h = self.frequency_response(dof, [omega])[0]
        return float(-np.angle(h) / omega)

    def noise_gain(self, dof: int, points: int = 4000) -> float:
        """Std of the estimate / std of white measurement noise (over the Nyquist band)."""
        w = (np.arange(points) + 0.5) * (math.pi / self.dt) / points
        h = self.frequency_response(dof, w)
        return float(np.sqrt(np.mean(np.abs(h) ** 2)))

    def dominant_omega(self, dof: int) -> float:
        """Variance-weighted mean frequency of the model of dof (rad/s)."""
        v = self.variance[dof]
        return float(np.sum(self.omega[dof] * v) / np.sum(v))
