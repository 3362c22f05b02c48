"""Plausibility gate for motion-reference-unit samples (issue 10).

An MRU can fail while still flagging its samples valid: a frozen or saturated
channel, a bit error, a reset to the range ends. The master must not command
the platform after such a sample, so every sample passes :class:`MruGate`
before the deck predictor sees it. A sample is rejected when any channel
(heave, roll, pitch) is

* **at a range end** of the frame's int16 field (+-327.67 mm, +-0.32767 rad):
  a saturated reading is no measurement, whatever its valid bit says;
* **beyond the value bound** (``value_max``: 0.30 m heave, 15 deg roll and
  pitch): no sea this platform operates in moves the deck there;
* **off the motion a moment ago**: each channel has a constant-velocity
  alpha-beta tracker fed with the accepted samples only (the gate's own, not
  the deck estimator's: a drifting estimator can neither make it accept
  nonsense nor reject good samples). The sample must lie within
  ``window`` + 1/2 ``accel_max`` tau^2 of the tracker's prediction, tau the time
  since the last accepted sample. ``window`` is 6 x the RMS innovation of
  the recent accepted samples (a noisy MRU gets a wider window), held within
  ``window_min`` .. ``window_max`` (heave 20..100 mm, angles 0.5..3 deg);
  ``accel_max`` (heave 10 m/s^2, angles 10 rad/s^2) is what a deck cannot
  exceed, so the window grows with a gap only as a real deck could move;
* **faster than a deck moves**: the tracker's velocity after the sample must
  stay within ``rate_max`` (heave 2 m/s, angles 1 rad/s).

A rejected sample is dropped (the master rides on its prediction, as for a
lost frame); :attr:`MruGate.rejected` counts them and :attr:`MruGate.reason`
says why the last one went. The master treats the MRU as lost when no
*accepted* sample came for its ``mru_timeout_s`` (0.1 s): the same reaction
as a silent MRU. A tracker that accepted nothing for ``reacquire_s`` (1 s)
starts afresh: the first sample then passes on the range and value bounds
alone.

The defaults are for the model-scale platform (stroke +-100 mm) and the
seas of stilldeck_emu (regular: 60 mm heave, 2 deg at 2.1 s; noise cases up
to 10 % of the amplitude as white noise); docs/reliability.md has the
figures.
"""
from __future__ import annotations

import dataclasses
import math

RANGE_END = (0.32767, 0.32767, 0.32767)   # int16 x 10 um / 10 urad: the frame's largest magnitude
CHANNELS = ("heave", "roll", "pitch")


@dataclasses.dataclass(frozen=True)
class GateConfig:
    value_max: tuple = (0.30, math.radians(15.0), math.radians(15.0))     # m, rad, rad
    rate_max: tuple = (2.0, 1.0, 1.0)                                     # m/s, rad/s
    accel_max: tuple = (10.0, 10.0, 10.0)                                 # m/s^2, rad/s^2
    window_min: tuple = (0.020, math.radians(0.5), math.radians(0.5))
    window_max: tuple = (0.100, math.radians(3.0), math.radians(3.0))
    window_sigmas: float = 6.0
    alpha: float = 0.5                 # tracker gains (position, velocity)
    beta: float = 0.1
    rms_tau_s: float = 1.0             # time constant of the innovation RMS
    reacquire_s: float = 1.0

    def __post_init__(self):
        for name in ("value_max", "rate_max", "accel_max", "window_min", "window_max"):
            v = getattr(self, name)
            if len(v) != 3 or not all(x > 0 and math.isfinite(x) for x in v):
                raise ValueError(f"GateConfig.{name} needs three positive finite values, got {v!r}")
        if any(lo > hi for lo, hi in zip(self.window_min, self.window_max)):
            raise ValueError("GateConfig.window_min must not exceed window_max")
        if not (0 < self.alpha <= 1 and 0 <= self.beta < 1):
            raise ValueError("GateConfig: 0 < alpha <= 1 and 0 <= beta < 1")
        if not (self.window_sigmas > 0 and self.rms_tau_s > 0 and self.reacquire_s > 0):
            raise ValueError("GateConfig: window_sigmas, rms_tau_s and reacquire_s must be > 0")


class MruGate:
    """``accept(t, heave_m, roll_rad, pitch_rad)`` -> True to use the sample."""

    def __init__(self, config: GateConfig | None = None):
        self.cfg = config or GateConfig()
        self.rejected = 0
        self.accepted = 0
        self.reason = None             # why the last sample was rejected
        self.run = 0                   # rejected in a row
        self._t = None                 # time of the last accepted sample
        self._x = [0.0, 0.0, 0.0]
        self._v = [0.0, 0.0, 0.0]
        self._ms = self._ms0()         # mean square innovation

    def _ms0(self):
        # a fresh tracker starts at the widest window and narrows as it learns the noise
        return [(w / self.cfg.window_sigmas) ** 2 for w in self.cfg.window_max]

    def window(self, k: int, tau: float) -> float:
        """Innovation window of channel k after tau s without an accepted sample."""
        c = self.cfg
        w = min(max(c.window_sigmas * math.sqrt(self._ms[k]), c.window_min[k]), c.window_max[k])
        return w + 0.5 * c.accel_max[k] * tau * tau

    def _reject(self, why: str) -> bool:
        self.rejected += 1
        self.run += 1
        self.reason = why
        return False

    def accept(self, t: float, heave_m: float, roll_rad: float, pitch_rad: float) -> bool:
        c = self.cfg
        y = (heave_m, roll_rad, pitch_rad)
        for k, v in enumerate(y):
            if not math.isfinite(v) or abs(v) >= RANGE_END[k] - 5e-6:
                return self._reject(f"{CHANNELS[k]} at its range end ({v:+.5f})")
            if abs(v) > c.value_max[k]:
                return self._reject(f"{CHANNELS[k]} {v:+.4f} beyond {c.value_max[k]:.4f}")
        if self._t is not None and t - self._t > c.reacquire_s:
            self._t = None
        if self._t is None:
            self._x, self._v, self._ms = list(y), [0.0, 0.0, 0.0], self._ms0()
            self._t = t
            return self._take()
        tau = t - self._t
        if tau <= 0:
            return self._reject("not later than the last sample")
        new_x, new_v, new_ms = [], [], []
        a = min(1.0, tau / c.rms_tau_s)
        for k, v in enumerate(y):
            pred = self._x[k] + self._v[k] * tau
            r = v - pred
            if abs(r) > self.window(k, tau):
                return self._reject(f"{CHANNELS[k]} {r:+.4f} off the prediction (window {self.window(k, tau):.4f})")
            vk = self._v[k] + c.beta * r / tau
            if abs(vk) > c.rate_max[k]:
                return self._reject(f"{CHANNELS[k]} rate {vk:+.3f} beyond {c.rate_max[k]:.3f}")
            new_x.append(pred + c.alpha * r)
            new_v.append(vk)
            new_ms.append((1.0 - a) * self._ms[k] + a * r * r)
        self._x, self._v, self._ms, self._t = new_x, new_v, new_ms, t
        return self._take()

    def _take(self) -> bool:
        self.accepted += 1
        self.run = 0
        return True
