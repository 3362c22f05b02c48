"""Stewart kinematics and the reference platform dynamics (emulator)."""
import math

import numpy as np
import pytest

from stilldeck_emu import stewart
from stilldeck_emu.stewart import BaseState, PlatformDynamics

pytestmark = pytest.mark.timeout(60)


def _skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def test_neutral_pose_and_home_height():
    legs = stewart.inverse_kinematics(np.zeros(6))
    assert np.allclose(legs, 0.426, atol=1e-12)
    assert stewart.HOME_HEIGHT_M == pytest.approx(0.39843, abs=2e-5)
    # joints in pairs 30 deg apart on both platforms
    b = np.degrees(np.arctan2(stewart.BASE_JOINTS[:, 1], stewart.BASE_JOINTS[:, 0]))
    assert np.allclose(np.diff(b)[[0, 2, 4]], 30.0)


def test_rotation_matches_eq1():
    r = stewart.rotation(0.1, -0.2, 0.3)
    rx = np.array([[1, 0, 0], [0, math.cos(0.1), -math.sin(0.1)], [0, math.sin(0.1), math.cos(0.1)]])
    ry = np.array([[math.cos(-0.2), 0, math.sin(-0.2)], [0, 1, 0], [-math.sin(-0.2), 0, math.cos(-0.2)]])
    rz = np.array([[math.cos(0.3), -math.sin(0.3), 0], [math.sin(0.3), math.cos(0.3), 0], [0, 0, 1]])
    assert np.allclose(r, rz @ ry @ rx)
    assert np.allclose(stewart.euler_from_rotation(r), (0.1, -0.2, 0.3))


