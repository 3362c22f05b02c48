"""Simple float64 model of one electric cylinder: surface PMSM in the rotor dq
frame (paper eqs. 21-25), ideal three-phase inverter, screw (eq. 19), and the
sensing the drive sees (12-bit phase-current ADC, DC-bus ADC, quadrature
encoder). Parameters default to Table 1.

Inverter: duties computed at tick k are applied during tick k+1 (one period of
transport delay, as on the target where new compare values load at the next
PWM period). With the power stage off the phase currents are taken to decay
immediately (diode freewheeling into the bus is much faster than the loops).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

TWO_PI = 2.0 * math.pi


@dataclass
class MotorParams:
    r_ohm: float = 1.82
    l_h: float = 8.75e-3
    psi_wb: float = 0.1827
    j_kgm2: float = 1.56e-4
    b_nms: float = 0.0076
    pole_pairs: int = 5
    lead_m: float = 0.010
    ratio: float = 1.5
    load_mass_kg: float = 0.0        # moving mass on the leg, reflected through the screw
    load_force_n: float = 0.0        # constant axial force opposing extension (e.g. gravity share)
    vbus_v: float = 310.0
    encoder_cpr: int = 16384
    i_fullscale_a: float = 20.0      # +2048 ADC counts
    vbus_fullscale_v: float = 450.0  # 4096 ADC counts

    @property
    def m_per_rad(self) -> float:    # eq. 19: stroke per motor radian
        return self.lead_m / (TWO_PI * self.ratio)

    @property
    def j_total(self) -> float:
        return self.j_kgm2 + self.load_mass_kg * self.m_per_rad ** 2

    @property
    def kt(self) -> float:           # eq. 24: Te = 1.5 p psi iq
        return 1.5 * self.pole_pairs * self.psi_wb


@dataclass
class Motor:
    p: MotorParams = field(default_factory=MotorParams)
    substeps: int = 2
    id_a: float = 0.0
    iq_a: float = 0.0
    omega: float = 0.0               # mechanical, rad/s
    theta: float = 0.0               # mechanical, rad, 0 = mid-stroke
    _duty: tuple = (0.5, 0.5, 0.5)
    _enable: bool = False

    # --- sensing -----------------------------------------------------------
    def phase_currents(self) -> tuple[float, float]:
        th = self.p.pole_pairs * self.theta
        c, s = math.cos(th), math.sin(th)
        ialpha = self.id_a * c - self.iq_a * s
        ibeta = self.id_a * s + self.iq_a * c
        ia = ialpha
        ib = -0.5 * ialpha + (math.sqrt(3) / 2) * ibeta
        return ia, ib

    def sense(self) -> tuple[int, int, int, int]:
        """(adc_ia, adc_ib, adc_vbus, enc_count) as the drive reads them."""
        ia, ib = self.phase_currents()
        k = 2048.0 / self.p.i_fullscale_a
        adc_ia = min(4095, max(0, int(round(2048 + ia * k))))
        adc_ib = min(4095, max(0, int(round(2048 + ib * k))))
        adc_v = min(4095, max(0, int(round(self.p.vbus_v / self.p.vbus_fullscale_v * 4096))))
        enc = math.floor(self.theta * self.p.encoder_cpr / TWO_PI) & 0xFFFFFFFF
        return adc_ia, adc_ib, adc_v, enc

    @property
    def stroke_m(self) -> float:
        return self.theta * self.p.m_per_rad

    # --- dynamics ----------------------------------------------------------
    def apply(self, duty_q15, enable) -> None:
        """Latch the duties for the next period (Q15 ints or 0..1 floats)."""
        d = tuple(x / 32768.0 if isinstance(x, int) else float(x) for x in duty_q15)
        self._duty, self._enable = d, bool(enable)

    def step(self, dt: float) -> None:
        p = self.p
        h = dt / self.substeps
        da, db, dc = self._duty
        va, vb, vc = da * p.vbus_v, db * p.vbus_v, dc * p.vbus_v
        valpha = (2 * va - vb - vc) / 3.0
        vbeta = (vb - vc) / math.sqrt(3)
        jt = p.j_total
        tload = p.load_force_n * p.m_per_rad
        for _ in range(self.substeps):
            the = p.pole_pairs * self.theta
            we = p.pole_pairs * self.omega
            if self._enable:
                c, s = math.cos(the), math.sin(the)
                vd = valpha * c + vbeta * s
                vq = -valpha * s + vbeta * c
                did = (vd - p.r_ohm * self.id_a + we * p.l_h * self.iq_a) / p.l_h
                diq = (vq - p.r_ohm * self.iq_a - we * p.l_h * self.id_a - we * p.psi_wb) / p.l_h
                self.id_a += did * h
                self.iq_a += diq * h
            else:
                self.id_a = self.iq_a = 0.0
            te = p.kt * self.iq_a
            self.omega += (te - p.b_nms * self.omega - tload) / jt * h
            self.theta += self.omega * h
