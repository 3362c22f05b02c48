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
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(t))):
            raise ValueError("MotionSensor.measure: non-finite time or motion")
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
    NARROW_ZETA = 0.002
    BAND_TAIL = 1e-5  # variance left out below and above the band

    @classmethod
    def from_components(cls, omega_abs, variance, *, narrow=False, size=None, stages=1):
        """Bank matching a line spectrum (component |omega| and variance a^2/2).

        narrow: a single oscillator at the mean frequency (regular motion).
        Otherwise `size` oscillators, log-spaced over the band holding 99.8 %
        of the variance, each with the variance of its band and a damping
        whose half-power bandwidth spans the band.
        """
        size = cls.BANK_SIZE if size is None else int(size)
        w = np.asarray(omega_abs, dtype=float)
        v = np.asarray(variance, dtype=float)
        total = float(v.sum())
        if narrow or w.size == 1:
            wc = float(np.sum(w * v) / total) if total > 0 else float(np.mean(w))
            z = np.array([cls.NARROW_ZETA])
            return cls(np.array([wc]), z, np.array([max(total, 1e-18)]))
        order = np.argsort(w)
        w, v = w[order], v[order]
        if total > 0:
            cum = np.cumsum(v) / total
            lo = w[min(np.searchsorted(cum, cls.BAND_TAIL), w.size - 1)]
            hi = w[min(np.searchsorted(cum, 1.0 - cls.BAND_TAIL), w.size - 1)]
        else:
            lo, hi = w[0], w[-1]
        hi = max(hi, lo * 1.5)
        edges = np.geomspace(lo, hi, size + 1)
        r = edges[1] / edges[0]
        centres = np.sqrt(edges[:-1] * edges[1:])
        # Half-power bandwidth of a resonance 2 zeta w spans the bin; n stages in
        # cascade narrow it by sqrt(2^(1/n) - 1), so widen each stage by that.
        narrowing = math.sqrt(2.0 ** (1.0 / stages) - 1.0)
        zeta = np.full(size, min(0.7, (math.sqrt(r) - 1.0 / math.sqrt(r)) / 2.0 / narrowing))
        idx = np.clip(np.searchsorted(edges, w) - 1, 0, size - 1)
        var = np.bincount(idx, weights=v, minlength=size)
        var = np.maximum(var, 1e-9 * max(total, 1e-18))
        return cls(centres, zeta, var)


def expm(a):
    """Matrix exponential (batched over leading axes): scaling and squaring of a
    degree-16 Taylor series (error < 1e-16 once the norm is scaled below 1/2)."""
    a = np.asarray(a, dtype=float)
    norm = float(np.max(np.sum(np.abs(a), axis=-1))) if a.size else 0.0
    sq = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    a = a / 2.0**sq
    eye = np.broadcast_to(np.eye(a.shape[-1]), a.shape)
    out = eye.copy()
    term = eye.copy()
    for k in range(1, 17):
        term = term @ a / k
        out = out + term
        if np.max(np.abs(term)) <= 1e-18 * np.max(np.abs(out)):
            break  # converged (and no denormal-slow tiny products)
    for _ in range(sq):
        out = out @ out
    return out


def _lyapunov(f, qc):
    """P with F P + P F^T + Qc = 0 (small dense F, Kronecker form)."""
    n = f.shape[0]
    eye = np.eye(n)
    lhs = np.kron(eye, f) + np.kron(f, eye)
    return np.linalg.solve(lhs, -qc.reshape(-1)).reshape(n, n)


