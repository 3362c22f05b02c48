"""Readable reference models of one electric cylinder and its power stage,
and the plant's non-idealities (PlantConfig, PlantTruth).

These are the models the compiled kernel (emulator/kernel/hil.c) implements
for speed; tests/py/test_emu_kernel.py and test_emu_plant_faults.py check the
two against each other.

Conventions (shared with the firmware, firmware/core/foc.c): amplitude-
invariant Clarke/Park, electrical angle theta_e = pole_pairs * theta + phase
with theta the motor angle (0 = mid-stroke), positive q current -> positive
torque -> positive motor angle -> leg extends. The ideal plant (regime
"ideal", the paper comparison) has phase 0 and the encoder's zero at
mid-stroke, so the drive's elec_offset_counts is 0; the non-ideal plant draws
per leg where the rotor's d axis lies, where the leg stood at power-up (the
incremental encoder's zero), the current sensors' offsets and gains, the
index position and the brake delays (docs/emulator.md, "Plant regimes").
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

TWO_PI = 2.0 * math.pi

# The plant regime used when nothing is chosen (run, compare's plain and
# predictive columns, serve, via-can): the adversarial one, seeded (the drives
# calibrate, align and home themselves, issue 11). "ideal" (--ideal-plant) is
# the paper comparison's; --setpoints paper runs on it unless a plant is named.
DEFAULT_PLANT = "nonideal"
PLANT_REGIMES = ("ideal", "nonideal")


@dataclass
class MotorParams:
    """PMSM of Table 1 (surface magnets, Ld = Lq = L)."""
    r_ohm: float = 1.82
    l_h: float = 8.75e-3
    pole_pairs: int = 5
    psi_wb: float = 0.1827
    j_kgm2: float = 1.56e-4
    b_nms: float = 0.0076
    # Not in the paper: a 750 W-class servo motor with this K_T (1.37 N m/A)
    # is rated about 2.4 N m (1.75 A); the holding brake holds 3x that.
    rated_torque_nm: float = 2.4

    @property
    def kt_nm_per_a(self):
        """K_T = 1.5 p psi_f (eq. 24)."""
        return 1.5 * self.pole_pairs * self.psi_wb


@dataclass
class ScrewParams:
    """Ball screw 10 mm lead behind a 1:1.5 reduction (eqs. 19-20)."""
    lead_m: float = 0.010
    ratio: float = 1.5

    @property
    def k_m_per_rad(self):
        return self.lead_m / (TWO_PI * self.ratio)

    def stroke_m(self, theta_rad):
        """eq. 19: l = theta * Bp / (2 pi i)."""
        return theta_rad * self.k_m_per_rad

    def force_n(self, torque_nm):
        """eq. 20: F = T * 2 pi i / Bp."""
        return torque_nm / self.k_m_per_rad

    def load_torque_nm(self, force_n):
        return force_n * self.k_m_per_rad


@dataclass
class FrictionParams:
    """Optional friction on the motor shaft, besides the motor's own B."""
    coulomb_nm: float = 0.0
    coulomb_vel_rad_s: float = 1.0     # tanh smoothing of the sign
    viscous_nms: float = 0.0

    def torque_nm(self, omega):
        t = self.viscous_nms * omega
        if self.coulomb_nm > 0.0:
            t = t + self.coulomb_nm * np.tanh(omega / self.coulomb_vel_rad_s)
        return t


# ---- sensing -------------------------------------------------------------

def adc_count(i_a, fullscale_a, offset_counts=0.0, noise_counts=0.0, gain_err=0.0):
    """12-bit ADC: count = 2048 + (1 + gain_err) i / i_fullscale * 2048 (+ offset + noise),
    rounded, clipped."""
    c = math.floor(2048.0 + (1.0 + gain_err) * i_a / fullscale_a * 2048.0 + offset_counts + noise_counts + 0.5)
    return int(min(max(c, 0), 4095))


def vbus_count(vbus_v, fullscale_v):
    return int(min(max(math.floor(vbus_v / fullscale_v * 4096.0 + 0.5), 0), 4095))


