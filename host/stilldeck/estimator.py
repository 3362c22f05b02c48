"""Online deck-motion estimator: identifies the dominant periodic components of the
deck motion from the motion-sensor (MRU) samples alone and predicts the motion a
pipeline latency ahead. It knows nothing of the sea or the scenario.

Model, per degree of freedom (heave, roll, pitch), after Kuchler et al. (IFAC 2011:
a ship's motion as a sum of periodic components whose frequencies, amplitudes and
phases an extended Kalman filter identifies online) and the trigonometric state
of Reis et al. (Ocean Engineering 2023):

    y_k = sum_i c_i,k + b_k + v_k                 (measurement, noise variance R)
    [c_i; s_i]_k+1 = rho R(omega_i dt) [c_i; s_i]_k + w_i      (a rotating phasor)
    omega_i,k+1 = omega_i,k + w_omega,         b_k+1 = b_k + w_b

c_i = A_i cos(phase_i), s_i = A_i sin(phase_i): component i is A_i cos(omega_i t +
phase_i). The state of one dof is (c_1..c_K, s_1..s_K, omega_1..omega_K, b), 3K + 1
numbers; the filter is the EKF of this model (the rotation is nonlinear in omega).
The three dofs (and the parallel models below) are independent filters, stepped
together as one numpy batch.

* Process noise. The phasors wander (an irregular sea is a narrow-band process, not
  a sum of fixed lines), as a damped oscillator driven by white noise on its
  acceleration: the noise enters the quadrature part s (the velocity / omega), with
  4 beta (A_i^2 / 2 + floor) per second, relative to the component's own size, so a
  strong component follows its sea and a weak one stays quiet; rho = exp(-beta dt)
  is the damping that keeps the model stationary (beta = zeta omega). Frequencies
  walk by FREQ_WALK rad/s per sqrt(s).
* How fast the phasors wander (beta) depends on the sea: a swell or a prescribed sine
  hardly at all, a short-crested wind sea within seconds. The estimator runs the
  filter for each of BETAS (stacked in one numpy batch) and predicts, per dof, with
  the one whose predictions SCORE_AHEAD_S ahead have been closest to the samples
  that followed, over the last SCORE_TAU_S: it picks the sea's bandwidth from the
  data, as it picks the frequencies. (Scored one step ahead, the fast-wandering
  models would always win on clean data, and predict worse at the horizons the
  master needs.) A model takes over only when clearly better (SWITCH), cross-faded
  over FADE_S, so the estimate never jumps.
* Measurement noise R is measured, not told: the running mean of the squared third
  difference of the samples / 20 (white noise of variance s2 gives 20 s2; the motion's
  own third difference, its jerk x dt^3, is below a micron at 200 Hz).
* Start and re-seeding. The frequencies start log-spaced over the band of ship
  motion (OMEGA_BAND). Every RESEED_S the estimator looks at a periodogram of the
  last WINDOW_S of (decimated) samples; a component whose amplitude has fallen
  below WEAK of the strongest, or that has merged with another (frequencies within
  MERGE or the periodogram's resolution), is moved to the periodogram's strongest
  peak (holding at least PEAK_MIN of the strongest's power) that no component holds,
  or parked quietly at its start frequency if there is none.
* Cost: ship motion is slow against a 200 Hz MRU, so the filter steps on the means
  of BLOCK samples (4: 50 Hz, noise variance / 4, stamped at their mean time; the
  measurement model is the block mean of the components, so the averaging's slight
  attenuation is not mistaken for the motion).
* predict(t_ahead): each phasor rotated from the state's time to t_ahead after the
  last sample (+ the sensor latency it was told): position sum(rho^tau (c cos(omega tau) - s sin(omega tau))) + b, velocity
  its derivative. Exact for the model; the error is the sea's departure from it.

Interfaces: ``update(t, heave_m, roll_rad, pitch_rad)``; ``predict(t_ahead)`` ->
(heave, roll, pitch, heave_v, roll_v, pitch_v) at t_last + t_ahead (the emulator's
DeckEstimator interface); ``ready`` and ``predict_at(t)`` (the compensation master's
predictor interface); ``components(dof)`` -> the identified (omega, amplitude) pairs.
Cost: measured in docs/ship-motion.md ("Online estimator").
"""
from __future__ import annotations

