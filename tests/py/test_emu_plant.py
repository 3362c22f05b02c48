"""Reference models of the electric cylinder: PMSM, screw, sensing, inverter (emulator)."""
import math

import numpy as np
import pytest

from stilldeck_emu import plant
from stilldeck_emu.plant import MotorParams, PMSM, ScrewParams

pytestmark = pytest.mark.timeout(60)


def test_pmsm_steady_state_against_analytic_torque_and_speed():
    """id = 0 by decoupling (vd = -we L iq): steady state of eqs. 21-25 in closed form:
    vq = R iq + p w psi, Kt iq = B w + T_L."""
    m = MotorParams()
    vq, load = 40.0, 0.2
    kt, ke = m.kt_nm_per_a, m.pole_pairs * m.psi_wb
    w_an = (kt * vq / m.r_ohm - load) / (m.b_nms + kt * ke / m.r_ohm)
    iq_an = (vq - ke * w_an) / m.r_ohm
    mot = PMSM(m)
    dt = 5e-5
    for _ in range(int(2.0 / dt)):
        te = mot.step(-m.pole_pairs * mot.omega * m.l_h * mot.iq_a, vq, load, dt)
    assert mot.omega == pytest.approx(w_an, rel=1e-3)
    assert mot.iq_a == pytest.approx(iq_an, rel=1e-3)
    assert te == pytest.approx(kt * iq_an, rel=1e-3)
    assert abs(mot.id_a) < 1e-6
    # the generic steady-state solver (vd = 0) agrees with a long simulation too
    mot2 = PMSM(m)
    for _ in range(int(2.0 / dt)):
        mot2.step(0.0, vq, 0.0, dt)
    id_ss, iq_ss, w_ss = mot2.steady_state(vq)
    assert mot2.omega == pytest.approx(w_ss, rel=1e-3)
    assert mot2.id_a == pytest.approx(id_ss, rel=1e-2, abs=1e-4)


def test_locked_rotor_current():
    m = MotorParams()
    ia, iq = 0.0, 0.0
    for _ in range(2000):
        ia, iq = plant.motor_electrical(m, 0.0, 9.1, 0.0, 5e-5, ia, iq)
    assert iq == pytest.approx(9.1 / m.r_ohm, rel=1e-6)
    assert plant.torque_nm(m, iq) == pytest.approx(1.5 * 5 * 0.1827 * 5.0, rel=1e-6)


def test_screw_and_reduction_ratios():
    s = ScrewParams()
    assert s.stroke_m(2 * math.pi) == pytest.approx(0.010 / 1.5)           # 6.667 mm per motor turn
    assert s.force_n(1.0) == pytest.approx(2 * math.pi * 1.5 / 0.010)      # 942.5 N per N m
    assert s.load_torque_nm(s.force_n(0.37)) == pytest.approx(0.37)


def test_adc_and_encoder_models():
    assert plant.adc_count(0.0, 20.0) == 2048
    assert plant.adc_count(10.0, 20.0) == 3072
    assert plant.adc_count(-10.0, 20.0) == 1024
    assert plant.adc_count(25.0, 20.0) == 4095 and plant.adc_count(-25.0, 20.0) == 0
    assert plant.adc_count(0.0, 20.0, offset_counts=7.4) == 2055
    assert plant.encoder_count(0.0, 16384) == 0
    assert plant.encoder_count(2 * math.pi, 16384) == 16384
    assert plant.encoder_count(-2 * math.pi / 16384 * 3.5, 16384) == 2 ** 32 - 4   # wraps
    assert plant.vbus_count(310.0, 450.0) == round(310 / 450 * 4096)


def test_inverter_recovers_the_voltage_vector():
    """Duties of a sinusoidal voltage vector (plus any common mode) give it back in dq."""
    vbus = 310.0
    for theta in np.linspace(0, 2 * math.pi, 7):
        vd, vq = 12.0, 95.0
        valpha = vd * math.cos(theta) - vq * math.sin(theta)
        vbeta = vd * math.sin(theta) + vq * math.cos(theta)
        va = valpha
        vb = -0.5 * valpha + math.sqrt(3) / 2 * vbeta
        vc = -va - vb
        for cm in (0.0, 20.0):
            duty = [round((0.5 + (v + cm) / vbus) * 32768) for v in (va, vb, vc)]
            got = plant.inverter_dq(duty, vbus, theta)
            assert got == pytest.approx((vd, vq), abs=vbus / 32768 * 2)


def test_phase_currents_are_park_inverse():
    ia, ib, ic = plant.phase_currents(0.0, 2.0, 0.3)
    assert ia + ib + ic == pytest.approx(0.0, abs=1e-12)
    assert max(abs(ia), abs(ib), abs(ic)) == pytest.approx(2.0, rel=0.2)


def test_noise_generator_statistics():
    g = plant.SplitMix64(123)
    x = np.array([g.gauss() for _ in range(20000)])
    assert abs(x.mean()) < 0.03 and x.std() == pytest.approx(1.0, rel=0.03)