def encoder_count(theta_rad, cpr):
    """Incremental encoder: floor(theta / 2 pi * cpr), wrapping modulo 2^32 (0 = mid-stroke)."""
    return int(math.floor(theta_rad / TWO_PI * cpr)) & 0xFFFFFFFF


def encoder_raw(theta_rad, origin_rad, direction, err_counts, cpr):
    """Counter of an incremental encoder that read 0 at motor angle origin_rad:
    floor(dir (theta - origin) / 2 pi * cpr + err), modulo 2^32."""
    x = (theta_rad - origin_rad) / TWO_PI * cpr
    return int(math.floor((-x if direction < 0 else x) + err_counts)) & 0xFFFFFFFF


def phase_currents(id_a, iq_a, theta_e):
    """Inverse Park + inverse Clarke (amplitude-invariant): (ia, ib, ic)."""
    c, s = math.cos(theta_e), math.sin(theta_e)
    ialpha = id_a * c - iq_a * s
    ibeta = id_a * s + iq_a * c
    ia = ialpha
    ib = -0.5 * ialpha + math.sqrt(3.0) / 2.0 * ibeta
    return ia, ib, -ia - ib


# ---- power stage ---------------------------------------------------------

def inverter_dq(duty_q15, vbus_v, theta_e):
    """Average-model inverter: leg voltage = duty * vbus; the motor (star, floating
    neutral) sees each leg minus the common mode; then Clarke and Park."""
    v = [d * (vbus_v / 32768.0) for d in duty_q15]
    cm = (v[0] + v[1] + v[2]) / 3.0
    va, vb, vc = v[0] - cm, v[1] - cm, v[2] - cm
    valpha = (2.0 * va - vb - vc) / 3.0
    vbeta = (vb - vc) / math.sqrt(3.0)
    c, s = math.cos(theta_e), math.sin(theta_e)
    return valpha * c + vbeta * s, -valpha * s + vbeta * c


# ---- motor ---------------------------------------------------------------

def motor_electrical(m: MotorParams, vd, vq, omega, dt, id_a, iq_a):
    """eq. 21 over dt with speed and cross-coupling held: exact R-L response."""
    we = m.pole_pairs * omega
    ud = vd + we * m.l_h * iq_a
    uq = vq - we * m.l_h * id_a - we * m.psi_wb
    a = math.exp(-m.r_ohm * dt / m.l_h)
    return id_a * a + ud / m.r_ohm * (1.0 - a), iq_a * a + uq / m.r_ohm * (1.0 - a)


def torque_nm(m: MotorParams, iq_a, id_a=0.0):
    """eq. 22 with Ld = Lq: Te = 1.5 p psi_f iq (eq. 24)."""
    return m.kt_nm_per_a * iq_a


class PMSM:
    """One motor with its own shaft (eqs. 21-25), for the stand-alone tests:
    electrical step exact over dt, mechanical step semi-implicit Euler."""

    def __init__(self, m: MotorParams | None = None):
        self.m = m or MotorParams()
        self.id_a = 0.0
        self.iq_a = 0.0
        self.omega = 0.0
        self.theta = 0.0

    def step(self, vd, vq, load_nm, dt):
        self.id_a, self.iq_a = motor_electrical(self.m, vd, vq, self.omega, dt, self.id_a, self.iq_a)
        te = torque_nm(self.m, self.iq_a)
        self.omega += (te - load_nm - self.m.b_nms * self.omega) / self.m.j_kgm2 * dt
        self.theta += self.omega * dt
        return te

    def steady_state(self, vq, load_nm=0.0, vd=0.0):
        """Analytic steady state for constant (vd, vq) and load: the dq currents
        solve eq. 21 with d/dt = 0 (linear for a given speed), and the speed
        solves Kt iq(w) = B w + T_L (eq. 23), found by bisection.
        Returns (id, iq, omega)."""
        m = self.m

        def currents(w):
            we = m.pole_pairs * w
            a = np.array([[m.r_ohm, -we * m.l_h], [we * m.l_h, m.r_ohm]])
            return np.linalg.solve(a, [vd, vq - we * m.psi_wb])

        def residual(w):
            return m.kt_nm_per_a * currents(w)[1] - m.b_nms * w - load_nm

        lim = (abs(vq) + abs(vd)) / (m.pole_pairs * m.psi_wb) + abs(load_nm) / m.b_nms + 1.0
        lo, hi = -lim, lim
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if residual(mid) > 0:
                lo = mid
            else:
                hi = mid
        w = 0.5 * (lo + hi)
        id_a, iq_a = currents(w)
        return float(id_a), float(iq_a), w