@pytest.mark.parametrize("pose", [
    (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    (0.01, -0.02, 0.03, 0.05, -0.03, 0.02),
    (-0.03, 0.01, -0.06, -0.08, 0.06, -0.1),
])
def test_ik_fk_round_trip(pose):
    pose = np.array(pose)
    legs = stewart.inverse_kinematics(pose)
    back = stewart.forward_kinematics(legs)
    assert np.allclose(back, pose, atol=1e-10)
    assert np.allclose(stewart.inverse_kinematics(back), legs, atol=1e-12)


def test_jacobian_against_finite_differences():
    pose = np.array([0.01, -0.02, 0.03, 0.05, -0.03, 0.02])
    j = stewart.jacobian(pose)
    l0 = stewart.inverse_kinematics(pose)
    eps = 1e-6
    r0 = stewart.rotation(*pose[3:])
    for k in range(6):
        q = pose.copy()
        if k < 3:
            q[k] += eps
        else:
            w = np.zeros(3)
            w[k - 3] = eps
            # small rotation about the fixed (base) axis k-3, exactly orthonormal
            ang = np.linalg.norm(w)
            ax = w / ang
            rr = np.eye(3) + math.sin(ang) * _skew(ax) + (1 - math.cos(ang)) * _skew(ax) @ _skew(ax)
            q[3:] = stewart.euler_from_rotation(rr @ r0)
        fd = (stewart.inverse_kinematics(q) - l0) / eps
        assert np.allclose(fd, j[:, k], atol=2e-5), k


def test_compensation_paths_agree():
    h = np.array([0.01, -0.05])
    r = np.array([0.03, -0.02])
    p = np.array([-0.02, 0.035])
    a = stewart.compensating_leg_lengths(h, r, p)
    b = stewart.inverse_kinematics(stewart.compensating_pose(h, r, p))
    assert np.allclose(a, b, atol=1e-12)
    legs, rates = stewart.compensating_legs_and_rates(0.01, 0.03, -0.02, 0.1, 0.05, -0.04)
    assert np.allclose(legs, a[0], atol=1e-12)
    eps = 1e-7
    fd = (stewart.compensating_leg_lengths(0.01 + 0.1 * eps, 0.03 + 0.05 * eps, -0.02 - 0.04 * eps)
          - a[0]) / eps
    assert np.allclose(rates, fd, atol=1e-6)


def test_compensating_pose_keeps_top_inertial():
    # base displaced: top joints in the inertial frame must stay at neutral
    h, r, p = 0.04, 0.03, -0.025
    pose = stewart.compensating_pose(h, r, p)
    rb = stewart.rotation(r, p, 0.0)
    rt_rel = stewart.rotation(*pose[3:])
    p_rel = pose[:3] + [0, 0, stewart.HOME_HEIGHT_M]
    for t in stewart.TOP_JOINTS:
        world = np.array([0, 0, h]) + rb @ (p_rel + rt_rel @ t)
        assert np.allclose(world, t + [0, 0, stewart.HOME_HEIGHT_M], atol=1e-12)


def test_stroke_check():
    with pytest.raises(stewart.StrokeError, match="out of stroke"):
        stewart.check_stroke(stewart.inverse_kinematics(np.array([0, 0, 0.2, 0, 0, 0])))
    stewart.check_stroke(stewart.inverse_kinematics(np.array([0, 0, 0.05, 0, 0, 0])))
    with pytest.raises(stewart.StrokeError):
        stewart.forward_kinematics([0.3] * 6)


def test_static_equilibrium_and_gravity():
    dyn = PlatformDynamics()
    base = BaseState()
    # leg forces that hold the weight: J^T f = (0, 0, m g, 0, 0, 0)
    l, ld, jac, c, rt = dyn.legs(base)
    f = np.linalg.solve(jac.T, [0, 0, dyn.p.mass_total * 9.81, 0, 0, 0])
    assert np.all(f > 0) and np.allclose(f, f[0])          # symmetric, pushing
    a, *_ = dyn.accel(base, f * dyn.k)
    assert np.allclose(a, 0, atol=1e-9)
    # without torque it falls, slowed by the reflected motor inertia
    a, *_ = dyn.accel(base, np.zeros(6))
    assert a[2] < 0 and abs(a[2]) < 9.81 * dyn.p.mass_total / (dyn.p.mass_total + dyn.mr)
    assert np.allclose(a[[0, 1, 3, 4, 5]], 0, atol=1e-9)


def test_rigid_platform_follows_base_with_holding_torque():
    """Locked legs (torque holds the motor shafts): the top moves rigidly with the deck."""
    dyn = PlatformDynamics()
    dt = 1e-4
    w = 2 * math.pi / 2.1
    dyn.set_from_legs([0.426] * 6, BaseState(zd=0.02 * w))
    for n in range(2000):
        t = n * dt
        b = BaseState(z=0.02 * math.sin(w * t), zd=0.02 * w * math.cos(w * t), zdd=-0.02 * w * w * math.sin(w * t))
        be = BaseState(z=0.02 * math.sin(w * (t + dt)), zd=0.02 * w * math.cos(w * (t + dt)),
                       zdd=-0.02 * w * w * math.sin(w * (t + dt)))
        # torque that keeps l_dd = 0: from the coupled equations with A = base acceleration
        l, ld, jac, c, rt = dyn.legs(b)
        a_des = np.array([0, 0, b.zdd, 0, 0, 0])
        f = np.linalg.solve(jac.T, dyn.p.mass_total * a_des + [0, 0, dyn.p.mass_total * 9.81, 0, 0, 0])
        tau = dyn.k * (f + dyn.mr * (jac @ a_des + c))
        legs, _ = dyn.step(b, tau, dt, base_end=be)
    assert np.allclose(legs, 0.426, atol=2e-6)
    assert dyn.pose[2] - stewart.HOME_HEIGHT_M == pytest.approx(0.02 * math.sin(w * 2000 * dt), abs=5e-6)


def test_coupled_dynamics_conserve_energy():
    """No gravity, no torque, fixed base: platform plus motor-shaft kinetic energy is
    conserved (checks the coupled equations and the velocity term c)."""
    dyn = PlatformDynamics(stewart.PlatformParams(gravity_mps2=0.0))
    base = BaseState()
    dyn.twist = np.array([0.02, -0.01, 0.05, 0.15, -0.1, 0.2])

    def energy():
        rt = stewart.rotation(*dyn.pose[3:])
        iw = rt @ dyn.inertia_body @ rt.T
        v, w = dyn.twist[:3], dyn.twist[3:]
        _, ld, _, _, _ = dyn.legs(base)
        return (0.5 * dyn.p.mass_total * v @ v + 0.5 * w @ iw @ w
                + 0.5 * dyn.j_motor * np.sum((ld / dyn.k) ** 2))

    e0 = energy()
    for _ in range(4000):
        dyn.step(base, np.zeros(6), 5e-5)
    assert np.linalg.norm(dyn.pose[:3] - [0, 0, stewart.HOME_HEIGHT_M]) > 1e-3     # it moved
    assert energy() == pytest.approx(e0, rel=1e-4)     # without the c term: 2 % off
