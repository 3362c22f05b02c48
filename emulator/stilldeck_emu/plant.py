"""Readable reference models of one electric cylinder and its power stage.

These are the models the compiled kernel (emulator/kernel/hil.c) implements
for speed; tests/py/test_emu_kernel.py checks the two against each other.

Conventions (shared with the firmware, firmware/core/foc.c): amplitude-
invariant Clarke/Park, electrical angle theta_e = pole_pairs * theta_mech
(encoder count 0 = mid-stroke = electrical angle 0, so the drive's
elec_offset_counts is 0), positive q current -> positive torque -> positive
motor angle -> leg extends.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * math.pi


@dataclass
class MotorParams:
    """PMSM of Table 1 (surface magnets, Ld = Lq = L)."""
    r_ohm: float = 1.82
    l_h: float = 8.75e-3
    pole_pairs: int = 5
    psi_wb: float = 0.1827
    j_kgm2: float = 1.56e-4
    b_nms: float = 0.0076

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

def adc_count(i_a, fullscale_a, offset_counts=0.0, noise_counts=0.0):
    """12-bit ADC: count = 2048 + i / i_fullscale * 2048 (+ offset + noise), rounded, clipped."""
    c = math.floor(2048.0 + i_a / fullscale_a * 2048.0 + offset_counts + noise_counts + 0.5)
    return int(min(max(c, 0), 4095))


def vbus_count(vbus_v, fullscale_v):
    return int(min(max(math.floor(vbus_v / fullscale_v * 4096.0 + 0.5), 0), 4095))


def encoder_count(theta_rad, cpr):
    """Incremental encoder: floor(theta / 2 pi * cpr), wrapping modulo 2^32 (0 = mid-stroke)."""
    return int(math.floor(theta_rad / TWO_PI * cpr)) & 0xFFFFFFFF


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