# ---- noise generator shared with the kernel --------------------------------

_M64 = 0xFFFFFFFFFFFFFFFF


class SplitMix64:
    """splitmix64 + Box-Muller, bit-identical to the kernel's generator."""

    def __init__(self, state):
        self.state = state & _M64

    def next(self):
        self.state = (self.state + 0x9E3779B97F4A7C15) & _M64
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _M64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _M64
        return z ^ (z >> 31)

    def uniform(self):
        return ((self.next() >> 11) + 1.0) * (1.0 / 9007199254740992.0)

    def gauss(self):
        u1, u2 = self.uniform(), self.uniform()
        return math.sqrt(-2.0 * math.log(u1)) * math.cos(TWO_PI * u2)


# ---- the non-ideal plant: sensors, brake, DC bus (references of hil.c) ------

SD_DIN_HOME = 1
SD_DIN_BREAK = 2
ENC_OK, ENC_FROZEN, ENC_JUMPING = 0, 1, 2


class LegSensors:
    """Encoder counter with index capture and the home switch of one leg, as
    the drive samples them each tick (hil.c: hil_power_up, sense).

    The counter reads 0 where the leg stood at power-up (incremental); the index
    pulse comes once per motor turn at index_angle (mod 2 pi) and latches the
    counter's value at that angle; the home switch is active below home_edge_m
    of stroke, each edge drawn uniformly within +-home_jitter_m, never on the
    far side of where the leg stands (so it does not chatter)."""

    def __init__(self, *, cpr, k_m_per_rad, index_angle_rad=0.0, direction=1, home_edge_m=-0.090,
                 home_jitter_m=0.05e-3):
        self.cpr = cpr
        self.k = k_m_per_rad
        self.index_angle = index_angle_rad
        self.dir = -1 if direction < 0 else 1
        self.home_edge_m = home_edge_m
        self.home_jitter_m = home_jitter_m
        self.mode = ENC_OK
        self.jump_prob = 0.0
        self.jump_counts = 0
        self.origin = 0.0
        self.err = 0.0
        self.count = 0
        self.index_count = 0
        self.index_seq = 0
        self.lo = self.hi = 0.0
        self.home_on = False
        self.home_edge = 0.0
        self.gate_fault = False
        self.din = 0

    def _draw_edge(self, rng: "SplitMix64"):
        return (self.home_edge_m + self.home_jitter_m * (2.0 * rng.uniform() - 1.0)) / self.k

    def power_up(self, theta, rng: "SplitMix64"):
        self.origin = theta
        self.err = 0.0
        self.count = self.index_count = self.index_seq = 0
        self.lo = self.index_angle + TWO_PI * math.floor((theta - self.index_angle) / TWO_PI)
        self.hi = self.lo + TWO_PI
        e = self._draw_edge(rng)
        self.home_on = theta < e
        self.home_edge = e
        if self.home_on:
            e = self._draw_edge(rng)
            self.home_edge = max(e, theta)
        self.din = SD_DIN_HOME if self.home_on else 0

    def _raw(self, theta):
        return encoder_raw(theta, self.origin, self.dir, self.err, self.cpr)

    def sample(self, theta, rng: "SplitMix64"):
        if self.mode != ENC_FROZEN:
            if self.mode == ENC_JUMPING and rng.uniform() <= self.jump_prob:
                self.err += math.floor((2.0 * rng.uniform() - 1.0) * self.jump_counts + 0.5)
            self.count = self._raw(theta)
            if theta >= self.hi:
                self.index_count = self._raw(self.hi)
                self.index_seq = (self.index_seq + 1) & 0xFFFF
                self.lo, self.hi = self.hi, self.hi + TWO_PI
            elif theta < self.lo:
                self.index_count = self._raw(self.lo)
                self.index_seq = (self.index_seq + 1) & 0xFFFF
                self.hi, self.lo = self.lo, self.lo - TWO_PI
        if not self.home_on:
            if theta < self.home_edge:
                e = self._draw_edge(rng)
                self.home_on = True
                self.home_edge = max(e, theta)
        elif theta > self.home_edge:
            e = self._draw_edge(rng)
            self.home_on = False
            self.home_edge = min(e, theta)
        self.din = (SD_DIN_HOME if self.home_on else 0) | (SD_DIN_BREAK if self.gate_fault else 0)


