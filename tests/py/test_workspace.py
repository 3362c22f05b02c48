"""The workspace limiter (host/stilldeck/workspace.py) on its own, at 200 Hz:
a sea beyond the stroke, a tilt beyond the stroke, legs too slow for the sea,
a jump in the wish, the neutral policy, bad limits."""
import math
import time

import numpy as np
import pytest

from stilldeck import kinematics as kin
from stilldeck import workspace as ws

pytestmark = pytest.mark.timeout(300)

DT = 0.005


def _limits(stroke_mm=98.0, speed_mrad_s=240000, stop_s=0.1):
    return ws.DriveLimits.from_drives([-stroke_mm * 1e3] * 6, [stroke_mm * 1e3] * 6, [speed_mrad_s] * 6,
                                      stop_s * 1e6)


def _sea(hs=6.0, tp=9.0, duration_s=150.0, seed=0):
    from stilldeck_emu import scenarios
    d = scenarios.make_scenario("irregular", hs=hs, tp=tp, seed=seed).deck_motion(np.arange(0, duration_s, DT))
    return (np.stack([d.heave_m, d.roll_rad, d.pitch_rad], -1), np.stack([d.heave_v, d.roll_v, d.pitch_v], -1))


def _run(env, q, qd):
    n = len(q)
    s, v, cmd = np.empty((n, 6)), np.empty((n, 6)), np.empty((n, 3))
    for i in range(n):
        s[i], v[i] = env.step(i * DT, q[i], qd[i], DT)
        cmd[i] = env.limiter.q
    return s, v, cmd


def _check_motion(lim, s, v, cfg=ws.EnvelopeConfig()):
    """Inside the soft limits less the margin with the stop distance, within
    the speed share, no step in target or velocity."""
    lo = lim.stroke_min_um + cfg.margin_um
    hi = lim.stroke_max_um - cfg.margin_um
    stop_hi = s + np.maximum(v, 0) * lim.stop_s / 2
    stop_lo = s + np.minimum(v, 0) * lim.stop_s / 2
    # the braking is discrete: up to 0.7 mm of the 2 mm margin may be used
    assert stop_hi.max() <= hi.min() + 700 and stop_lo.min() >= lo.max() - 700, (stop_hi.max(), stop_lo.min())
    assert s.max() <= hi.min() + 1 and s.min() >= lo.max() - 1
    assert np.abs(v).max() <= cfg.speed_share * lim.speed_max_um_s.min() * 1.01
    acc = np.diff(v, axis=0) / DT
    assert np.abs(acc).max() < 6e6                          # um/s^2: bounded, no velocity step
    # each target step is what its velocity says (no jump in position)
    assert np.abs(np.diff(s, axis=0) - 0.5 * (v[1:] + v[:-1]) * DT).max() < 1.0


def test_sea_beyond_the_stroke_keeps_the_tilt_and_gives_up_only_the_heave_it_must():
    q, qd = _sea()
    lim = _limits()
    logs = []
    env = ws.Envelope(lim, log=logs.append)
    s, v, cmd = _run(env, q, qd)
    _check_motion(lim, s, v)
    st = env.stats()
    assert st["hard_clips"] == 0 and st["tilt_scale_min"] == 1.0
    assert 0.15 < st["saturated_share"] < 0.5, st
    assert len(logs) == 1 and "beyond the platform's envelope" in logs[0]     # warned once
    m = slice(int(2 / DT), None)
    res = ws.residual(q[m], cmd[m])
    best = ws.residual(q[m], ws.pointwise_best(q[m], lim))
    unc = ws.residual(q[m], 0 * q[m])
    rms = lambda a: np.sqrt(np.mean(a ** 2, axis=0))                            # noqa: E731
    # roll and pitch kept (to numerical noise), heave within 2 % of the best any command could do
    assert np.degrees(rms(res)[1:]).max() < 1e-4
    assert rms(res)[0] < 1.02 * rms(best)[0]
    assert rms(res)[0] < 0.5 * rms(unc)[0]
    # the per-leg clamp the master used to do: less heave, but it tilts the top
    clamp = ws.PerLegClamp(lim)
    sc = np.array([clamp.step(q[i], qd[i], DT)[0] for i in range(0, len(q), 50)])
    assert (sc >= lim.stroke_max_um - 2001).any()            # it did clip


