"""The paper regime (regimes.py, sim.PaperSetpoints): the paper's PID figure from a
short run, the loop-unit reading it rests on, and the regime's guards."""
import math
import subprocess
import sys

import pytest

from stilldeck_emu import regimes
from stilldeck_emu.plant import PlantConfig
from stilldeck_emu.reference.control import BP_GRAD_CONSISTENT

PAPER_PID_REGULAR_HEAVE_MM = 4.009
PAPER_PID_IRREGULAR_HEAVE_MM = 0.85
IRREGULAR_RUN_S = 30.0     # the irregular sea needs the longer window (12 s: 0.27 mm, 30 s: 0.44 mm)
RUN_S = 8.0                 # metrics from 2 s on: ~3 periods of the 2.1 s sine


def _paper_run(controller, case="regular", scale=None, duration=RUN_S):
    from stilldeck_emu.scenarios import make_scenario
    from stilldeck_emu.sim import SimConfig, Simulation
    cfg = SimConfig(plant=PlantConfig.preset("ideal"))     # the paper's figures: an ideal simulated plant
    source = regimes.configure("paper", cfg)
    if scale is not None:               # another loop-unit reading of the same gains
        from stilldeck_emu import fw
        ffi, lib = fw.load()
        dflt = ffi.new("sd_drive_config_t *")
        lib.sd_drive_default_config(dflt)
        cfg.config_overrides.update(regimes.paper_gain_overrides(dflt, scale))
    sim = Simulation(make_scenario(case), controller, config=cfg, setpoint_source=source)
    return sim.run(duration, progress=False)


@pytest.fixture(scope="module")
def paper_pid():
    return _paper_run("pid")


@pytest.mark.timeout(300)
def test_paper_regime_pid_regular_heave_within_15_percent_of_the_paper(paper_pid):
    d = paper_pid.to_json()
    assert d["faults"] == [0] * 6 and d["range_errors"] == 0
    heave = d["rmse"]["heave_mm"]
    assert abs(heave / PAPER_PID_REGULAR_HEAVE_MM - 1.0) <= 0.15, heave
    # an ideal source: no leg reaches the voltage limit
    assert 0.5 < d["voltage_use_max"] < 0.98


@pytest.mark.timeout(300)
def test_paper_regime_pid_irregular_heave_within_a_factor_2_of_the_paper():
    """Issue 12: the same loop-unit reading, the irregular case (the paper vessel of
    docs/ship-motion.md): within a factor 2 of the paper's 0.85 mm (measured 0.444 mm,
    30 s, seed 0; the gap is the sea's deck velocity, docs/emulator.md)."""
    d = _paper_run("pid", case="irregular", duration=IRREGULAR_RUN_S).to_json()
    assert d["faults"] == [0] * 6 and d["range_errors"] == 0
    heave = d["rmse"]["heave_mm"]
    assert 0.5 <= heave / PAPER_PID_IRREGULAR_HEAVE_MM <= 2.0, heave


@pytest.mark.timeout(300)
def test_radians_reading_is_far_from_the_paper():
    """The same gains on an error in radians (the firmware's units) give a loop
    ~6x stiffer: the regular-heave RMSE is far below the paper's."""
    heave = _paper_run("pid", scale=1.0).to_json()["rmse"]["heave_mm"]
    assert heave < 0.3 * PAPER_PID_REGULAR_HEAVE_MM


@pytest.mark.timeout(300)
def test_feed_forward_baseline_removes_the_lag(paper_pid):
    ff = _paper_run("pid-ff").to_json()
    assert ff["faults"] == [0] * 6
    assert ff["rmse"]["heave_mm"] < 0.1 * paper_pid.to_json()["rmse"]["heave_mm"]


def test_paper_regime_config():
    from stilldeck_emu.sim import PaperSetpoints, SimConfig
    cfg = SimConfig()
    src = regimes.configure("paper", cfg)
    assert isinstance(src, PaperSetpoints)
    assert cfg.chunk_s == pytest.approx(1e-3) and cfg.vbus_v == regimes.PAPER_VBUS_V
    assert cfg.feedforward is False
    assert cfg.config_overrides["pid_kp_q16"] == round(225 * 65536 / (2 * math.pi))
    assert cfg.config_overrides["bp_kp_scale_q16"] == round(337.5 * 65536 / (2 * math.pi))
    keep = SimConfig(vbus_v=340.0)
    regimes.configure("paper", keep, keep_vbus=True)
    assert keep.vbus_v == 340.0
    plain = SimConfig()
    assert regimes.configure("plain", plain) is None and plain.lookahead_s == 0.0 and not plain.feedforward
    with pytest.raises(ValueError, match="unknown setpoint regime"):
        regimes.configure("telepathic", SimConfig())
    assert BP_GRAD_CONSISTENT == 0


@pytest.mark.timeout(60)
def test_paper_setpoints_need_one_chunk_per_sample():
    from stilldeck_emu.scenarios import make_scenario
    from stilldeck_emu.sim import PaperSetpoints, SimConfig, Simulation
    sim = Simulation(make_scenario("regular"), "pid", config=SimConfig(plant=PlantConfig.preset("ideal")),
                     setpoint_source=PaperSetpoints())
    with pytest.raises(ValueError, match="one chunk per sample"):
        sim.run(0.1, progress=False)


def test_ff_gain_from_the_motor_and_the_load():
    from stilldeck_emu.sim import SimConfig
    c = SimConfig()
    k = c.screw.lead_m / (2 * math.pi * c.screw.ratio)
    want = (c.motor.j_kgm2 + c.platform.mass_total / 6 * k * k) / c.motor.kt_nm_per_a * 1e3
    assert regimes.ff_acc_ma_per_rad_s2(c) == pytest.approx(want)
    assert 0.1 < want < 0.15                          # mA per rad/s^2: J ~ 1.7e-4 kg m^2, Kt 1.37 N m/A


@pytest.mark.parametrize("argv,msg", [
    (["run", "--scenario", "regular", "--controller", "pid", "--setpoints", "paper", "--sensor", "mru"],
     "does not apply"),
    (["compare", "--controllers", "pid,nope", "--no-write"], "unknown controller"),
])
def test_cli_rejects(argv, msg):
    p = subprocess.run([sys.executable, "-m", "stilldeck_emu.cli"] + argv, capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2 and msg in p.stderr, p.stderr