class Brake:
    """Holding brake state machine (hil.c: brake_tick): it follows its coil once
    the coil has kept its new state for the whole release (coil on) or engage
    (coil off) delay; a failed brake never opens. The holding torque acts in
    the platform step (stewart.PlatformDynamics)."""

    def __init__(self, release_s=0.040, engage_s=0.020, hold_nm=7.2):
        self.release_s = release_s
        self.engage_s = engage_s
        self.hold_nm = hold_nm
        self.closed = True
        self.timer = 0.0
        self.coil = False
        self.failed = False

    def tick(self, coil, dt):
        """Returns True when the brake changed state (it starts holding or slipping anew)."""
        self.coil = bool(coil)
        closed = True if self.failed else not coil
        if closed == self.closed:
            self.timer = 0.0
            return False
        self.timer += dt
        if self.timer + 0.5 * dt >= (self.engage_s if closed else self.release_s):
            self.closed = closed
            self.timer = 0.0
            return True
        return False


def bus_step(vbus_v, supply_v, power_w, dt, *, c_f, r_ohm, rectifier=True):
    """DC link over dt (hil.c: hil_bus_step): capacitor c_f fed through r_ohm from
    supply_v, the inverters drawing power_w. Exact RC response while the supply
    conducts; with a rectifier (diode front end) the supply cannot take current
    back, so regenerated power (power_w < 0) charges the capacitor. c_f or r_ohm
    0: a stiff bus at supply_v."""
    if not (c_f > 0.0 and r_ohm > 0.0):
        return supply_v
    i_load = power_w / max(vbus_v, 1.0)
    if rectifier and vbus_v >= supply_v:
        out = vbus_v - i_load * dt / c_f
    else:
        vth = supply_v - r_ohm * i_load
        out = vth + (vbus_v - vth) * math.exp(-dt / (r_ohm * c_f))
    return max(out, 0.0)


# ---- which non-idealities, and their values per leg ----------------------------