import math

import numpy as np

DOFS = ("heave", "roll", "pitch")


class OnlineDeckEstimator:
    K = 4                          # periodic components per dof
    BETAS = (0.0003, 0.003, 0.03, 0.3)  # phasor wander rates of the parallel models, 1/s
    OMEGA_BAND = (0.25, 4.0)       # rad/s: ship motion, 1.6 .. 25 s periods
    FREQ_WALK = 0.002              # rad/s per sqrt(s)
    BIAS_WALK = (1e-5, 1e-5, 1e-5) # m, rad per sqrt(s)
    FLOOR = 1e-5                   # process-noise floor, fraction of the dof's variance
    PRIOR_STD = (0.5, 0.2, 0.2)    # m, rad: a generic ship's motion, the start's uncertainty
    MEAS_FLOOR = (1e-6, 1e-6, 1e-6)  # 1 um, 1 urad
    NOISE_TAU_S = 10.0             # averaging time of the noise estimate
    SCORE_TAU_S = 10.0             # averaging time of the model scores
    SCORE_AHEAD_S = 0.05           # the models are scored on their predictions this far ahead,
    SCORE_EVERY = 1                # made every filter step
    SWITCH = 0.7                   # a model takes over when its score is below 0.7 x the present's,
    FADE_S = 2.0                   # cross-faded over 2 s (no jump in the estimate)
    START_MODEL = 2                # the model used until the scores mean something
    BLOCK = 4                      # samples per filter step (their mean): 50 Hz at a 200 Hz MRU
    WINDOW_S = 60.0                # periodogram window
    RESEED_S = 5.0
    RESEED_MIN_S = 20.0            # no re-seeding before this much of a record (resolution 0.6 rad/s)
    DECIM_HZ = 5.0                 # periodogram sample rate (block means)
    WEAK = 0.02                    # re-seed a component below 2 % of the strongest amplitude
    MERGE = 0.05                   # ... or within 5 % (or the periodogram's resolution) of another
    PEAK_MIN = 0.01                # a new peak must hold >= 1 % of the strongest peak's power

    def __init__(self, *, latency_s: float = 0.0, components: int | None = None, betas=None):
        if not (math.isfinite(latency_s) and latency_s >= 0):
            raise ValueError(f"latency_s must be >= 0, got {latency_s!r}")
        self.latency_s = float(latency_s)
        self.k = k = int(self.K if components is None else components)
        if not 1 <= k <= 8:
            raise ValueError(f"components must be 1..8, got {components!r}")
        self.betas = np.asarray(self.BETAS if betas is None else betas, dtype=float)
        if self.betas.ndim != 1 or not self.betas.size or np.any(~(self.betas > 0)):
            raise ValueError(f"betas must be positive rates, got {betas!r}")
        self.m = self.betas.size
        self.n = n = 3 * k + 1
        # batch row b = model * 3 + dof; state layout c (0:k), s (k:2k), omega (2k:3k), level
        self._beta_b = np.repeat(self.betas, 3)
        self._dof_b = np.tile(np.arange(3), self.m)
        self._sc, self._ss, self._sw = slice(0, k), slice(k, 2 * k), slice(2 * k, 3 * k)
        d = np.arange(k)
        # the Jacobian's six varying diagonals: (c,c) (c,s) (c,w) (s,c) (s,s) (s,w)
        self._jr = np.concatenate([d, d, d, k + d, k + d, k + d])
        self._jc = np.concatenate([d, k + d, 2 * k + d, d, k + d, 2 * k + d])
        self._flat_s = (k + d) * (n + 1)                  # flat indices of the s and omega diagonals
        self._flat_w = (2 * k + d) * (n + 1)
        self._r_floor = np.asarray(self.MEAS_FLOOR, float) ** 2
        self._bias_q = (np.asarray(self.BIAS_WALK, float) ** 2)[self._dof_b]
        self._rho_cache = {}
        self.reset()

    # -- state ------------------------------------------------------------------
    def reset(self):
        """Forget everything (frequencies back to the log-spaced start)."""
        k, n, nb = self.k, self.n, 3 * self.m
        lo, hi = self.OMEGA_BAND
        self._w0 = np.geomspace(lo, hi, k + 2)[1:-1] if k > 1 else np.array([math.sqrt(lo * hi)])
        self._x = np.zeros((nb, n))
        self._x[:, self._sw] = self._w0
        self._p = np.zeros((nb, n, n))
        self._f = np.zeros((nb, n, n))
        dw = 2 * k + np.arange(k)
        self._f[:, dw, dw] = 1.0
        self._f[:, -1, -1] = 1.0
        self._score = np.zeros((self.m, 3))
        self._scored = 0
        self._best = np.full(3, min(self.START_MODEL, self.m - 1), dtype=int)
        self._fade_from = self._best.copy()
        self._fade_t0 = np.full(3, -np.inf)
        self._pending = []                # (t_due, (B,) positions predicted SCORE_AHEAD_S before)
        self._t = None
        self._hist = []                   # last four raw samples, for the noise estimate
        self._r = [0.0, 0.0, 0.0]         # measurement-noise variances (plain floats: per sample)
        self._r_n = 0
        self._var = np.zeros(3)           # running variance of the motion (for the floors)
        self._mean = np.zeros(3)
        self._n = 0
        self._dec_acc = [0.0, 0.0, 0.0, 0]
        self._dec_t0 = None
        self._dec = []                    # decimated samples for the periodogram
        self._next_reseed = None
        self._ts = None                   # time of the filter state (a block's mean time)
        self._blk = [0.0, 0.0, 0.0, 0.0, 0]   # block sums: heave, roll, pitch, t, count
        self.updates = 0                  # samples fused
        self.steps = 0                    # filter steps

    @property
    def t_last(self):
        """Time of the last update (s), or None."""
        return self._t

    @property
    def ready(self):
        return self._t is not None

    def components(self, dof: int):
        """Identified (omega rad/s, amplitude) of dof (its best model), strongest first."""
        x = self._x[self._best[dof] * 3 + dof]
        w, a = x[self._sw], np.hypot(x[self._sc], x[self._ss])
        return [(float(w[i]), float(a[i])) for i in np.argsort(-a)]

    def model(self, dof: int) -> float:
        """The phasor wander rate beta of the model dof now predicts with (1/s)."""
        return float(self.betas[self._best[dof]])

    # -- filtering ----------------------------------------------------------------
    def update(self, t, heave_m, roll_rad, pitch_rad):
        """Fuse the sample taken at time t (s). Times must increase."""
        t, y = float(t), (float(heave_m), float(roll_rad), float(pitch_rad))
        if not (math.isfinite(t) and math.isfinite(y[0]) and math.isfinite(y[1]) and math.isfinite(y[2])):
            raise ValueError(f"OnlineDeckEstimator.update: non-finite input at t={t!r}: {y!r}")
        if self._t is not None and not t > self._t:
            raise ValueError(f"OnlineDeckEstimator.update: time must increase (got {t} after {self._t})")
        self._sample_stats(t, y)                 # per sample: plain floats (3 numbers)
        if self._t is None:
            self._first(t, np.array(y))
            return
        self._t = t
        self.updates += 1
        # block means: the filter steps once per BLOCK samples, at the block's mean time
        b = self._blk
        b[0] += y[0]
        b[1] += y[1]
        b[2] += y[2]
        b[3] += t
        b[4] += 1
        if b[4] < self.BLOCK:
            return
        n = b[4]
        ym = np.array(b[:3]) / n
        tb = b[3] / n
        dts = 2.0 * (t - tb) / (n - 1) if n > 1 else 0.0      # the samples' spacing
        self._blk = [0.0, 0.0, 0.0, 0.0, 0]
        self._block_stats(ym)
        yb = ym[self._dof_b]
        dt = tb - self._ts
        self._propagate(dt)
        self._correct(yb, n, dts)
        self._ts = tb
        self.steps += 1
        self._score_models(tb, yb, dt)
        if tb >= self._next_reseed:
            self._reseed()
            self._next_reseed = tb + self.RESEED_S

    def _first(self, t, y):
        k = self.k
        self._x[:, -1] = y[self._dof_b]                  # the level starts at the first sample
        prior = (np.asarray(self.PRIOR_STD) ** 2)[self._dof_b]
        d = np.arange(k)
        p = np.zeros_like(self._p)
        p[:, d, d] = prior[:, None]
        p[:, k + d, k + d] = prior[:, None]
        p[:, 2 * k + d, 2 * k + d] = (0.2 * self._w0) ** 2
        p[:, -1, -1] = prior
        self._p = p
        self._t = self._ts = t
        self._next_reseed = t + self.RESEED_S
        self.updates = 1

    def _sample_stats(self, t, y):
        """Per sample: the noise variance (third differences) and the decimated
        series of the periodogram."""
        h = self._hist
        h.append(y)
        if len(h) == 5:
            del h[0]
        if len(h) == 4:
            r_n = self._r_n = self._r_n + 1
            a = 1.0 / min(r_n, self.NOISE_TAU_S * 200.0)
            r = self._r
            for d in range(3):
                d3 = h[3][d] - 3.0 * h[2][d] + 3.0 * h[1][d] - h[0][d]   # white noise: variance 20 s2
                r[d] += a * (d3 * d3 / 20.0 - r[d])
        dec = self._dec_acc
        if self._dec_t0 is None:
            self._dec_t0 = t
        dec[0] += y[0]
        dec[1] += y[1]
        dec[2] += y[2]
        dec[3] += 1
        if t - self._dec_t0 >= 1.0 / self.DECIM_HZ - 1e-9:
            self._dec.append((dec[0] / dec[3], dec[1] / dec[3], dec[2] / dec[3]))
            self._dec_acc = [0.0, 0.0, 0.0, 0]
            self._dec_t0 = t
            if len(self._dec) > self.WINDOW_S * self.DECIM_HZ:
                del self._dec[0]

    def _block_stats(self, ym):
        """Per filter step: running mean and variance of the motion (for the floors)."""
        self._n += 1
        a = 1.0 / min(self._n, 2000 // self.BLOCK)
        dv = ym - self._mean
        self._mean += a * dv
        self._var += a * (dv * dv - self._var)

    def _propagate(self, dt):
        x, f = self._x, self._f
        c, s, w = x[:, self._sc], x[:, self._ss], x[:, self._sw]
        rho = self._rho_cache.get(dt)           # the same dt every step of a steady stream
        if rho is None:
            rho = np.exp(-self._beta_b * dt)[:, None]
            if len(self._rho_cache) < 64:
                self._rho_cache[dt] = rho
        rco, rsi = rho * np.cos(w * dt), rho * np.sin(w * dt)
        c2 = rco * c - rsi * s
        s2 = rsi * c + rco * s
        # Jacobian: [[rho co, -rho si, -dt s2], [rho si, rho co, dt c2], [0, 0, I]] (diagonal blocks)
        f[:, self._jr, self._jc] = np.concatenate([rco, -rsi, -dt * s2, rsi, rco, dt * c2], axis=1)
        x[:, self._sc], x[:, self._ss] = c2, s2
        p = f @ self._p @ f.transpose(0, 2, 1)
        # process noise: on the quadrature part s only (the oscillator's velocity: the
        # motion stays smooth, position changes only through the rotation), 4 beta A^2/2
        # per second, relative to the component's size (plus a floor); frequencies; level
        amp2 = 0.5 * (c2 * c2 + s2 * s2) + (self.FLOOR * self._var)[self._dof_b][:, None]
        pf = p.reshape(p.shape[0], -1)
        pf[:, self._flat_s] += (4.0 * dt) * self._beta_b[:, None] * amp2
        pf[:, self._flat_w] += self.FREQ_WALK ** 2 * dt
        pf[:, -1] += self._bias_q * dt
        self._p = p

    def _correct(self, yb, n_mean, dts):
        x, p, k = self._x, self._p, self.k
        # The measurement is the mean of n samples spaced dts around the state's time:
        # component i contributes g_i c_i, g_i = mean_j cos(omega_i delta_j) (1 - 1.4e-4
        # for 4 samples at 200 Hz of a 2.1 s sine: 8 um of 60 mm, more than the noise
        # of a clean record). H = [g, 0, 0, 1].
        off = (np.arange(n_mean) - 0.5 * (n_mean - 1)) * dts
        # (sum / n: what .mean does, without its Python-level wrapper)
        g = np.cos(x[:, self._sw][:, :, None] * off).sum(axis=2) / n_mean  # (B, k)
        ph = (p[:, :, :k] * g[:, None, :]).sum(axis=2) + p[:, :, -1]       # P H^T, (B, n)
        r = (np.maximum(np.asarray(self._r), self._r_floor) / n_mean)[self._dof_b]   # the mean of n samples
        gain = ph / ((ph[:, :k] * g).sum(axis=1) + ph[:, -1] + r)[:, None]
        x += gain * (yb - (x[:, :k] * g).sum(axis=1) - x[:, -1])[:, None]
        p -= gain[:, :, None] * ph[:, None, :]
        self._p = 0.5 * (p + p.transpose(0, 2, 1))
        lo, hi = self.OMEGA_BAND
        w = x[:, self._sw]                   # clip (minimum of maximum: np.clip without its wrapper)
        x[:, self._sw] = np.minimum(np.maximum(w, lo), hi)

    def _score_models(self, t, yb, dt):
        """Compare the predictions that fell due with this sample; every SCORE_EVERY-th
        sample, predict anew."""
        pend = self._pending
        if pend and pend[0][0] <= t + 1e-9:
            a = min(1.0, self.SCORE_EVERY * dt / self.SCORE_TAU_S)
            while pend and pend[0][0] <= t + 1e-9:
                e = pend.pop(0)[1] - yb
                self._score += a * ((e * e).reshape(self.m, 3) - self._score)
                self._scored += 1
            if self._scored * self.SCORE_EVERY * dt >= self.SCORE_TAU_S:
                # switch only to a clearly better model, and cross-fade to it
                # the scores hold the block means' noise too (r / BLOCK, the same for every
                # model): compare what is left, the prediction errors
                excess = np.maximum(self._score - np.maximum(np.asarray(self._r), self._r_floor) / self.BLOCK,
                                    1e-6 * self._r_floor)
                cand = np.argmin(excess, axis=0)
                cur = self._best
                better = excess[cand, (0, 1, 2)] < self.SWITCH * excess[cur, (0, 1, 2)]
                for d in np.flatnonzero(better & (cand != cur)):
                    self._fade_from[d], self._fade_t0[d] = cur[d], t
                    cur[d] = cand[d]
        if self.steps % self.SCORE_EVERY == 0:
            h = max(1, round(self.SCORE_AHEAD_S / dt)) * dt       # a whole number of steps ahead
            pend.append((t + h - 0.5 * dt, self._positions(h)))

    # -- re-seeding from the periodogram -------------------------------------------
    def _reseed(self):
        n = len(self._dec)
        if n < self.RESEED_MIN_S * self.DECIM_HZ:
            return
        seg = np.asarray(self._dec)
        seg = seg - seg.mean(axis=0)
        nfft = 1 << int(math.ceil(math.log2(8 * n)))
        spec = np.abs(np.fft.rfft(seg * np.hanning(n)[:, None], n=nfft, axis=0)) ** 2   # (nfft/2+1, 3)
        om = 2 * math.pi * np.fft.rfftfreq(nfft, 1.0 / self.DECIM_HZ)
        lo, hi = self.OMEGA_BAND
        band = (om >= lo) & (om <= min(hi, 0.8 * math.pi * self.DECIM_HZ))
        lobe = 2.0 * 2 * math.pi / (n / self.DECIM_HZ)       # Hann main-lobe half width, rad/s
        k, sc, ss, sw = self.k, self._sc, self._ss, self._sw
        for d in range(3):
            sp = np.where(band, spec[:, d], 0.0)
            peaks = np.flatnonzero((sp[1:-1] > sp[:-2]) & (sp[1:-1] >= sp[2:])) + 1
            if peaks.size:
                peaks = peaks[np.argsort(-sp[peaks])]
                peaks = peaks[sp[peaks] >= self.PEAK_MIN * sp[peaks[0]]]
            for mdl in range(self.m):
                b = mdl * 3 + d
                x, p = self._x[b], self._p[b]
                w = x[sw].copy()
                a = np.hypot(x[sc], x[ss])
                bad = [i for i in range(k) if a[i] < self.WEAK * a.max()]
                for i in range(k):
                    for j in range(i):
                        if i not in bad and j not in bad and \
                                abs(w[i] - w[j]) < max(self.MERGE * max(w[i], w[j]), lobe):
                            bad.append(i if a[i] < a[j] else j)
                good = [i for i in range(k) if i not in bad]
                if not good:
                    continue
                for i in bad:
                    cand = [q for q in peaks if all(abs(om[q] - w[g]) > max(self.MERGE * om[q], lobe)
                                                    for g in good)]
                    # bumpless: the component's present phasor goes to the nearest good one
                    # (same frequency within the resolution, or too weak to matter), so the
                    # estimate does not jump
                    g = min(good, key=lambda g: abs(w[g] - w[i]))
                    x[g] += x[i]
                    x[k + g] += x[k + i]
                    idx = (i, k + i, 2 * k + i)
                    p[idx, :] = 0.0
                    p[:, idx] = 0.0
                    x[i] = x[k + i] = 0.0
                    if cand:                    # to the strongest free peak
                        x[2 * k + i] = w[i] = om[cand[0]]
                        p[i, i] = p[k + i, k + i] = max(self._var[d], 1e-18)
                        p[2 * k + i, 2 * k + i] = (0.5 * lobe) ** 2
                        good.append(i)
                    else:                       # nothing to hold: parked, quiet, at its start frequency
                        x[2 * k + i] = self._w0[i]
                        p[i, i] = p[k + i, k + i] = self.FLOOR * max(self._var[d], 1e-18)
                        p[2 * k + i, 2 * k + i] = (0.05 * self._w0[i]) ** 2

    # -- prediction -------------------------------------------------------------------
    def _positions(self, tau):
        """Position of every batch row tau ahead (the scoring's prediction)."""
        x = self._x
        c, s, w = x[:, self._sc], x[:, self._ss], x[:, self._sw]
        rho = np.exp(-self._beta_b * tau)[:, None]
        return (rho * (c * np.cos(w * tau) - s * np.sin(w * tau))).sum(axis=1) + x[:, -1]

    def predict(self, t_ahead=0.0):
        """Deck motion at t_last + t_ahead (+ the sensor latency): (heave, roll, pitch,
        heave_v, roll_v, pitch_v), each dof from its best model. Zero before the first
        update."""
        if self._t is None:
            return (0.0,) * 6
        tau = float(t_ahead) + self.latency_s + (self._t - self._ts)     # from the state's time
        pos, vel = [0.0] * 3, [0.0] * 3
        for d in range(3):
            p, v = self._motion(int(self._best[d]), d, tau)
            fade = (self._ts - self._fade_t0[d]) / self.FADE_S
            if fade < 1.0:                                      # a model switch in progress
                w = max(fade, 0.0)
                p0, v0 = self._motion(int(self._fade_from[d]), d, tau)
                p, v = w * p + (1.0 - w) * p0, w * v + (1.0 - w) * v0
            pos[d], vel[d] = p, v
        return (pos[0], pos[1], pos[2], vel[0], vel[1], vel[2])

    def _motion(self, model, dof, tau):
        """(position, velocity) of dof from the given model, tau after the state
        (plain floats: a handful of terms)."""
        k = self.k
        x = self._x[model * 3 + dof].tolist()
        beta = float(self.betas[model])
        rho = math.exp(-beta * tau)
        pos, vel = x[-1], 0.0
        for i in range(k):
            c, s, w = x[i], x[k + i], x[2 * k + i]
            co, si = math.cos(w * tau), math.sin(w * tau)
            ct = rho * (c * co - s * si)
            pos += ct
            vel += -w * rho * (c * si + s * co) - beta * ct
        return pos, vel

    def predict_at(self, t):
        """The master's predictor interface: the motion at absolute time t."""
        return self.predict(t - self._t if self._t is not None else 0.0)