class DeckEstimator:
    """Steady-state Kalman filters (heave, roll, pitch) on oscillator-bank models.

    Each band of a dof is `stages` identical oscillators in cascade, driven by
    white noise scaled so that the band has its variance: with stages = 2
    the model spectrum is a squared resonance, falling as omega^-8 away from
    the band, so the filter passes far less noise than a single oscillator
    (omega^-4) would. A random-walk level takes offsets and bias.

    update(t, heave_m, roll_rad, pitch_rad) at the sensor's samples;
    predict(t_ahead) -> (heave_m, roll_rad, pitch_rad, heave_v, roll_v, pitch_v)
    at (time of the last update) + t_ahead, the sensor latency compensated.
    """

    LEVEL_PRIOR_STD = (5e-3, math.radians(0.5), math.radians(0.5))
    LEVEL_WALK = (1e-5, 1e-5, 1e-5)  # level random walk, units per sqrt(s)
    STEADY_AFTER = 2000  # samples of the time-varying filter at most (10 s at 200 Hz)
    STAGES = 2

    def __init__(self, banks, *, dt, meas_std, latency_s=0.0, stages=None):
        if len(banks) != 3:
            raise ValueError("need one oscillator bank per dof (heave, roll, pitch)")
        if len({b.omega.size for b in banks}) != 1:
            raise ValueError("oscillator banks must have equal sizes")
        self.dt = float(dt)
        self.latency_s = float(latency_s)
        self.stages = int(self.STAGES if stages is None else stages)
        if self.stages not in (1, 2, 3):
            raise ValueError(f"stages must be 1, 2 or 3, got {stages!r}")
        self.omega = np.stack([b.omega for b in banks])   # (3, K)
        self.zeta = np.stack([b.zeta for b in banks])
        self.variance = np.stack([b.variance for b in banks])
        self.meas_std = np.maximum(np.asarray(meas_std, dtype=float), MEAS_STD_FLOOR)
        K = self.omega.shape[1]
        bs = 2 * self.stages
        self.n = bs * K + 1
        self._c = np.zeros(self.n)      # position output: x of every band + level
        self._c[0:bs * K:bs] = 1.0
        self._c[-1] = 1.0
        self._cv = np.zeros(self.n)     # velocity output
        self._cv[1:bs * K:bs] = 1.0
        self._f = np.zeros((3, self.n, self.n))
        self._qc = np.zeros((3, self.n, self.n))
        self._p0 = np.zeros((3, self.n, self.n))
        for d in range(3):
            for k in range(K):
                fk, pk, qk = self._band(self.omega[d, k], self.zeta[d, k], self.variance[d, k])
                sl = slice(bs * k, bs * (k + 1))
                self._f[d, sl, sl], self._p0[d, sl, sl], self._qc[d, sl, sl] = fk, pk, qk
            self._qc[d, -1, -1] = self.LEVEL_WALK[d] ** 2
            self._p0[d, -1, -1] = self.LEVEL_PRIOR_STD[d] ** 2
        self._phi, self._q = self._discretise(self.dt)
        self._r = self.meas_std**2
        self._p_prior_ss = np.stack([self._dare(d) for d in range(3)])
        self._k_ss = np.stack([self._gain(self._p_prior_ss[d], d) for d in range(3)])
        self._m_ss = self._steady_matrix(self._phi)
        self._pred_cache = {}
        self.reset()

    # -- model matrices -------------------------------------------------------
    def _band(self, w, z, var):
        """Continuous model of one band: (F, stationary P, Qc) of its 2*stages states."""
        bs = 2 * self.stages
        f = np.zeros((bs, bs))
        for st in range(self.stages):
            i = 2 * st
            f[i, i + 1] = 1.0
            f[i + 1, i] = -w * w
            f[i + 1, i + 1] = -2.0 * z * w
            if st + 1 < self.stages:
                f[i + 1, i + 2] = 1.0  # stage st is driven by the position of stage st+1
        qc = np.zeros((bs, bs))
        qc[-1, -1] = 1.0
        p = _lyapunov(f, qc)
        scale = var / p[0, 0]
        return f, 0.5 * (p + p.T) * scale, qc * scale

    def _discretise(self, dt):
        """(Phi, Qd) over dt for every dof (Van Loan)."""
        n = self.n
        m = np.zeros((3, 2 * n, 2 * n))
        m[:, :n, :n] = -self._f * dt
        m[:, :n, n:] = self._qc * dt
        m[:, n:, n:] = self._f.transpose(0, 2, 1) * dt
        e = expm(m)
        phi = e[:, n:, n:].transpose(0, 2, 1)
        q = phi @ e[:, :n, n:]
        return phi, 0.5 * (q + q.transpose(0, 2, 1))

    def _gain(self, p_prior, d):
        pc = p_prior @ self._c
        return pc / (self._c @ pc + self._r[d])

    def _dare(self, d):
        """Prior covariance of the steady-state filter (structure-preserving doubling)."""
        a = self._phi[d].T.copy()
        g = np.outer(self._c, self._c) / self._r[d]
        h = self._q[d].copy()
        eye = np.eye(self.n)
        for _ in range(100):
            w = np.linalg.solve(eye + g @ h, np.hstack([a, g @ a.T]))
            wa, wg = w[:, :self.n], w[:, self.n:]
            h_new = h + a.T @ h @ wa
            g = g + a @ wg
            a = a @ wa
            done = np.max(np.abs(h_new - h)) <= 1e-12 * max(np.max(np.abs(h_new)), 1e-300)
            h = h_new
            if done:
                break
        return 0.5 * (h + h.T)

    # -- filtering ------------------------------------------------------------
    def reset(self):
        """Forget all measurements."""
        self._x = np.zeros((3, self.n))
        self._p = self._p0.copy()  # stationary prior at the first sample
        self._steady = False
        self._n_tv = 0
        self._t = None

    @property
    def t_last(self):
        """Time of the last update (s), or None."""
        return self._t

    def update(self, t, heave_m, roll_rad, pitch_rad):
        """Fuse the measurement taken at time t (scalars, or equal-length arrays)."""
        if np.ndim(t) == 0:
            self._update1(float(t), np.array([heave_m, roll_rad, pitch_rad], dtype=float))
            return
        ts = np.asarray(t, dtype=float).ravel()
        ys = np.stack(np.broadcast_arrays(*[np.asarray(v, dtype=float).ravel()
                                            for v in (heave_m, roll_rad, pitch_rad)]), axis=1)
        if ys.shape[0] != ts.size:
            raise ValueError("update: t and the measurements must have equal lengths")
        for i in range(ts.size):
            self._update1(float(ts[i]), ys[i])

    def _update1(self, t, y):
        if not (math.isfinite(t) and math.isfinite(y[0]) and math.isfinite(y[1])
                and math.isfinite(y[2])):
            raise ValueError(f"DeckEstimator.update: non-finite input at t={t!r}: {y!r}")
        x = self._x
        if self._t is not None:
            dt = t - self._t
            if not dt > 0:
                raise ValueError(f"DeckEstimator.update: time must increase (got {t} after {self._t})")
            nominal = abs(dt - self.dt) <= 1e-6 * self.dt
            if self._steady:
                # x+ = (I - K C) Phi x + K y: one small batched product.
                m = self._m_ss if nominal else self._steady_matrix(self._discretise(dt)[0])
                x = np.matmul(m, x[:, :, None])[:, :, 0]
                x += self._k_ss * y[:, None]
                self._x = x
                self._t = t
                return
            phi, q = (self._phi, self._q) if nominal else self._discretise(dt)
            x = np.matmul(phi, x[:, :, None])[:, :, 0]
            self._p = phi @ self._p @ phi.transpose(0, 2, 1) + q
        self._t = t
        # Time-varying Kalman update from the stationary prior, until the gain
        # has settled (or STEADY_AFTER samples), then the steady-state filter.
        innov = y - x @ self._c
        pc = self._p @ self._c                      # (3, n)
        gain = pc / (pc @ self._c + self._r)[:, None]
        self._p = self._p - gain[:, :, None] * pc[:, None, :]
        self._x = x + gain * innov[:, None]
        self._n_tv += 1
        if self._n_tv >= self.STEADY_AFTER or \
                np.max(np.abs(gain - self._k_ss)) <= 1e-3 * np.max(np.abs(self._k_ss)):
            self._steady = True

    def _steady_matrix(self, phi):
        ikc = np.eye(self.n)[None] - self._k_ss[:, :, None] * self._c[None, None, :]
        return ikc @ phi

    def _output_matrix(self, tau):
        """(3, 2, n): state -> (position, velocity) of each dof at tau ahead."""
        phi = expm(self._f * tau)
        return np.stack([self._c @ phi, self._cv @ phi], axis=1)

    def predict(self, t_ahead=0.0):
        """Deck motion at t_last + t_ahead: (heave_m, roll_rad, pitch_rad, heave_v, roll_v, pitch_v).

        Scalars for a scalar t_ahead, 1-D arrays for a 1-D array. Before the
        first update everything is zero.
        """
        if np.ndim(t_ahead) == 0:
            # Horizon rounded to 1 us for the cache (error < 0.5 us x velocity).
            key = round((float(t_ahead) + self.latency_s) * 1e6)
            m = self._pred_cache.get(key)
            if m is None:
                m = self._output_matrix(key * 1e-6)
                if len(self._pred_cache) >= 64:
                    self._pred_cache.clear()
                self._pred_cache[key] = m
            o = np.matmul(m, self._x[:, :, None]).ravel().tolist()
            return (o[0], o[2], o[4], o[1], o[3], o[5])
        taus = np.asarray(t_ahead, dtype=float).ravel()
        out = np.array([np.matmul(self._output_matrix(tau + self.latency_s),
                                  self._x[:, :, None])[:, :, 0] for tau in taus])  # (M, 3, 2)
        return (out[:, 0, 0], out[:, 1, 0], out[:, 2, 0], out[:, 0, 1], out[:, 1, 1], out[:, 2, 1])

    # -- characterisation -----------------------------------------------------
    def frequency_response(self, dof: int, omega, t_ahead=0.0):
        """Complex response of the steady-state filter, measurement -> estimate at
        the measurement's own time + t_ahead (latency not included), at omega (rad/s)."""
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        k = self._k_ss[dof]
        m = self._m_ss[dof]
        c_out = self._output_matrix(t_ahead)[dof, 0]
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