@dataclass
class PlantConfig:
    """What of a real plant the emulator models. Values not given are drawn per
    leg from the run's seed (or `seed`); every non-ideality has its switch.
    PlantConfig.preset("ideal") is the paper comparison's plant, "nonideal"
    the adversarial one (docs/emulator.md, "Plant regimes")."""
    regime: str = "nonideal"
    seed: int | None = None                 # None: the run's seed
    # rotor d axis at a random encoder count, uniform over one electrical turn
    elec_offset: bool = True
    elec_offset_counts: tuple | None = None         # per leg, counts from the power-up zero
    # current sensors: offset per phase (+-60 counts) and gain error (+-2 %)
    current_sensor: bool = True
    adc_offset_max_counts: float = 60.0
    adc_gain_max: float = 0.02
    adc_offsets: tuple | None = None                # 12: ia, ib per leg, counts
    adc_gain_errs: tuple | None = None              # 12, fractions
    # the leg anywhere in its travel at power-up (the incremental encoder's zero)
    powerup_stroke: bool = True
    powerup_range_mm: tuple = (-99.0, 99.0)
    powerup_strokes_mm: tuple | None = None         # per leg
    # index pulse once per motor turn at a per-leg angle (always present)
    index_angles_rad: tuple | None = None           # None: drawn (ideal: 0, at mid-stroke)
    encoder_dir: tuple = (1, 1, 1, 1, 1, 1)         # -1: miswired (counts fall as the leg extends)
    encoder_cpr: int | None = None                  # the encoder's real resolution (None: the drive's)
    # home (reference) switch: active below home_edge_mm, edges within +-jitter
    home_edge_mm: float = -90.0
    home_jitter_mm: float = 0.05
    # holding brakes, commanded by the drive (False: always open, the legacy plant)
    brakes: bool = True
    brake_source: str = "auto"                      # "drive": brake_release; "pwm": follows pwm_enable; "auto"
    brake_release_ms: float = 40.0
    brake_release_jitter: float = 0.10              # +-10 % per leg
    brake_engage_ms: float = 20.0
    brake_hold_x_rated: float = 3.0                 # holding torque in rated motor torques
    # DC bus: 0 = stiff; else capacitance and supply impedance (regeneration, dips)
    bus_c_f: float = 0.0
    bus_r_ohm: float = 0.0
    bus_rectifier: bool = True

    BRAKE_SOURCES = ("auto", "drive", "pwm")

    @classmethod
    def preset(cls, name, **overrides):
        if name == "ideal":
            base = cls(regime="ideal", elec_offset=False, current_sensor=False, powerup_stroke=False,
                       brakes=False, index_angles_rad=(0.0,) * 6)
        elif name == "nonideal":
            base = cls(regime="nonideal")
        else:
            raise ValueError("plant regime must be one of %s, got %r" % (", ".join(PLANT_REGIMES), name))
        return replace(base, **overrides)

    def validate(self):
        if self.brake_source not in self.BRAKE_SOURCES:
            raise ValueError("brake_source must be one of %s, got %r" % (self.BRAKE_SOURCES, self.brake_source))
        lo, hi = self.powerup_range_mm
        if not -100.0 < lo <= hi < 100.0:
            raise ValueError("powerup_range_mm must lie inside the stroke (-100, 100) mm, got %r"
                             % (self.powerup_range_mm,))
        for name, n in (("elec_offset_counts", 6), ("adc_offsets", 12), ("adc_gain_errs", 12),
                        ("powerup_strokes_mm", 6), ("index_angles_rad", 6), ("encoder_dir", 6)):
            v = getattr(self, name)
            if v is not None and (len(v) != n or not all(math.isfinite(float(x)) for x in v)):
                raise ValueError("%s needs %d finite values, got %r" % (name, n, v))
        if self.powerup_strokes_mm is not None and not all(-100.0 < x < 100.0 for x in self.powerup_strokes_mm):
            raise ValueError("powerup_strokes_mm must lie inside the stroke (-100, 100) mm")
        if self.bus_c_f < 0 or self.bus_r_ohm < 0:
            raise ValueError("bus_c_f and bus_r_ohm must be >= 0")
        if min(self.brake_release_ms, self.brake_engage_ms, self.brake_hold_x_rated) < 0:
            raise ValueError("brake delays and holding torque must be >= 0")
        return self

    def label(self):
        """The regime's name, plus what differs from its preset (so a result says
        exactly which plant produced it)."""
        try:
            ref = PlantConfig.preset(self.regime)
        except ValueError:
            return self.regime
        diff = [f.name for f in fields(self) if f.name not in ("regime", "seed")
                and getattr(self, f.name) != getattr(ref, f.name)]
        return self.regime if not diff else "%s (modified: %s)" % (self.regime, ", ".join(diff))


@dataclass
class PlantTruth:
    """The plant's per-leg values for one run (what commissioning has to find)."""
    elec_offset_counts: np.ndarray          # (6,) counts from the power-up zero at which theta_e = 0
    adc_offset_counts: np.ndarray           # (12,)
    adc_gain_err: np.ndarray                # (12,)
    powerup_stroke_m: np.ndarray            # (6,)
    index_angle_rad: np.ndarray             # (6,) motor angle of the index pulse, mod 2 pi
    encoder_dir: np.ndarray                 # (6,)
    encoder_cpr: int
    brake_release_s: np.ndarray             # (6,)
    brake_engage_s: np.ndarray              # (6,)
    brake_hold_nm: np.ndarray               # (6,)
    home_edge_m: float
    home_jitter_m: float
    extra: dict = field(default_factory=dict)

    def to_json(self):
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
        return out


