"""The drive's speed-limit and BP-PID output-scale defaults and the reasons they rest on
(docs/fixed-point.md "Speed limits" and "Why the derivative filter", docs/emulator.md
"BP-PID"), and the sensitivity sweep's evidence helpers. ~10 s: two 3 s simulations."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from emu_helpers import require_libs

REGULAR_PEAK_RAD_S = 197.0     # legs 3-4 of the regular case (docs/ship-motion.md)


@pytest.fixture(scope="module")
def dflt():
    require_libs()
    from stilldeck_emu import fw
    ffi, lib = fw.load()
    c = ffi.new("sd_drive_config_t *")
    lib.sd_drive_default_config(c)
    return c


def test_speed_limits_follow_the_motor_and_serve_the_paper_cases(dflt):
    from stilldeck_emu.plant import MotorParams
    m = MotorParams()
    ke = m.pole_pairs * m.psi_wb                     # V phase peak per rad/s
    vbus = dflt.vbus_max_mv / 1e3
    circle = 0.96 * vbus / math.sqrt(3) / ke         # the SVPWM limit at the top of the bus range
    diodes = vbus / (math.sqrt(3) * ke)              # line-to-line EMF = bus: the diodes conduct
    clamp, trip = dflt.speed_max_mrad_s / 1e3, dflt.speed_limit_mrad_s / 1e3
    assert REGULAR_PEAK_RAD_S < clamp <= circle
    assert clamp < trip <= diodes
    assert circle == pytest.approx(242.7, abs=0.1) and diodes == pytest.approx(252.8, abs=0.1)


def test_bppid_output_scales_bound_the_gains_in_a_stable_box(dflt):
    q = 65536.0
    kp, kd = dflt.bp_kp_scale_q16 / q, dflt.bp_kd_scale_q16 / q
    tf = dflt.pid_d_filter_us / 1e6
    # the position loop's gain above the D filter's corner, at the box's corner
    assert kp + kd / tf <= 720.0
    assert kp >= dflt.pid_kp_q16 / q                 # the network can still raise Kp above the PID's


def _plain_irregular(gains_x, duration=3.0):
    from stilldeck_emu import sensitivity
    return sensitivity._run(("irregular", "pid", "plain", duration, 0, {"gains": gains_x}))


@pytest.mark.timeout(300)
def test_the_box_corner_is_quiet_and_twice_the_pid_limit_cycles(dflt):
    """Fixed-gain PIDs, plain setpoints: the corner of the default box has no limit
    cycle; 2x the PID's gains (the former default scales) oscillates at 50-60 Hz with
    the legs at the speed clamp."""
    q = 65536.0
    corner = (dflt.bp_kp_scale_q16 / dflt.pid_kp_q16, dflt.bp_ki_scale_q16 / dflt.pid_ki_q16,
              dflt.bp_kd_scale_q16 / dflt.pid_kd_q16)
    assert corner == pytest.approx((1.5, 1.5, 1.0))
    quiet = _plain_irregular(corner)
    loud = _plain_irregular((2.0, 2.0, 2.0))
    assert quiet["faults"] == [0] * 6 and loud["faults"] == [0] * 6
    assert quiet["clamp_share"] == 0.0 and loud["clamp_share"] > 0.02
    assert loud["roll_hf_deg"] > 20 * quiet["roll_hf_deg"], (quiet["roll_hf_deg"], loud["roll_hf_deg"])
    assert dflt.bp_kd_scale_q16 / q == pytest.approx(7.5)


def test_hf_rms_separates_a_limit_cycle_from_the_sea():
    from stilldeck_emu.sensitivity import hf_rms
    t = np.arange(0, 10, 1e-3)
    top = np.zeros((len(t), 3))
    top[:, 1] = 0.01 * np.sin(2 * np.pi * 0.1 * t) + 0.002 * np.sin(2 * np.pi * 60 * t)
    res = SimpleNamespace(t=t, top=top, window=lambda: t >= 2.0)
    assert hf_rms(res) == pytest.approx(0.002 / math.sqrt(2), rel=0.02)


def test_sweep_markdown_lists_rows_and_flags_worse_and_faulted_rows():
    from stilldeck_emu import sensitivity as s
    rmse = {"heave_mm": 1.0, "roll_deg": 0.1, "pitch_deg": 0.1}
    worse = {"heave_mm": 1.2, "roll_deg": 0.1, "pitch_deg": 0.1}
    row = {"regime": "plain", "case": "irregular", "setting": "default", "opts": {}, "pid": rmse,
           "bppid": worse, "ratio": {k: (rmse[k] - worse[k]) / worse[k] for k in rmse}, "faults": [0, 2, 0, 0, 0, 0],
           "kp_range": [200, 337], "kd_range": [3.7, 4.2], "roll_hf_deg": 1e-5, "clamp_share": 0.0,
           "pid_roll_hf_deg": 2e-5}
    corner = {"gains": (2.0, 2.0, 2.0), "rmse": rmse, "faults": [0] * 6, "roll_hf_deg": 0.007, "clamp_share": 0.2}
    md = s.to_markdown([row], [corner], 20, 0)
    assert "| irregular | default |" in md and "| 2, 2, 2 | 1200 |" in md
    assert "higher RMSE than PID in some direction: 1 of 1" in md
    assert "Rows with a drive fault: 1" in md and "leg 2: overspeed" in md
