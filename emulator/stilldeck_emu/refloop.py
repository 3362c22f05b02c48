"""Pure-Python reference of the kernel's hil_run loop (readable, slow: for tests).

It steps exactly what emulator/kernel/hil.c steps, in the same order, from the
reference models in plant.py and stewart.PlatformDynamics:

  per tick and leg: phase currents -> ADC counts, motor angle -> encoder count,
  drive tick (a callable) -> duties, inverter -> (vd, vq), dq step, torque;
  every plat_div ticks: the coupled platform step with the mean torque less
  viscous and Coulomb friction; motor angles and speeds from the legs.
"""
from __future__ import annotations


import numpy as np

from . import plant, stewart
from .plant import MotorParams, ScrewParams, FrictionParams
from .stewart import BaseState, PlatformDynamics, PlatformParams


class ReferenceHIL:
    def __init__(self, *, dt_s=5e-5, plat_div=1, motor=None, screw=None, friction=None,
                 platform=None, vbus_v=310.0, i_fullscale_a=10.0, vbus_fullscale_v=400.0,
                 encoder_cpr=4096, adc_offset_counts=None, adc_noise_counts=0.0, rng_state=0):
        self.dt = dt_s
        self.plat_div = plat_div
        self.m = motor or MotorParams()
        self.screw = screw or ScrewParams()
        self.fr = friction or FrictionParams()
        self.vbus_v = vbus_v
        self.i_fs = i_fullscale_a
        self.vbus_fs = vbus_fullscale_v
        self.cpr = encoder_cpr
        self.offsets = np.zeros(12) if adc_offset_counts is None else np.asarray(adc_offset_counts, float)
        self.noise = adc_noise_counts
        self.rng = plant.SplitMix64(rng_state)
        self.dyn = PlatformDynamics(platform or PlatformParams(), lead_m=self.screw.lead_m,
                                    ratio=self.screw.ratio, j_motor=self.m.j_kgm2)
        self.k = self.screw.k_m_per_rad
        self.id = np.zeros(6)
        self.iq = np.zeros(6)
        self.theta = np.zeros(6)
        self.omega = np.zeros(6)
        self.te_acc = np.zeros(6)
        self.acc_n = 0
        self.ticks = 0
        self.legs = np.full(6, stewart.LEG_NEUTRAL_M)
        self.leg_v = np.zeros(6)

    STOP_K = 2.0e6      # N/m, end-stop stiffness (as the kernel's default)
    STOP_C = 2.0e4      # N s/m

    def end_stop_n(self, l, ld):
        over = np.where(l > stewart.LEG_MAX_M, l - stewart.LEG_MAX_M,
                        np.where(l < stewart.LEG_MIN_M, l - stewart.LEG_MIN_M, 0.0))
        return np.where(over != 0.0, self.STOP_K * over + self.STOP_C * ld, 0.0)

    def init_state(self, base_row):
        base = BaseState.from_row(base_row)
        lengths = stewart.LEG_NEUTRAL_M + self.k * self.theta
        self.dyn.set_from_legs(lengths, base)
        l, ld, _, _, _ = self.dyn.legs(base)
        self.legs = l
        self.leg_v = ld
        self.omega = ld / self.k

    def run(self, nticks, base_rows, tick_fn=None, duty_in=None, enable_in=None):
        """tick_fn(leg, adc_ia, adc_ib, adc_vbus, enc) -> (duty[3], enable)."""
        log = []
        vbus_count = plant.vbus_count(self.vbus_v, self.vbus_fs)
        for n in range(nticks):
            for i in range(6):
                the = self.m.pole_pairs * self.theta[i]
                ia, ib, _ = plant.phase_currents(self.id[i], self.iq[i], the)
                na = nb = 0.0
                if self.noise > 0:
                    na = self.noise * self.rng.gauss()
                    nb = self.noise * self.rng.gauss()
                ca = plant.adc_count(ia, self.i_fs, self.offsets[2 * i], na)
                cb = plant.adc_count(ib, self.i_fs, self.offsets[2 * i + 1], nb)
                enc = plant.encoder_count(self.theta[i], self.cpr)
                if duty_in is not None:
                    duty, en = duty_in[i], (1 if enable_in is None else enable_in[i])
                elif tick_fn is not None:
                    duty, en = tick_fn(i, ca, cb, vbus_count, enc)
                else:
                    duty, en = (0, 0, 0), 0
                if en:
                    vd, vq = plant.inverter_dq(duty, self.vbus_v, the)
                    self.id[i], self.iq[i] = plant.motor_electrical(self.m, vd, vq, self.omega[i], self.dt,
                                                                    self.id[i], self.iq[i])
                else:
                    self.id[i] = self.iq[i] = 0.0
                self.te_acc[i] += plant.torque_nm(self.m, self.iq[i])
                self.theta[i] += self.omega[i] * self.dt
            self.acc_n += 1
            self.ticks += 1
            if self.acc_n == self.plat_div:
                j = n // self.plat_div
                w = self.omega
                fr = self.m.b_nms * w + self.fr.torque_nm(w)
                tau = self.te_acc / self.acc_n - fr - self.k * self.end_stop_n(self.legs, self.leg_v)
                self.te_acc[:] = 0.0
                l, ld = self.dyn.step(BaseState.from_row(base_rows[j]), tau, self.dt * self.plat_div,
                                      base_end=BaseState.from_row(base_rows[j + 1]))
                self.legs = l
                self.leg_v = ld
                self.theta = (l - stewart.LEG_NEUTRAL_M) / self.k
                self.omega = ld / self.k
                self.acc_n = 0
            log.append((self.ticks * self.dt, *self.dyn.pose, *self.legs, *self.iq))
        return np.array(log)