_PLANT_STREAM = 0x706C616E74      # "plant"


def draw_truth(cfg: PlantConfig, seed, *, cpr, pole_pairs, motor: MotorParams | None = None,
               accept_strokes=None, max_tries=200) -> PlantTruth:
    """Per-leg values of cfg's non-idealities: given ones as given, the others
    drawn from seed (each quantity from its own stream, so switching one off
    leaves the others' values unchanged). accept_strokes(strokes_m) -> bool
    rejects power-up strokes the platform cannot stand in (joint cones)."""
    cfg.validate()
    motor = motor or MotorParams()
    seed = int(cfg.seed if cfg.seed is not None else seed)

    def rng(k):
        return np.random.default_rng([seed & 0xFFFFFFFF, _PLANT_STREAM, k])

    def value(given, on, stream, lo, hi, n):
        """given as given, else drawn uniformly in [lo, hi) if switched on, else zero"""
        if given is not None:
            return np.asarray(given, float)
        return rng(stream).uniform(lo, hi, n) if on else np.zeros(n)

    cpr_plant = int(cfg.encoder_cpr or cpr)
    elec = value(cfg.elec_offset_counts, cfg.elec_offset, 1, 0.0, cpr_plant / pole_pairs, 6)
    m = cfg.adc_offset_max_counts
    off = value(cfg.adc_offsets, cfg.current_sensor, 2, -m, m, 12)
    gain = value(cfg.adc_gain_errs, cfg.current_sensor, 3, -cfg.adc_gain_max, cfg.adc_gain_max, 12)
    if cfg.powerup_strokes_mm is not None:
        strokes = np.asarray(cfg.powerup_strokes_mm, float) * 1e-3
    elif cfg.powerup_stroke:
        g = rng(4)
        lo, hi = cfg.powerup_range_mm
        for _ in range(max_tries):
            strokes = g.uniform(lo, hi, 6) * 1e-3
            if accept_strokes is None or accept_strokes(strokes):
                break
        else:
            raise RuntimeError("no power-up strokes the platform can stand in after %d draws" % max_tries)
    else:
        strokes = np.zeros(6)
    if cfg.index_angles_rad is not None:
        index = np.mod(np.asarray(cfg.index_angles_rad, float), TWO_PI)
    else:
        index = rng(5).uniform(0.0, TWO_PI, 6)
    rel = np.full(6, cfg.brake_release_ms * 1e-3)
    if cfg.brake_release_jitter:
        rel = rel * (1.0 + rng(6).uniform(-cfg.brake_release_jitter, cfg.brake_release_jitter, 6))
    return PlantTruth(
        elec_offset_counts=elec, adc_offset_counts=off, adc_gain_err=gain, powerup_stroke_m=strokes,
        index_angle_rad=index, encoder_dir=np.where(np.asarray(cfg.encoder_dir) < 0, -1, 1),
        encoder_cpr=cpr_plant, brake_release_s=rel, brake_engage_s=np.full(6, cfg.brake_engage_ms * 1e-3),
        brake_hold_nm=np.full(6, cfg.brake_hold_x_rated * motor.rated_torque_nm),
        home_edge_m=cfg.home_edge_mm * 1e-3, home_jitter_m=cfg.home_jitter_mm * 1e-3)


def elec_phase_rad(elec_offset_counts, origin_rad, direction, cpr, pole_pairs):
    """Rotor phase (theta_e = p theta + phase) that puts theta_e = 0 at the count
    elec_offset_counts of an encoder that read 0 at origin_rad."""
    theta0 = origin_rad + (-1.0 if direction < 0 else 1.0) * TWO_PI * elec_offset_counts / cpr
    return math.remainder(-pole_pairs * theta0, TWO_PI)


def elec_offset_from_phase(phase_rad, origin_rad, direction, cpr, pole_pairs):
    """Inverse of elec_phase_rad: the count in [0, cpr / p) at which theta_e = 0."""
    d = -1.0 if direction < 0 else 1.0
    c = d * cpr / (TWO_PI * pole_pairs) * (-phase_rad - pole_pairs * origin_rad)
    return c % (cpr / pole_pairs)