def test_tilt_beyond_the_stroke_is_scaled_not_clipped():
    t = np.arange(0, 20, DT)
    amp = math.radians(22)                                   # legs need ~ +-115 mm for this roll alone
    q = np.stack([0 * t, amp * np.sin(0.8 * t), 0 * t], -1)
    qd = np.stack([0 * t, 0.8 * amp * np.cos(0.8 * t), 0 * t], -1)
    lim = _limits()
    env = ws.Envelope(lim)
    s, v, cmd = _run(env, q, qd)
    _check_motion(lim, s, v)
    st = env.stats()
    assert st["tilt_scale_min"] < 1.0 and st["hard_clips"] == 0
    # the tilt axis is kept: pitch stays zero, roll follows with the same sign
    assert np.abs(cmd[:, 2]).max() < 1e-9
    assert np.all(np.sign(cmd[400:, 1]) * np.sign(q[400:, 1]) >= -1e-3) or np.corrcoef(cmd[:, 1], q[:, 1])[0, 1] > 0.95


def test_legs_too_slow_for_the_sea_are_kept_within_their_speed():
    # the paper's regular case needs 209 mm/s on legs 3-4; a clamp of 159 mm/s (150 rad/s) is too slow
    from stilldeck_emu import scenarios
    d = scenarios.make_scenario("regular").deck_motion(np.arange(0, 20, DT))
    q = np.stack([d.heave_m, d.roll_rad, d.pitch_rad], -1)
    qd = np.stack([d.heave_v, d.roll_v, d.pitch_v], -1)
    lim = _limits(speed_mrad_s=150000)
    env = ws.Envelope(lim)
    s, v, cmd = _run(env, q, qd)
    _check_motion(lim, s, v)
    assert env.stats()["saturated_share"] > 0.1
    # and where the speed allows it, it compensates: the same run with fast legs does not saturate
    env2 = ws.Envelope(_limits())
    env2.reset(q[0], qd[0])                                  # the state is the previous cycle's command
    _run(env2, q[1:], qd[1:])
    assert env2.stats()["saturated_cycles"] == 0


def test_a_jump_in_the_wish_moves_the_legs_smoothly():
    n = 400
    q = np.zeros((n, 3))
    q[100:, 0] = 0.030                                         # a 30 mm step (a bad sample, a returning MRU)
    lim = _limits()
    env = ws.Envelope(lim)
    s, v, cmd = _run(env, q, np.zeros((n, 3)))
    acc = np.diff(v[:, 0], axis=0) / DT
    assert np.abs(acc).max() < 4.5e6                           # um/s^2 at a leg: about the 3 m/s^2 bound
    assert abs(cmd[-1, 0] - 0.030) < 1e-5                      # and it gets there (in about 0.2 s)
    i = np.argmax(np.abs(cmd[:, 0] - 0.030) < 1e-4)
    assert 100 + 0.1 / DT < i < 100 + 0.5 / DT


def test_neutral_policy_fades_to_mid_stroke_and_holds():
    q, qd = _sea(duration_s=100.0)
    lim = _limits()
    env = ws.Envelope(lim, "neutral", ramp_s=1.0)
    s, v, cmd = _run(env, q, qd)
    _check_motion(lim, s, v)
    st = env.stats()
    t_n = st["neutral_at_s"]
    assert t_n is not None and t_n == st["first_saturation_s"]
    k = int((t_n + 1.5) / DT)
    assert np.abs(s[k:]).max() < 1.0 and np.abs(v[k:]).max() < 1.0           # um, um/s: at mid-stroke


def test_bad_limits_are_refused():
    with pytest.raises(ValueError, match="min >= max"):
        ws.DriveLimits.from_drives([0] * 6, [0] * 6, [150000] * 6)
    with pytest.raises(ValueError, match="speed"):
        ws.DriveLimits.from_drives([-1] * 6, [1] * 6, [0] * 6)
    with pytest.raises(ValueError, match="six"):
        ws.DriveLimits.from_drives([-1] * 5, [1] * 5, [1] * 5)
    with pytest.raises(ValueError, match="policy"):
        ws.Envelope(policy="clip")


def test_cost_per_cycle_is_printed():
    """Not a time test: the figure goes to the log, beside a numpy reference op
    measured in the same run (machines and load differ)."""
    env = ws.Envelope(_limits())
    q, qd = np.array([0.05, 0.02, 0.03]), np.array([0.1, 0.01, 0.02])
    a = np.ones(6)
    for _ in range(50):
        env.step(0.0, q, qd, DT)
    t0 = time.perf_counter()
    for i in range(400):
        env.step(i * DT, q, qd, DT)
    per = (time.perf_counter() - t0) / 400
    t0 = time.perf_counter()
    for _ in range(4000):
        a * a
    op = (time.perf_counter() - t0) / 4000
    print(f"limiter: {per * 1e6:.0f} us per cycle = {per / op:.0f} x a 6-element numpy multiply "
          f"({op * 1e6:.2f} us); {100 * per / DT:.1f} % of a 5 ms cycle")
    assert per < DT
