"""The closed loop: six firmware drives, six electric cylinders, the Stewart
platform on a moving deck, and the compensation setpoints.

Rates (see docs/emulator.md):
  * current loop 20 kHz: ADC/encoder models, sd_drive_tick, inverter, dq motor
    (compiled kernel, emulator/kernel/hil.c);
  * platform rigid-body step, coupled to the six motor shafts: every
    ``plat_div`` ticks (default 4, i.e. 5 kHz, also in the kernel);
  * deck motion: evaluated in closed form at 200 Hz, cubic-Hermite interpolated
    to the platform steps in the kernel (periods >= 2 s: error < 1 nm);
  * setpoints (compensation master): ``control_hz`` (default 200 Hz, the MRU
    rate and a CSP cycle of 5 ms), ``sd_drive_set_position_um`` with the CSP
    interpolation time = one control period and velocity feed-forward;
  * logging of the top pose: 1 kHz; CSV and gains: the control rate.

The plant (docs/emulator.md, "Plant regimes"): ``SimConfig.plant`` is a
``PlantConfig`` (regime "ideal" for the paper comparison, "nonideal" with the
faults of a real plant drawn per leg from the seed); ``SimConfig.events`` are
timed ``PlantEvent``s and ``Simulation.inject_*`` inject faults at once (gate
driver, stalled current loop, drive power, encoder, brake, DC bus). A state
the mechanism cannot take (joint cone, end-stop overrun, a singularity) stops
the run with ``PlantError``.

Extension points (documented in docs/emulator.md):
  * ``drive_factory(leg, cfg) -> sd_drive_t*`` builds each drive (cfg is a
    ``sd_drive_config_t *`` of the firmware ffi, already filled in);
  * ``setpoint_source``: an object with ``start(sim)`` and ``step(sim, t_s)``
    called before every chunk (default: DirectSetpoints);
  * ``on_chunk(sim, t_s)`` after every chunk of ``chunk_s`` of simulated time.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field, replace

import numpy as np
from stilldeck.commission import RETURN_SPEED_UM_S, SWITCH_EDGE_UM, _count_diff

from . import plant as plantmod
from . import stewart
from .plant import MotorParams, ScrewParams, FrictionParams, PlantConfig
from .stewart import HOME_HEIGHT_M, PlatformParams

DEFAULT_VBUS_V = 310.0
L0 = stewart.LEG_NEUTRAL_M
# homing pre-roll: the enable sequence (calibration, alignment, brake release)
# takes 1.7 s; the legs' home switch edge and the mean speed of the return to
# mid-stroke are the host's (`stilldeck home` does the same over CAN)
ENABLE_S = 3.0


def needs_homing(pc: PlantConfig):
    """A plant whose power-up stroke the drives cannot know (incremental
    encoders, the leg anywhere in its travel) and whose brakes hold it before
    t = 0 (the physics runs in the pre-roll): the drives home there before
    CSP (method 5). Without brakes (a test plant) the legs would coast while
    the drives wait: they keep method 37 (power-up = home)."""
    return bool(pc.brakes and (pc.powerup_stroke or pc.powerup_strokes_mm is not None))


def homing_preroll_s(cfg):
    """Upper bound of the homing pre-roll from a drive configuration (its
    homing speeds and soft limits, not the plant's truth: the drives do not
    know where the legs stand): the enable sequence, homing 1 (fast search
    over the whole travel, past the edge, slow approach, up to 1.5 turns to
    the index), homing 2 (with the home offset learnt from homing 1: from
    the index back over the edge and again), the return to mid-stroke; 1 s
    margin per phase. Seconds."""
    vf, vs, acc = cfg.home_speed_fast_um_s, cfg.home_speed_slow_um_s, cfg.home_accel_um_s2
    turn = cfg.screw_lead_um * 1000.0 / cfg.reduction_x1000
    margin = turn / 2 + vs * vs / (2.0 * acc) + 500.0
    ramps = 4.0 * vf / acc
    travel = cfg.stroke_max_um - cfg.stroke_min_um
    approach = (2 * margin + 1.5 * turn) / vs
    home1 = travel / vf + margin / vf + approach + ramps + 1.0
    home2 = (1.5 * turn + margin) / vf + approach + ramps + 1.0
    back = -SWITCH_EDGE_UM / RETURN_SPEED_UM_S + 1.0
    return ENABLE_S + home1 + home2 + back


def _smoothstep(x):
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def enable_drives(sim):
    """Position mode, the run's controller, power on and the enable sequence
    (Simulation.enable_drives): every drive (a setpoint source's start)."""
    _, lib = sim.fw
    for d in sim.drives:
        lib.sd_drive_set_mode(d, lib.SD_MODE_POSITION)
        lib.sd_drive_set_posctrl(d, sim.posctrl)
    sim.enable_drives()


class DirectSetpoints:
    """The compensation master by direct call: sensor -> estimator -> IK -> drives.

    Every control period it samples the scenario's motion sensor (at the
    sensor's own rate), updates the DeckEstimator, predicts the deck motion
    ``lookahead_s`` ahead (default: one control period, the CSP interpolation
    time, so the interpolated reference arrives where the deck will be), and
    sends each leg the stroke that cancels it with ``sd_drive_set_position_um``
    (interp_us = control period, velocity feed-forward from the predicted deck
    rates). The compensation is blended in over ``ramp_s`` from neutral.
    The legs come from the host master's workspace limiter
    (``stilldeck.workspace.Envelope``, ``envelope_policy`` saturate or
    neutral), set up at the first step from the drives' soft limits, speed
    clamp and stop time, unless an ``envelope`` is given. ``envelope_policy``
    "off" (this direct path only, never the master's) sends the wish as it
    is, each leg its compensating stroke: the issue-10 reproduction, which
    drives a sea beyond the stroke into the end stops. When a drive faults,
    every leg stops together (``_coordinated_stop``: the synchronised stop,
    then disable and brake), as the drives and the CAN master do."""

    # with brakes the plant runs before t = 0 and the drives' enable sequence
    # (calibration, alignment, brake release) runs on it in this pre-roll; on a
    # plant whose power-up stroke is unknown the drives home there too and the
    # pre-roll is the homing bound (Simulation._home_live, homing_preroll_s)
    preroll_s = ENABLE_S
    homes_drives = True

    def __init__(self, control_hz=200.0, lookahead_s=None, ramp_s=1.0, seed=0, feedforward=True,
                 envelope_policy="saturate", envelope=None):
        if envelope_policy not in ("saturate", "neutral", "off"):
            raise ValueError(f"envelope policy must be saturate, neutral or off, got {envelope_policy!r}")
        self.envelope_policy = envelope_policy
        self.envelope = envelope
        self.stop_t = None            # coordinated stop: when, and the legs whose fault started it
        self.stop_legs = []
        self.control_hz = float(control_hz)
        self.lookahead_s = lookahead_s
        self.ramp_s = float(ramp_s)
        self.seed = seed
        self.feedforward = bool(feedforward)
        self.sensor = None
        self.estimator = None
        self.next_control = 0.0
        self.next_sample = 0.0
        self.range_errors = 0

    def start(self, sim):
        enable_drives(sim)
        self.sensor = sim.scenario.make_sensor(sim.seed)
        self.estimator = sim.scenario.make_estimator(seed=sim.seed)
        self.period = 1.0 / self.control_hz
        if self.lookahead_s is None:
            self.lookahead_s = self.period
        self.interp_us = int(round(self.period * 1e6))
        self.next_control = 0.0
        self.next_sample = 0.0
        self.n_samples = 0
        self.n_control = 0
        self._block = None
        self._block0 = 0

    BLOCK = 200

    def _measure(self, sim, t):
        # The sensor sees only the deck, never the platform, so its samples are
        # drawn in blocks (vectorised, in time order as MotionSensor requires);
        # the estimator still fuses them one by one, at their own times.
        while self.next_sample <= t + 1e-12:
            j = self.n_samples - self._block0
            if self._block is None or j >= len(self._block[0]):
                self._block0 = self.n_samples
                ts = (self.n_samples + np.arange(self.BLOCK)) / self.sensor.rate_hz
                true = sim.true_deck_block(ts)
                h, r, p = self.sensor.measure(ts, true)
                self._block = (ts, np.asarray(h, float), np.asarray(r, float), np.asarray(p, float))
                j = 0
            ts, h, r, p = self._block
            self.estimator.update(float(ts[j]), float(h[j]), float(r[j]), float(p[j]))
            self.n_samples += 1
            self.next_sample = self.n_samples / self.sensor.rate_hz

    def _coordinated_stop(self, sim, t):
        """One drive faulted: every leg stops along the synchronised stop (the
        same time on every leg, as the drives do on each other's EMCY over CAN),
        then each is disabled (its brake closes). True while stopping/stopped."""
        _, lib = sim.fw
        if self.stop_t is None:
            faulted = [i + 1 for i, d in enumerate(sim.drives) if lib.sd_drive_faults(d)]
            if not faulted:
                return False
            self.stop_t, self.stop_legs = t, faulted
            for d in sim.drives:
                lib.sd_drive_sync_stop(d, 0)
        for d in sim.drives:
            if lib.sd_drive_stop_done(d) and not lib.sd_drive_faults(d):
                lib.sd_drive_enable(d, False)
        return True

    def step(self, sim, t):
        if t + 1e-12 < self.next_control:
            return
        self.n_control += 1
        self.next_control = self.n_control * self.period
        self._measure(sim, t)
        if self._coordinated_stop(sim, t):
            return
        if self.envelope is None and self.envelope_policy != "off":   # the drives' own limits, as the master reads them
            from stilldeck import workspace
            cfgs = sim.drive_configs
            stop_us = getattr(cfgs[0], "sync_stop_us", None)
            limits = workspace.DriveLimits.from_drives([c.stroke_min_um for c in cfgs],
                                                       [c.stroke_max_um for c in cfgs],
                                                       [c.speed_max_mrad_s for c in cfgs], stop_us or None)
            self.envelope = workspace.Envelope(limits, self.envelope_policy, ramp_s=self.ramp_s)
        h, r, p, hv, rv, pv = self.estimator.predict(self.lookahead_s)
        if self.ramp_s > 0:
            x = min(max(t / self.ramp_s, 0.0), 1.0)
            w, w_dot = _smoothstep(x), 6.0 * x * (1.0 - x) / self.ramp_s
        else:
            w, w_dot = 1.0, 0.0
        q = np.array([h, r, p])
        q_dot = w * np.array([hv, rv, pv]) + w_dot * q
        if self.envelope_policy == "off":     # each leg its compensating stroke, as before the limiter
            legs, rates = stewart.compensating_legs_and_rates(h * w, r * w, p * w, hv * w, rv * w, pv * w)
            legs_um, rates_um = (np.asarray(legs) - L0) * 1e6, np.asarray(rates) * 1e6
        else:
            legs_um, rates_um = self.envelope.step(t + self.lookahead_s, w * q, q_dot, self.period)
        _, lib = sim.fw
        targets = sim.leg_targets_um
        # plain floats: round() of a Python float is the same half-to-even rounding as
        # of a numpy float, at a fraction of the cost (12 per cycle)
        legs_l = np.asarray(legs_um, float).tolist()
        rates_l = np.asarray(rates_um, float).tolist()
        set_position, interp_us, ffon = lib.sd_drive_set_position_um, self.interp_us, self.feedforward
        for i, d in enumerate(sim.drives):
            target = int(round(legs_l[i]))
            targets[i] = target
            ff = int(round(rates_l[i])) if ffon else 0
            if set_position(d, target, ff, interp_us) != 0:
                self.range_errors += 1


class PaperSetpoints:
    """The paper's setpoint path (Li et al. 2024, section 3 and Fig. 3), an idealisation:
    the TRUE deck pose (the Simulink Transform Sensor: no sensor, no noise, no
    latency -- an oracle input by construction) sampled at the position-loop rate,
    inverse kinematics, and each leg's target stepped into its drive
    (``sd_drive_set_position_um(target, 0, 0)``): no estimator, no prediction, no
    velocity feed-forward from the master, no CSP interpolation or hold. The
    compensation is blended in from neutral over ``ramp_s`` as in DirectSetpoints.
    The run's chunk must be one sample period (SimConfig.chunk_s = 1 / rate_hz).
    Noise cases: the paper adds its noise to the measured motion, and the case's
    noise (scenarios.py: 10 % / 1 % / 1 % of the amplitude, white, per 200 Hz sample)
    stepped into the position references unfiltered trips the drives (measured:
    overspeed on up to six legs, docs/emulator.md "Paper regime"). So in the noise
    cases the pose is the case's sensor (ideal + noise, 200 Hz) through the
    scenario's deck estimator (the online one by default), evaluated at 1 kHz for the
    present instant: filtered, but not predicted and not fed forward.

    It also samples, every period of the metrics' window, the drives' voltage use
    |(vd, vq)| / (0.96 Vdc/sqrt 3) (``voltage_use_max``): the paper's source is ideal,
    so a run in this regime should stay below 1 (a saturating leg would add an error
    the paper does not have)."""

    BLOCK = 500
    preroll_s = ENABLE_S          # as DirectSetpoints: enable (and homing) before t = 0
    homes_drives = True

    def __init__(self, rate_hz=1000.0, ramp_s=1.0):
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError("rate_hz must be positive, got %r" % (rate_hz,))
        self.rate_hz = float(rate_hz)
        self.ramp_s = float(ramp_s)
        self.range_errors = 0
        self.voltage_use_max = 0.0

    def start(self, sim):
        chunk = sim.cfg.chunk_s or 1.0 / sim.cfg.control_hz
        if abs(chunk * self.rate_hz - 1.0) > 1e-9:
            raise ValueError("PaperSetpoints needs one chunk per sample: chunk_s = %g s, rate %g Hz"
                             % (chunk, self.rate_hz))
        enable_drives(sim)
        ffi, lib = sim.fw
        self._sig = ffi.new("sd_signals_t *")
        self.n = 0
        self._k0 = 0
        self._targets = None
        self.noisy = any(getattr(sim.scenario, "noise_std", (0.0, 0.0, 0.0)))
        if self.noisy:
            self.sensor = sim.scenario.make_sensor(sim.seed)
            self.estimator = sim.scenario.make_estimator(seed=sim.seed)
            self._n_samples = 0

    def _estimated_block(self, sim, ts):
        """Noise cases: the estimator's present estimate at the times ts."""
        sen, est = self.sensor, self.estimator
        out = np.empty((ts.size, 3))
        tn = np.arange(self._n_samples, int(math.floor(ts[-1] * sen.rate_hz + 1e-9)) + 1) / sen.rate_hz
        h, r, p = sen.measure(tn, sim.true_deck_block(tn)) if tn.size else ((), (), ())
        j = 0
        for i, t in enumerate(ts):
            while j < tn.size and tn[j] <= t + 1e-12:
                est.update(float(tn[j]), float(h[j]), float(r[j]), float(p[j]))
                j += 1
            out[i] = est.predict(t - est.t_last)[:3] if est.t_last is not None else 0.0
        self._n_samples += tn.size
        return out[:, 0], out[:, 1], out[:, 2]

    def _block(self, sim, k0):
        """Targets (um, int) of samples k0 .. k0 + BLOCK - 1, vectorised."""
        ts = (k0 + np.arange(self.BLOCK)) / self.rate_hz
        h, r, p = self._estimated_block(sim, ts) if self.noisy else sim.true_deck_block(ts)
        w = np.array([_smoothstep(t / self.ramp_s) if self.ramp_s > 0 else 1.0 for t in ts])
        legs = stewart.compensating_leg_lengths(h * w, r * w, p * w)
        self._targets = np.rint((legs - L0) * 1e6).astype(np.int64)
        self._k0 = k0

    def step(self, sim, t):
        k = int(round(t * self.rate_hz))
        if self._targets is None or k - self._k0 >= self.BLOCK:
            self._block(sim, k)
        row = self._targets[k - self._k0]
        ffi, lib = sim.fw
        sig = self._sig
        vmax = 0.0
        for i, d in enumerate(sim.drives):
            target = int(row[i])
            sim.leg_targets_um[i] = target
            if lib.sd_drive_set_position_um(d, target, 0, 0) != 0:
                self.range_errors += 1
            lib.sd_drive_signals(d, sig)
            lim = 0.96 * sig.vbus_mv / math.sqrt(3.0)
            if lim > 0:
                vmax = max(vmax, math.hypot(sig.vd_mv, sig.vq_mv) / lim)
        if t >= getattr(sim, "metric_start_s", 0.0):        # the metrics' window: after the ramp-in
            self.voltage_use_max = max(self.voltage_use_max, vmax)
        self.n += 1


class PlantError(RuntimeError):
    """The platform reached a state the mechanism cannot take (hil_run -2): the run
    stops here. .result is the RunResult up to that moment (or None)."""

    def __init__(self, message, *, code=0, leg=0, value=0.0, t_s=None, result=None):
        super().__init__(message)
        self.code, self.leg, self.value, self.t_s, self.result = code, leg, value, t_s, result


EVENT_KINDS = ("gate_fault", "stall", "power", "encoder", "brake_fail", "supply")


@dataclass
class PlantEvent:
    """A timed change of the plant (SimConfig.events), applied at the first
    platform step at or after t_s. kind and its arguments:

      gate_fault  leg, on=True       gate-driver fault: bridge off, SD_DIN_BREAK
      stall       leg, on=True       current-loop interrupt stalled (PWM holds its duties, brake coil drops)
      power       leg, on=False      drive loses power (on=True: power returns, drive re-initialised)
      encoder     leg, mode="frozen" | "jumping" | "ok", prob=, counts=; or jump=N (one jump of N counts)
      brake_fail  leg, on=True       the brake never opens again
      supply      v=volts            the DC supply's voltage (a dip, a loss); r_ohm=, c_f= to change the bus
    """
    t_s: float
    kind: str
    leg: int | None = None
    args: dict = field(default_factory=dict)


@dataclass
class SimConfig:
    current_hz: int = 20000
    plat_div: int = 4
    control_hz: float = 200.0
    log_hz: float = 1000.0
    deck_hz: float = 200.0
    chunk_s: float | None = None            # default: one control period
    vbus_v: float = DEFAULT_VBUS_V
    motor: MotorParams = field(default_factory=MotorParams)
    screw: ScrewParams = field(default_factory=ScrewParams)
    friction: FrictionParams = field(default_factory=FrictionParams)
    platform: PlatformParams = field(default_factory=PlatformParams)
    adc_offset_counts: tuple = (0.0,) * 12
    adc_noise_counts: float = 0.0
    encoder_cpr: int | None = None          # None: the drive's default config
    stop_k_n_per_m: float = 2.0e6           # mechanical end stops at 326 / 526 mm
    stop_c_ns_per_m: float = 2.0e4
    ramp_s: float = 1.0
    # setpoint path: velocity feed-forward and prediction horizon (None: one control period)
    feedforward: bool = True
    lookahead_s: float | None = None
    metric_start_s: float | None = None     # None: min(2 s, duration / 2)
    # the drives' speed clamp and over-speed trip; None: the firmware's defaults
    # (240 / 250 rad/s from the motor's back-EMF, docs/fixed-point.md), which serve
    # the regular case's 197 rad/s (the 310 V bus still limits the speed through
    # the back-EMF, ~188 rad/s; that is modelled, not hidden)
    speed_max_mrad_s: int | None = None
    speed_limit_mrad_s: int | None = None
    config_overrides: dict = field(default_factory=dict)   # sd_drive_config_t fields, applied last
    # the plant: regime and per-leg non-idealities (plant.PlantConfig), timed faults
    plant: PlantConfig = field(default_factory=lambda: PlantConfig.preset(plantmod.DEFAULT_PLANT))
    events: list = field(default_factory=list)              # PlantEvent
    # validity of the mechanism: the leg joints' cone (at base and top) and how far
    # a leg may overrun an end stop before the state counts as impossible
    joint_limit_deg: float = 60.0
    stop_overtravel_m: float = 0.010


@dataclass
class RunResult:
    scenario: str
    controller: str
    seed: int
    duration_s: float
    wall_s: float
    t: np.ndarray                    # log times (1 kHz)
    top: np.ndarray                  # (N, 3): heave mm, roll deg, pitch deg (inertial)
    uncomp: np.ndarray               # (N, 3): the same without compensation
    legs_mm: np.ndarray              # (N, 6) actual leg lengths
    t_ctl: np.ndarray                # control-rate times
    gains: np.ndarray                # (M, 3) leg 1 kp, ki, kd
    deck: np.ndarray                 # (N, 3) deck heave mm, roll deg, pitch deg
    wave: np.ndarray                 # (N,) wave elevation m
    metric_start_s: float
    faults: list
    range_errors: int
    voltage_use_max: float | None = None   # peak |v| / voltage limit (PaperSetpoints only)
    regime: str = "ideal"            # the plant regime's label (PlantConfig.label())
    preroll: dict = field(default_factory=dict)   # Simulation.preroll: what ran before t = 0

    def window(self):
        return self.t >= self.metric_start_s - 1e-9

    def metrics(self):
        w = self.window()
        keys = ("heave_mm", "roll_deg", "pitch_deg")

        def rms(a):
            return {k: float(np.sqrt(np.mean(a[w, i] ** 2))) for i, k in enumerate(keys)}

        return {
            "rmse": rms(self.top),
            "max_abs": {k: float(np.max(np.abs(self.top[w, i]))) for i, k in enumerate(keys)},
            "uncompensated_rmse": rms(self.uncomp),
        }

    def to_json(self):
        d = {"scenario": self.scenario, "controller": self.controller, "seed": self.seed,
             "regime": self.regime, "duration_s": self.duration_s, "wall_s": round(self.wall_s, 3),
             "realtime_factor": round(self.duration_s / self.wall_s, 2) if self.wall_s > 0 else None}
        d.update(self.metrics())
        # a faulted drive makes the figures meaningless: say so in the machine output too
        d["faults"] = [int(f) for f in self.faults]
        d["range_errors"] = int(self.range_errors)
        if self.voltage_use_max is not None:
            d["voltage_use_max"] = round(float(self.voltage_use_max), 4)
        d["preroll"] = dict(self.preroll)
        return d


def kernel_params(hffi, c: SimConfig, *, i_fullscale_a, vbus_fullscale_v, encoder_cpr, truth=None,
                  plant_flags=0):
    """hil_params_t for the kernel from the emulator's configuration and the
    drive's sensing scales (so plant and firmware agree on counts); truth (a
    plant.PlantTruth) puts in the non-ideal plant's values (the rotor phases
    follow from its power-up strokes), plant_flags its HIL_PLANT_* bits."""
    p = hffi.new("hil_params_t *")
    p.dt_s = 1.0 / c.current_hz
    p.plat_div = c.plat_div
    m = c.motor
    p.r_ohm, p.l_h, p.psi_wb, p.j_kgm2, p.b_nms = m.r_ohm, m.l_h, m.psi_wb, m.j_kgm2, m.b_nms
    p.pole_pairs = m.pole_pairs
    p.coulomb_nm = c.friction.coulomb_nm
    p.coulomb_vel_rad_s = c.friction.coulomb_vel_rad_s
    p.viscous_extra_nms = c.friction.viscous_nms
    p.vbus_v = c.vbus_v
    p.i_fullscale_a = i_fullscale_a
    p.vbus_fullscale_v = vbus_fullscale_v
    for k in range(12):
        p.adc_offset_counts[k] = c.adc_offset_counts[k]
    p.adc_noise_counts = c.adc_noise_counts
    p.encoder_cpr = encoder_cpr
    p.lead_m = c.screw.lead_m
    p.ratio = c.screw.ratio
    p.leg_neutral_m = stewart.LEG_NEUTRAL_M
    p.leg_min_m = stewart.LEG_MIN_M
    p.leg_max_m = stewart.LEG_MAX_M
    p.stop_k_n_per_m = c.stop_k_n_per_m
    p.stop_c_ns_per_m = c.stop_c_ns_per_m
    for k, v in enumerate(stewart.BASE_JOINTS.ravel()):
        p.base_joints[k] = v
    for k, v in enumerate(stewart.TOP_JOINTS.ravel()):
        p.top_joints[k] = v
    p.mass_kg = c.platform.mass_total
    for k, v in enumerate(c.platform.inertia_body().ravel()):
        p.inertia_body[k] = v
    p.gravity_mps2 = c.platform.gravity_mps2
    p.joint_limit_rad = math.radians(c.joint_limit_deg) if c.joint_limit_deg else 0.0
    p.stop_overtravel_m = c.stop_overtravel_m
    p.home_edge_m = c.plant.home_edge_mm * 1e-3
    p.home_jitter_m = c.plant.home_jitter_mm * 1e-3
    p.plant_flags = plant_flags
    for i in range(6):
        p.encoder_dir[i] = 1
        p.brake_release_s[i] = c.plant.brake_release_ms * 1e-3
        p.brake_engage_s[i] = c.plant.brake_engage_ms * 1e-3
        p.brake_hold_nm[i] = c.plant.brake_hold_x_rated * c.motor.rated_torque_nm
    p.bus_c_f = c.plant.bus_c_f
    p.bus_r_ohm = c.plant.bus_r_ohm
    if truth is not None:
        k = c.screw.k_m_per_rad
        p.encoder_cpr_plant = truth.encoder_cpr
        p.home_edge_m, p.home_jitter_m = truth.home_edge_m, truth.home_jitter_m
        for i in range(12):
            p.adc_offset_counts[i] = c.adc_offset_counts[i] + truth.adc_offset_counts[i]
            p.adc_gain_err[i] = truth.adc_gain_err[i]
        for i in range(6):
            p.encoder_dir[i] = int(truth.encoder_dir[i])
            p.index_angle_rad[i] = truth.index_angle_rad[i]
            p.elec_phase_rad[i] = plantmod.elec_phase_rad(truth.elec_offset_counts[i], truth.powerup_stroke_m[i] / k,
                                                          truth.encoder_dir[i], truth.encoder_cpr, c.motor.pole_pairs)
            p.brake_release_s[i] = truth.brake_release_s[i]
            p.brake_engage_s[i] = truth.brake_engage_s[i]
            p.brake_hold_nm[i] = truth.brake_hold_nm[i]
    return p


def plant_flags(hlib, pc: PlantConfig, brake_source):
    """HIL_PLANT_* bits of a PlantConfig; brake_source "drive" or "pwm"."""
    f = 0
    if pc.brakes:
        f |= hlib.HIL_PLANT_BRAKES
        if brake_source == "pwm":
            f |= hlib.HIL_PLANT_BRAKE_FROM_PWM
    if pc.bus_c_f > 0 and pc.bus_r_ohm > 0:
        f |= hlib.HIL_PLANT_BUS_DYNAMIC
        if pc.bus_rectifier:
            f |= hlib.HIL_PLANT_BUS_RECTIFIER
    return f


def resolve_brake_source(pc: PlantConfig, ffi):
    """"auto": "drive" once the firmware drives its brake (sd_signals_t has
    brake_released, contracts section 3), else "pwm" (the coil follows
    pwm_enable: the transitional default while the firmware leaves
    sd_tick_out_t.brake_release at 0)."""
    if pc.brake_source != "auto":
        return pc.brake_source
    names = {f for f, _ in ffi.typeof("sd_signals_t").fields}
    return "drive" if "brake_released" in names else "pwm"


_ERR_TEXT = {1: "a leg joint beyond its cone", 2: "the platform crossed a singularity (another "
             "forward-kinematics branch)", 3: "a leg overran its end stop", 4: "the state is not finite",
             5: "the platform equations could not be solved"}


def default_drive_factory(sim):
    ffi, lib = sim.fw
    size = lib.sd_drive_size()

    def factory(leg, cfg):
        buf = ffi.new("uint64_t[]", (size + 7) // 8)     # 8-byte aligned
        sim._keep.append(buf)
        d = ffi.cast("sd_drive_t *", buf)
        rc = lib.sd_drive_init(d, cfg)
        if rc != lib.SD_OK:
            raise RuntimeError("sd_drive_init failed for leg %d (%d)" % (leg, rc))
        return d

    return factory


class Simulation:
    """Six firmware drives + plant on a moving deck. See the module docstring."""

    def __init__(self, scenario, controller="pid", *, seed=0, config: SimConfig | None = None,
                 drive_factory=None, setpoint_source=None, on_chunk=None, fw=None):
        from . import kernel
        if fw is None:
            from . import fw as fwmod
            fw = fwmod.load()
        from .regimes import CONTROLLERS, ff_overrides
        if controller not in CONTROLLERS:
            raise ValueError("controller must be one of %s, got %r" % (", ".join(CONTROLLERS), controller))
        self.scenario = scenario
        self.controller = controller
        self.seed = int(seed)
        self.cfg = config or SimConfig()
        self.fw = fw
        self.hil = kernel.load()
        ffi, lib = self.fw
        self.posctrl = lib.SD_POSCTRL_BPPID if controller == "bppid" else lib.SD_POSCTRL_PID
        self._keep = []
        self._ran = False
        self.on_chunk = on_chunk
        # pid-ff: the drive feeds its own reference's speed and acceleration forward
        # (regimes.py), so the master sends no velocity offset on top
        ctl_ff = ff_overrides(self.cfg) if controller == "pid-ff" else {}
        self.setpoint_source = setpoint_source or DirectSetpoints(
            control_hz=self.cfg.control_hz, ramp_s=self.cfg.ramp_s, seed=self.seed,
            feedforward=self.cfg.feedforward and not ctl_ff, lookahead_s=self.cfg.lookahead_s)
        self.leg_targets_um = np.zeros(6, dtype=np.int64)

        # drive configuration: the firmware defaults, then the emulator's plant facts
        self.drive_configs = []
        self.drives = []
        factory = drive_factory or default_drive_factory(self)
        for leg in range(1, 7):
            cfg = ffi.new("sd_drive_config_t *")
            lib.sd_drive_default_config(cfg)
            cfg.current_loop_hz = self.cfg.current_hz
            cfg.pole_pairs = self.cfg.motor.pole_pairs
            # this plant is ideal: commutation known, no brake, power-up = home (method 37)
            from .fw import ideal_plant_config
            ideal_plant_config(cfg)
            # a plant with brakes / an unknown rotor offset: the drive sequences
            # its brake / identifies the offset by its alignment at the first enable
            if self.cfg.plant.brakes:
                cfg.brake_fitted = 1
            if self.cfg.plant.elec_offset:
                cfg.encoder_absolute = 0
            # the leg stood anywhere at power-up (incremental encoder): home on the
            # switch + index (0x6098 = 5); the pre-roll homes every leg (_home_live)
            if needs_homing(self.cfg.plant):
                cfg.home_method = 5
                cfg.home_offset_um = SWITCH_EDGE_UM
            cfg.screw_lead_um = int(round(self.cfg.screw.lead_m * 1e6))
            cfg.reduction_x1000 = int(round(self.cfg.screw.ratio * 1000))
            if self.cfg.encoder_cpr:
                cfg.encoder_cpr = int(self.cfg.encoder_cpr)
            cfg.posctrl = self.posctrl
            if self.cfg.speed_max_mrad_s is not None:
                cfg.speed_max_mrad_s = self.cfg.speed_max_mrad_s
            if self.cfg.speed_limit_mrad_s is not None:
                cfg.speed_limit_mrad_s = self.cfg.speed_limit_mrad_s
            cfg.bp_seed = (self.seed * 7919 + leg) & 0xFFFFFFFF
            for k, v in ctl_ff.items():
                setattr(cfg, k, v)
            for k, v in self.cfg.config_overrides.items():
                setattr(cfg, k, v)
            self.drive_configs.append(cfg)
            self.drives.append(factory(leg, cfg))
        self._factory = factory
        # callbacks(leg 1..6, powered: bool) when a drive loses or regains power
        # (a CANopen layer silences or reboots the node)
        self.power_listeners = []
        self._init_kernel()

    # -- start-up: the drives' enable sequence with the plant standing still ---------
    def frozen_inputs(self):
        """sd_tick_in_t[6]: what the sensors of the plant standing still (no
        current, the encoder where each leg is, the bus) read; made again only
        when a leg has moved since."""
        key = tuple(self.state.theta_rad[i] for i in range(6))
        if getattr(self, "_frozen_key", None) == key:
            return self._frozen_in
        ffi, _ = self.fw
        hffi, hlib = self.hil
        p = self.params
        arr = ffi.new("sd_tick_in_t[6]")
        for i in range(6):
            t = arr[i]
            st = self.state
            t.adc_ia = hlib.hil_adc_count(0.0, p.i_fullscale_a, p.adc_gain_err[2 * i], p.adc_offset_counts[2 * i], 0.0)
            t.adc_ib = hlib.hil_adc_count(0.0, p.i_fullscale_a, p.adc_gain_err[2 * i + 1],
                                          p.adc_offset_counts[2 * i + 1], 0.0)
            t.adc_vbus = min(max(int(math.floor(p.vbus_v / p.vbus_fullscale_v * 4096.0 + 0.5)), 0), 4095)
            # the plant's own encoder (origin at power-up, direction, fault counts), index and switches
            t.enc_count = hlib.hil_encoder_raw(st.theta_rad[i], st.enc_origin_rad[i], -1 if p.encoder_dir[i] < 0 else 1,
                                               st.enc_err_counts[i], p.encoder_cpr)
            t.enc_index_count = st.enc_index_count[i]
            t.enc_index_seq = st.enc_index_seq[i]
            t.din = st.din[i]
        self._frozen_key, self._frozen_in = key, arr
        return arr

    def hold_drives(self, nticks):
        """Tick the drives whose enable (or stop) sequence is running, nticks,
        on the inputs of the plant standing still (the physics does not run:
        before t = 0, or while serve's brakes hold, the plant is frozen).
        Returns how many were ticked."""
        ffi, lib = self.fw
        if getattr(self, "_drive_array", None) is None:
            self._drive_array = ffi.new("void *[6]", [ffi.cast("void *", d) for d in self.drives])
        return lib.sd_host_drives_hold_busy(self._drive_array, self.frozen_inputs(), 6, int(nticks))

    def enable_drives(self, drives=None, timeout_s=5.0):
        """Enable the drives (all six by default) and run their enable
        sequence (current-sensor calibration; alignment and brake release where
        the configuration asks for them) with the plant frozen, before t = 0.
        A drive that faults meanwhile stays faulted (the run reports it);
        RuntimeError if one refuses to enable or does not finish in
        timeout_s. Returns the simulated start-up time in s."""
        from .fw import FirmwareError, hold_until_ready
        ffi, lib = self.fw
        drives = list(self.drives if drives is None else drives)
        for d in drives:
            rc = lib.sd_drive_enable(d, True)
            if rc != lib.SD_OK:
                raise RuntimeError("drive enable failed (%d), faults 0x%x" % (rc, lib.sd_drive_faults(d)))
        if self.physics_in_preroll and self.state.t_s < -1e-9:
            t_en = self._enable_live(drives)
            self.preroll["enable_s"] = round(t_en, 3)
            if self.homes_in_preroll:
                self._home_live(drives)
            return t_en
        inputs = self.frozen_inputs()
        idx = [self.drives.index(d) for d in drives]
        try:
            return hold_until_ready(self.fw, drives, [inputs + i for i in idx], timeout_s, self.cfg.current_hz,
                                    faults_ok=True)
        except FirmwareError as e:
            raise RuntimeError(str(e)) from None

    def _enable_live(self, drives):
        """The enable sequence on the running plant (brakes, a pre-roll before
        t = 0): the kernel ticks the drives while the physics runs, until every
        drive is ready or faulted; RuntimeError if the pre-roll ends first."""
        ffi, lib = self.fw
        sig = ffi.new("sd_signals_t *")
        t0 = self.state.t_s
        step = 0.01
        while True:
            busy = []
            for d in drives:
                lib.sd_drive_signals(d, sig)
                if not (sig.ready or sig.faults):
                    busy.append(d)
            if not busy:
                return self.state.t_s - t0
            if self.state.t_s >= -step + 1e-9:
                legs = [self.drives.index(d) + 1 for d in busy]
                raise RuntimeError("drive(s) %s not ready at the end of the %.1f s pre-roll (enable sequence)"
                                   % (",".join(map(str, legs)), -t0))
            self.advance_plant(self.state.t_s + step)

    def _advance_watching(self, t_end, limits):
        """advance_plant to t_end and note the legs' extreme strokes (m) in limits."""
        self.advance_plant(t_end)
        st = self.state
        for i in range(6):
            x = st.leg_m[i] - L0
            limits[0] = min(limits[0], x)
            limits[1] = max(limits[1], x)

    def _home_live(self, drives):
        """Home every leg together on the running plant (CiA 402 homing, the
        drives' method 0x6098, 5: switch + index), slowly, retracting, as a
        real platform does: homing 1 finds the home index and learns its
        distance from the switch edge; the home offset 0x607C = edge + that
        distance puts position 0 at mid-stroke; homing 2 applies it (and
        checks the index comes back at the same count). Then all legs move
        together to mid-stroke in CSP (smoothstep, mean RETURN_SPEED_UM_S) and
        hold there until t = 0. The kernel stops the run with PlantError if
        the platform leaves its valid configurations; a leg that reaches its
        end stop (beyond the soft limit) is a RuntimeError. A drive that faults
        (homing error, cm_error) stops homing for all (the others halt and
        hold) and the run reports the fault. Fills self.preroll."""
        ffi, lib = self.fw
        sig = ffi.new("sd_signals_t *")
        step = 0.01
        t0 = self.state.t_s
        lim = [math.inf, -math.inf]
        pre = self.preroll

        def signals(d):
            lib.sd_drive_signals(d, sig)
            return sig

        def faulted():
            return [self.drives.index(d) + 1 for d in drives if signals(d).faults]

        def home_all(what):
            for d in drives:
                if lib.sd_drive_set_mode(d, lib.SD_MODE_HOMING) != lib.SD_OK or lib.sd_drive_home_start(d) != lib.SD_OK:
                    raise RuntimeError("leg %d: homing would not start (faults 0x%x)"
                                       % (self.drives.index(d) + 1, lib.sd_drive_faults(d)))
            while True:
                bad = faulted()
                if bad:
                    for d in drives:
                        lib.sd_drive_home_halt(d)
                    pre["homing_error"] = "%s: leg(s) %s faulted (cm_error %s)" % (
                        what, ",".join(map(str, bad)), [int(signals(self.drives[n - 1]).cm_error) for n in bad])
                    return None
                if all(signals(d).home_state == lib.SD_HOME_DONE for d in drives):
                    return [(int(signals(d).home_index_count), int(sig.home_dist_um)) for d in drives]
                if self.state.t_s >= -step + 1e-9:
                    raise RuntimeError("%s not finished at the end of the %.1f s pre-roll" % (what, -self._t_pre))
                self._advance_watching(self.state.t_s + step, lim)

        bad = faulted()
        if bad:                   # a drive faulted while enabling: no motion, the run reports it
            pre["homing_error"] = "not homed: leg(s) %s faulted in the enable sequence" % ",".join(map(str, bad))
            return
        first = home_all("homing 1")
        if first is not None:
            c = ffi.new("sd_drive_config_t *")
            for d, (_, dist) in zip(drives, first):
                lib.sd_drive_get_config(d, c)
                c.home_offset_um = SWITCH_EDGE_UM + dist
                if lib.sd_drive_configure(d, c) != lib.SD_OK:
                    raise RuntimeError("leg %d: home offset not accepted" % (self.drives.index(d) + 1))
            second = home_all("homing 2")
        pre["homing_s"] = round(self.state.t_s - t0, 3)
        if first is not None and second is not None:
            pre["home_count_repeat"] = [_count_diff(b, a) for (a, _), (b, _) in zip(first, second)]
            pre["home_offset_um"] = [SWITCH_EDGE_UM + dist for _, dist in first]
            t1 = self.state.t_s
            self._return_to_mid(drives, lim)
            pre["return_s"] = round(self.state.t_s - t1, 3)
        pre["ready_s"] = round(self.state.t_s + self._t_pre, 3)     # from power-up to the legs at mid-stroke
        pre["stroke_min_mm"] = round(lim[0] * 1e3, 2)
        pre["stroke_max_mm"] = round(lim[1] * 1e3, 2)
        lo, hi = stewart.LEG_MIN_M - L0, stewart.LEG_MAX_M - L0
        if lim[0] <= lo or lim[1] >= hi:
            raise RuntimeError("homing: a leg reached its end stop (strokes %.1f .. %.1f mm, stops at %.0f / %.0f mm)"
                               % (lim[0] * 1e3, lim[1] * 1e3, lo * 1e3, hi * 1e3))

    def _return_to_mid(self, drives, lim):
        """From the homes to mid-stroke, every leg in CSP along one smoothstep
        of the same duration (the top rises level with the deck)."""
        ffi, lib = self.fw
        sig = ffi.new("sd_signals_t *")
        start = []
        for d in drives:
            lib.sd_drive_set_mode(d, lib.SD_MODE_POSITION)
            lib.sd_drive_signals(d, sig)
            start.append(int(sig.pos_act_um))
        dur = max(max(abs(x) for x in start) / RETURN_SPEED_UM_S, 0.1)
        period = 1.0 / self.cfg.control_hz
        interp = int(round(period * 1e6))
        t0 = self.state.t_s
        n = int(math.ceil(dur / period))
        if t0 + (n + 1) * period > 1e-9:
            raise RuntimeError("the return to mid-stroke does not fit in the pre-roll")
        for k in range(1, n + 1):
            x = k * period / dur
            w, w_dot = _smoothstep(x), 6.0 * min(x, 1.0) * (1.0 - min(x, 1.0)) / dur
            for d, p0 in zip(drives, start):
                rc = lib.sd_drive_set_position_um(d, int(round(p0 * (1.0 - w))), int(round(-p0 * w_dot)), interp)
                if rc != lib.SD_OK and not lib.sd_drive_faults(d):
                    raise RuntimeError("leg %d: the return to mid-stroke was refused (%d)"
                                       % (self.drives.index(d) + 1, rc))
            self._advance_watching(t0 + k * period, lim)

    # -- kernel set-up ---------------------------------------------------------
    def _init_kernel(self):
        hffi, hlib = self.hil
        cfg0 = self.drive_configs[0]
        pc = self.plant = replace(self.cfg.plant.validate())    # events change this copy, not the config
        self.regime = pc.label()
        self.brake_source = resolve_brake_source(pc, self.fw[0])
        self.physics_in_preroll = bool(pc.brakes)    # brakes hold the platform before t = 0
        # the drives home in the pre-roll (a source that enables them by direct
        # call, sim.enable_drives; a CAN master homes over the bus itself)
        self.homes_in_preroll = (self.physics_in_preroll and needs_homing(pc)
                                 and getattr(self.setpoint_source, "homes_drives", False))
        self.preroll = {}            # what the pre-roll did (run summary): lengths in s, strokes
        self._pflags = plant_flags(hlib, pc, self.brake_source)
        self._scales = dict(i_fullscale_a=cfg0.i_fullscale_ma / 1000.0,
                            vbus_fullscale_v=cfg0.vbus_fullscale_mv / 1000.0, encoder_cpr=cfg0.encoder_cpr)
        self.truth = plantmod.draw_truth(pc, self.seed, cpr=cfg0.encoder_cpr, pole_pairs=self.cfg.motor.pole_pairs,
                                         motor=self.cfg.motor, accept_strokes=self._strokes_valid)
        self.params = kernel_params(hffi, self.cfg, truth=self.truth, plant_flags=self._pflags, **self._scales)
        self.state = hffi.new("hil_state_t *")
        self.state.rng = (0x5DEECE66D ^ (self.seed * 0x9E3779B97F4A7C15)) & 0xFFFFFFFFFFFFFFFF
        self.state.rng_plant = (0x706C616E74 ^ (self.seed * 0xD1B54A32D192ED03)) & 0xFFFFFFFFFFFFFFFF
        self.drive_ptrs = hffi.new("void *[6]", [hffi.cast("void *", self.fw[0].cast("uintptr_t", d))
                                                 for d in self.drives])
        self.t_s = 0.0
        self._deck_table = None
        self._deck_i0 = 0
        self._tab_cache = None
        self._events = sorted(self.cfg.events, key=lambda e: e.t_s)
        for e in self._events:
            self._check_event(e)

    def _strokes_valid(self, strokes_m):
        """Can the platform stand with its legs at these strokes (FK on the upright
        branch, joint cones)? Used to draw the power-up strokes."""
        hffi, hlib = self.hil
        p = kernel_params(hffi, self.cfg, **self._scales)
        st = hffi.new("hil_state_t *")
        k = self.cfg.screw.k_m_per_rad
        for i in range(6):
            st.theta_rad[i] = strokes_m[i] / k
        base = hffi.new("double[9]")
        return hlib.hil_init_state(p, st, base) == 0

    def start_kernel(self, t_start=0.0):
        """Put the plant in its power-up state at t_start (the top where the
        power-up strokes and the deck put it, encoders at 0, brakes closed)."""
        hffi, hlib = self.hil
        c = self.cfg
        st = self.state
        st.t0_s = t_start
        st.ticks = 0
        st.t_s = t_start
        k = c.screw.k_m_per_rad
        for i in range(6):
            st.theta_rad[i] = self.truth.powerup_stroke_m[i] / k
        i0 = int(math.floor(t_start * c.deck_hz + 1e-9))
        self._deck_block(i0)
        if abs(t_start * c.deck_hz - i0) < 1e-9:        # on the table's grid: its row, as the kernel sees it
            b0 = np.ascontiguousarray(self._deck_table[0], dtype=float)
        else:
            b0 = np.ascontiguousarray(self._deck_rows(np.array([t_start]))[0][0], dtype=float)
        rc = hlib.hil_init_state(self.params, st, hffi.cast("double *", hffi.from_buffer(b0)))
        if rc == -2:
            raise PlantError("kernel: the power-up pose is not valid: %s" % self._error_text(), code=st.error)
        if rc != 0:
            raise RuntimeError("kernel: initial forward kinematics failed")
        for i in range(6):
            hlib.hil_power_up(self.params, st, i)
        self._apply_events(t_start)

    # -- faults: timed (SimConfig.events) or now (inject_*) ------------------------
    def _check_event(self, e):
        if e.kind not in EVENT_KINDS:
            raise ValueError("unknown plant event %r (one of %s)" % (e.kind, ", ".join(EVENT_KINDS)))
        if e.kind != "supply" and e.leg not in range(1, 7):
            raise ValueError("plant event %s needs a leg 1..6, got %r" % (e.kind, e.leg))
        if not math.isfinite(e.t_s):
            raise ValueError("plant event time must be finite, got %r" % (e.t_s,))

    def inject(self, kind, leg=None, **args):
        """Apply a plant event now (see PlantEvent for the kinds)."""
        e = PlantEvent(self.state.t_s, kind, leg, args)
        self._check_event(e)
        self._apply(e)

    def inject_gate_fault(self, leg, on=True):
        self.inject("gate_fault", leg, on=on)

    def inject_stall(self, leg, on=True):
        self.inject("stall", leg, on=on)

    def inject_power_loss(self, leg):
        self.inject("power", leg, on=False)

    def inject_power_restore(self, leg):
        self.inject("power", leg, on=True)

    def inject_encoder_fault(self, leg, mode="frozen", prob=0.0, counts=0):
        self.inject("encoder", leg, mode=mode, prob=prob, counts=counts)

    def inject_encoder_jump(self, leg, counts):
        self.inject("encoder", leg, jump=counts)

    def inject_brake_failure(self, leg, on=True):
        self.inject("brake_fail", leg, on=on)

    def inject_supply(self, v=None, *, r_ohm=None, c_f=None):
        args = {k: x for k, x in (("v", v), ("r_ohm", r_ohm), ("c_f", c_f)) if x is not None}
        self.inject("supply", None, **args)

    def _apply(self, e):
        st, a = self.state, e.args
        i = (e.leg or 1) - 1
        if e.kind == "gate_fault":
            st.gate_fault[i] = 1 if a.get("on", True) else 0
        elif e.kind == "stall":
            st.stalled[i] = 1 if a.get("on", True) else 0
        elif e.kind == "brake_fail":
            st.brake_failed[i] = 1 if a.get("on", True) else 0
        elif e.kind == "encoder":
            if "jump" in a:
                st.enc_err_counts[i] += int(a["jump"])
            else:
                modes = {"ok": 0, "frozen": 1, "jumping": 2}
                if a.get("mode", "frozen") not in modes:
                    raise ValueError("encoder fault mode must be one of %s" % ", ".join(modes))
                st.enc_mode[i] = modes[a.get("mode", "frozen")]
                st.enc_jump_prob[i] = float(a.get("prob", 0.0))
                st.enc_jump_counts[i] = int(a.get("counts", 0))
        elif e.kind == "power":
            on = bool(a.get("on", False))
            if on and st.unpowered[i]:
                self._reboot_drive(i + 1)
                self.hil[1].hil_power_up(self.params, st, i)
                st.unpowered[i] = 0
            elif not on:
                st.unpowered[i] = 1
            for cb in self.power_listeners:
                cb(i + 1, on)
        elif e.kind == "supply":
            if "v" in a:
                st.supply_v = float(a["v"])
            if "r_ohm" in a or "c_f" in a:
                pc = self.plant
                pc.bus_r_ohm = float(a.get("r_ohm", pc.bus_r_ohm))
                pc.bus_c_f = float(a.get("c_f", pc.bus_c_f))
                self.params.bus_r_ohm, self.params.bus_c_f = pc.bus_r_ohm, pc.bus_c_f
                self.params.plant_flags = plant_flags(self.hil[1], pc, self.brake_source)
                if not st.vbus_v:
                    st.vbus_v = st.supply_v

    def _reboot_drive(self, leg):
        """Power back: the drive starts from reset (its memory cleared, config kept).
        A drive factory with a reboot(leg) -> bool (itself or its owner, e.g.
        FirmwareNodes: the CANopen node boots again) does it for its drives."""
        reboot = getattr(self._factory, "reboot", None) or getattr(getattr(self._factory, "__self__", None),
                                                                   "reboot", None)
        if reboot is not None and reboot(leg):
            return
        ffi, lib = self.fw
        if lib.sd_drive_init(self.drives[leg - 1], self.drive_configs[leg - 1]) != lib.SD_OK:
            raise RuntimeError("sd_drive_init failed for leg %d" % leg)

    def _apply_events(self, t_now):
        while self._events and self._events[0].t_s <= t_now + 1e-12:
            self._apply(self._events.pop(0))

    def _error_text(self):
        st = self.state
        code, leg, v = int(st.error), int(st.error_leg), float(st.error_value)
        txt = _ERR_TEXT.get(code, "error %d" % code)
        if code == 1:
            where = "base" if leg <= 6 else "top"
            txt = "leg %d's %s joint at %.1f deg (the joints' cone is %g deg)" % (
                leg if leg <= 6 else leg - 6, where, math.degrees(v), self.cfg.joint_limit_deg)
        elif code == 3:
            txt = "leg %d beyond its end stop by %.1f mm (more than %g mm)" % (leg, v * 1e3,
                                                                              self.cfg.stop_overtravel_m * 1e3)
        ffi, lib = self.fw
        legs = ["%.1f" % (st.leg_m[i] * 1e3) for i in range(6)]
        coasting = [str(i + 1) for i in range(6) if not st.pwm_on[i] and not st.brake_closed[i]]
        faults = [(i + 1, int(lib.sd_drive_faults(d))) for i, d in enumerate(self.drives)]
        from .fw import fault_names
        ftxt = ", ".join("leg %d: %s" % (n, "+".join(fault_names(f)) or hex(f)) for n, f in faults if f)
        return "%s; legs %s mm%s%s" % (txt, "/".join(legs),
                                       "; coasting (bridge off, brake open): legs " + ",".join(coasting)
                                       if coasting else "", "; drive faults: " + ftxt if ftxt else "")

    def _run_ticks(self, nticks, log, log_div, table, deck_dt, duty_in=None, enable_in=None, deck_t0=None):
        """Run nticks from the kernel's present time, applying the due events at
        their platform steps; returns the log rows written. table: deck rows every
        deck_dt from deck_t0 (default: the run's deck block)."""
        hffi, hlib = self.hil
        st, c = self.state, self.cfg
        dt = 1.0 / c.current_hz
        step = c.plat_div
        rows, done = 0, 0
        if self._tab_cache is None or self._tab_cache[0] is not table:     # (serve: one table, every chunk)
            self._tab_cache = (table, hffi.cast("double *", hffi.from_buffer(table)))
        tab = self._tab_cache[1]
        din = hffi.NULL if duty_in is None else duty_in
        ein = hffi.NULL if enable_in is None else enable_in
        t0 = self._deck_i0 * deck_dt if deck_t0 is None else deck_t0
        while done < nticks:
            n = nticks - done
            if self._events:
                ahead = (self._events[0].t_s - st.t_s) / dt
                if ahead < n - 1e-9:
                    n = max(0, int(math.ceil(ahead / step - 1e-9)) * step)
            if n > 0:
                r = hlib.hil_run(self.params, st, self.drive_ptrs, n, tab, len(table), deck_dt,
                                 t0, (log + rows) if log is not None else hffi.NULL,
                                 log_div if log is not None else 0, din, ein)
                if r == -2:
                    self._error_rows = rows + int(st.error_rows)
                    raise PlantError("platform left its valid configurations at t = %.3f s (plant %s): %s"
                                     % (st.t_s, self.regime, self._error_text()), code=int(st.error),
                                     leg=int(st.error_leg),
                                     value=float(st.error_value), t_s=float(st.t_s))
                if r < 0:
                    raise RuntimeError("kernel returned %d" % r)
                rows += r
                done += n
            self._apply_events(st.t_s)
        return rows

    def _ensure_deck(self, t_end):
        need = int(math.ceil(t_end * self.cfg.deck_hz)) + 1
        if self._deck_table is None or need >= self._deck_i0 + len(self._deck_table):
            self._deck_block(int(math.floor(self.state.t_s * self.cfg.deck_hz + 1e-9)))

    def advance_plant(self, t_end):
        """Run the plant (drives ticked, no log) from its present time to t_end:
        for a pre-roll before t = 0 (CanLoop.start), in steps of platform steps."""
        c = self.cfg
        span = 0.5 * self.DECK_BLOCK_S          # the deck table covers DECK_BLOCK_S from its start
        while True:
            t_to = min(t_end, self.state.t_s + span)
            n = int(round((t_to - self.state.t_s) * c.current_hz / c.plat_div)) * c.plat_div
            if n <= 0:
                return
            self._ensure_deck(t_to)
            self._run_ticks(n, None, 0, self._deck_table, 1.0 / c.deck_hz)

    def plant_truth(self):
        """The plant's values now (what commissioning has to identify), per leg:
        the drawn PlantTruth plus the present electrical offset and index count
        relative to each encoder's zero (they move with a power cycle)."""
        d = self.truth.to_json()
        st, p = self.state, self.params
        pp, cpr = self.cfg.motor.pole_pairs, self.truth.encoder_cpr
        d["elec_offset_counts_now"] = [plantmod.elec_offset_from_phase(p.elec_phase_rad[i], st.enc_origin_rad[i],
                                                                       p.encoder_dir[i], cpr, pp) for i in range(6)]
        d["index_count_mod_cpr"] = [plantmod.encoder_raw(p.index_angle_rad[i], st.enc_origin_rad[i],
                                                         p.encoder_dir[i], st.enc_err_counts[i], cpr) % cpr
                                    for i in range(6)]
        d["regime"] = self.regime
        d["brake_source"] = self.brake_source
        return d

    DECK_BLOCK_S = 20.0

    def _deck_block(self, i0):
        """Deck table rows i0 .. i0 + DECK_BLOCK_S * deck_hz + 3 of the 1 kHz grid."""
        n = int(round(self.DECK_BLOCK_S * self.cfg.deck_hz)) + 3
        rows, _ = self._deck_rows((i0 + np.arange(n)) / self.cfg.deck_hz)
        self._deck_table = np.ascontiguousarray(rows)
        self._deck_i0 = i0

    def true_deck_at(self, t):
        """True deck (heave_m, roll_rad, pitch_rad) at time t: from the run's 1 kHz
        table when t is on its grid, else evaluated in closed form."""
        x = t * self.cfg.deck_hz
        i = int(round(x))
        j = i - self._deck_i0
        if self._deck_table is not None and abs(x - i) < 1e-6 and 0 <= j < len(self._deck_table):
            row = self._deck_table[j]
            return float(row[0]), float(row[1]), float(row[2])
        d = self.scenario.deck_motion(np.array([t]))
        return float(d.heave_m[0]), float(d.roll_rad[0]), float(d.pitch_rad[0])

    def true_deck_block(self, ts):
        """True deck (heave_m, roll_rad, pitch_rad) arrays at the times ts."""
        ts = np.asarray(ts, float)
        x = ts * self.cfg.deck_hz
        i = np.rint(x).astype(np.int64)
        j = i - self._deck_i0
        tab = self._deck_table
        if tab is not None and np.all(np.abs(x - i) < 1e-6) and j.min() >= 0 and j.max() < len(tab):
            return tab[j, 0], tab[j, 1], tab[j, 2]
        d = self.scenario.deck_motion(ts)
        return d.heave_m, d.roll_rad, d.pitch_rad

    def deck_rows(self, t):
        """(N, 9) kernel deck rows (z, roll, pitch, their rates, their accelerations)
        at the times t, and the scenario's DeckMotion."""
        return self._deck_rows(t)

    def _deck_rows(self, t):
        d = self.scenario.deck_motion(t)
        return np.stack([d.heave_m, d.roll_rad, d.pitch_rad, d.heave_v, d.roll_v, d.pitch_v,
                         d.heave_a, d.roll_a, d.pitch_a], axis=1), d

    # -- run -------------------------------------------------------------------
    def run(self, duration_s, progress=None):
        if self._ran:
            raise RuntimeError("a Simulation runs once (its drives keep their state); make a new one")
        if not (duration_s > 0 and math.isfinite(duration_s)):
            raise ValueError("duration must be a positive number of seconds, got %r" % (duration_s,))
        self._ran = True
        hffi, hlib = self.hil
        c = self.cfg
        chunk_s = c.chunk_s or 1.0 / c.control_hz
        nchunk = int(round(chunk_s * c.current_hz))
        log_div = int(round(c.current_hz / c.log_hz))
        if nchunk % c.plat_div or nchunk % log_div:
            raise ValueError("chunk (%d ticks) must be a multiple of plat_div and log divider" % nchunk)
        nchunks = int(math.ceil(duration_s / chunk_s - 1e-9))
        duration_s = nchunks * chunk_s
        metric_start = c.metric_start_s if c.metric_start_s is not None else min(2.0, duration_s / 2)
        self.metric_start_s = metric_start          # for setpoint sources that measure (PaperSetpoints)

        # the plant powers up at t = 0, or before a pre-roll (CanLoop.start runs
        # the CANopen set-up there; with brakes the physics runs, the brakes hold)
        preroll = self._preroll_length()
        self._t_pre = preroll
        if preroll:
            self.preroll["preroll_s"] = round(preroll, 3)
        wall_pre = time.perf_counter()
        self.start_kernel(-preroll)
        self.setpoint_source.start(self)
        if self.state.t_s < -1e-9:
            self.advance_plant(0.0)
        if preroll:
            self.preroll["wall_s"] = round(time.perf_counter() - wall_pre, 3)

        rows_per_chunk = nchunk // log_div
        log = hffi.new("hil_log_row_t[]", rows_per_chunk)
        log_buf = np.frombuffer(hffi.buffer(log), dtype=np.float64).reshape(rows_per_chunk, 19)
        all_log = np.empty((nchunks * rows_per_chunk, 19))
        ffi, lib = self.fw
        sig = ffi.new("sd_signals_t *")
        t_ctl = np.empty(nchunks)
        gains = np.empty((nchunks, 3))
        deck_dt = 1.0 / c.deck_hz

        bar = None
        if progress is None:
            progress = sys.stderr.isatty()
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=round(duration_s, 3), unit="s", file=sys.stderr, leave=False,
                       desc="%s/%s" % (self.scenario.name, self.controller))
        wall0 = time.perf_counter()
        cpu0 = time.process_time()
        kernel_s = 0.0
        setpoint_s = 0.0
        q16 = 1.0 / 65536.0
        try:
            for k in range(nchunks):
                t0 = k * chunk_s
                self.t_s = t0
                ts = time.perf_counter()
                self.setpoint_source.step(self, t0)
                setpoint_s += time.perf_counter() - ts
                self._ensure_deck(t0 + chunk_s)
                tk = time.perf_counter()
                try:
                    n = self._run_ticks(nchunk, log, log_div, self._deck_table, deck_dt)
                except PlantError as e:
                    m = self._error_rows
                    all_log[k * rows_per_chunk:k * rows_per_chunk + m] = log_buf[:m]
                    e.result = self._result(all_log[:k * rows_per_chunk + m], t_ctl[:k], gains[:k],
                                            k * chunk_s, time.perf_counter() - wall0, metric_start)
                    raise
                kernel_s += time.perf_counter() - tk
                if n != rows_per_chunk:
                    raise RuntimeError("kernel returned %d" % n)
                all_log[k * rows_per_chunk:(k + 1) * rows_per_chunk] = log_buf
                lib.sd_drive_signals(self.drives[0], sig)
                t_ctl[k] = t0 + chunk_s
                gains[k] = (sig.kp_q16 * q16, sig.ki_q16 * q16, sig.kd_q16 * q16)
                self.t_s = t0 + chunk_s
                if self.on_chunk is not None:
                    self.on_chunk(self, self.t_s)
                if bar is not None and k % 20 == 19:
                    bar.update(round(20 * chunk_s, 6))
        finally:
            if bar is not None:
                bar.close()
        wall = time.perf_counter() - wall0
        self.cpu_s = time.process_time() - cpu0
        self.kernel_wall_s = kernel_s
        self.setpoint_wall_s = setpoint_s
        return self._result(all_log, t_ctl, gains, duration_s, wall, metric_start)

    def _preroll_length(self):
        """Simulated time before t = 0 (the plant runs there when it has brakes):
        the setpoint source's, or the homing bound (homing_preroll_s) of the
        slowest drive where the drives home in it."""
        if not self.physics_in_preroll:
            return 0.0
        p = float(getattr(self.setpoint_source, "preroll_s", 0.0) or 0.0)
        if self.homes_in_preroll:
            p = max(p, max(homing_preroll_s(c) for c in self.drive_configs))
        return p

    def _result(self, all_log, t_ctl, gains, duration_s, wall, metric_start):
        ffi, lib = self.fw
        t = all_log[:, 0]
        pose = all_log[:, 1:7]
        top = np.stack([(pose[:, 2] - HOME_HEIGHT_M) * 1e3, np.degrees(pose[:, 3]),
                        np.degrees(pose[:, 4])], axis=1)
        rows, d = self._deck_rows(t)
        # without compensation the legs stay at mid-stroke and the top moves rigidly with the deck
        rb = stewart.rotation(rows[:, 1], rows[:, 2], np.zeros_like(t))
        z_unc = rows[:, 0] + rb[:, 2, 2] * HOME_HEIGHT_M - HOME_HEIGHT_M
        uncomp = np.stack([z_unc * 1e3, np.degrees(rows[:, 1]), np.degrees(rows[:, 2])], axis=1)
        deck = np.stack([rows[:, 0] * 1e3, np.degrees(rows[:, 1]), np.degrees(rows[:, 2])], axis=1)
        faults = [int(lib.sd_drive_faults(dr)) for dr in self.drives]
        return RunResult(scenario=self.scenario.name, controller=self.controller, seed=self.seed,
                         duration_s=round(duration_s, 6), wall_s=wall, t=t, top=top, uncomp=uncomp,
                         legs_mm=all_log[:, 7:13] * 1e3, t_ctl=t_ctl, gains=gains, deck=deck,
                         wave=d.wave_elevation_m, metric_start_s=metric_start, faults=faults,
                         range_errors=getattr(self.setpoint_source, "range_errors", 0), regime=self.regime,
                         voltage_use_max=getattr(self.setpoint_source, "voltage_use_max", None),
                         preroll=dict(self.preroll))
