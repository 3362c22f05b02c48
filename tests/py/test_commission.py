"""Commissioning (issue 11, host side): the drives of the NON-IDEAL plant
(seeded rotor offsets, current-sensor offsets and gains, random power-up
strokes, holding brakes) commissioned over the emulated CAN bus by
stilldeck.commission, the code `stilldeck commission` runs, in simulated
time (lockstep: deterministic by seed); then the same bench compensates an
irregular sea. Bad input (encoder direction, CPR, a brake that never opens)
ends in a named fault, not in motion."""
import pytest

from host_helpers import validate

from stilldeck_emu import commission_figures as cf
from stilldeck_emu.plant import PlantConfig


def _node_item(obj):
    validate({"nodes": [obj], "ok": obj["ok"], "saved": obj["saved"], "duration_s": 0.0}, "commission")


@pytest.mark.timeout(900)
def test_six_legs_commissioned_over_can_then_compensate_an_irregular_sea():
    from stilldeck_emu import scenarios, via_can
    from stilldeck_emu.sim import SimConfig, Simulation
    seed = 0
    cfg = SimConfig()
    cfg.plant = PlantConfig.preset("nonideal")
    cfg.chunk_s = 0.001
    cfg.ramp_s = 3.0                     # from the homed legs (about -85 mm) to the compensating strokes
    cfg.config_overrides = {"home_speed_fast_um_s": 30000}     # 0x6099:1, so the test takes less time
    cfg.metric_start_s = 3.5                                     # residual motion after the ramp-in
    sc = scenarios.make_scenario("irregular", seed=seed)
    loop = via_can.CanLoop(sc, seed=seed, ramp_s=cfg.ramp_s, commission={"home_method": 5, "budget_s": 150.0})
    sim = Simulation(sc, "pid", seed=seed, config=cfg, drive_factory=loop.nodes.drive_factory,
                     setpoint_source=loop, fw=loop.fw)
    strokes0 = sim.truth.powerup_stroke_m * 1e3
    assert max(strokes0) - min(strokes0) > 40      # the legs really stood anywhere
    res = sim.run(9.0, progress=False)
    out = loop.commission_results
    assert [r["node"] for r in out] == [1, 2, 3, 4, 5, 6] and all(r["ok"] for r in out), out
    for r in out:
        _node_item(r)
    elec, cur = cf.offset_errors(sim, out)
    assert max(map(abs, elec)) <= 2.0, elec                 # goal: 2 electrical degrees
    assert max(map(abs, cur)) <= 1.0, cur                   # counts
    for r in out:
        assert r["homings"] == 2 and r["home_count_repeat"] is not None and abs(r["home_count_repeat"]) <= 1, r
        assert r["stopped_safe"] is True and r["saved"] is False
        # position = stroke from mid-stroke after homing: within the switch edge's +-0.05 mm
        assert -92000 < r["position_um"] < -83000, r
    assert loop.commission_s < 150.0
    j = res.to_json()
    assert res.faults == [0] * 6, res.faults
    assert j["range_errors"] == 0
    # the platform compensates: residual heave far below the deck's
    print("commissioned in", loop.commission_s, "s; residual", j["rmse"], "deck", j["uncompensated_rmse"])
    assert j["rmse"]["heave_mm"] < 0.25 * j["uncompensated_rmse"]["heave_mm"], (j["rmse"], j["uncompensated_rmse"])


def _one_leg(plant=None, brake_fails=False, seed=1):
    sim, loop = cf.bench(seed, plant=plant)
    if brake_fails:
        sim.inject_brake_failure(1)
    before = [cf.true_stroke_um(sim, leg) for leg in range(1, 7)]
    res, err, dt = cf.commission(sim, loop, nodes=(1,), home_method=5)
    after = [cf.true_stroke_um(sim, leg) for leg in range(1, 7)]
    return res[0], err, before, after


@pytest.mark.timeout(600)
@pytest.mark.parametrize("plant, brake_fails, fault, cm_error, emcy", [
    (PlantConfig.preset("nonideal", encoder_dir=(-1, 1, 1, 1, 1, 1)), False, "encoder", 3, "0x7305"),
    (PlantConfig.preset("nonideal", encoder_cpr=8192), False, "encoder", 4, "0x7305"),
    (None, True, "brake", 5, "0x7121"),
], ids=["encoder-direction", "encoder-cpr", "brake-never-opens"])
def test_bad_input_ends_in_a_named_fault_not_in_motion(plant, brake_fails, fault, cm_error, emcy):
    r, err, before, after = _one_leg(plant, brake_fails)
    assert err is not None and not r["ok"]
    msg = str(err)
    assert msg.startswith("node 1: enable") and "\n" not in msg
    assert f"faults {fault}" in msg and f"cm_error {cm_error} " in msg and f"EMCY {emcy}" in msg, msg
    assert "nothing stored, power stage off and brake closed" in msg
    assert r["stopped_safe"] is True and r["saved"] is False and r["homings"] == 0
    _node_item(r)
    # no motion: at most the alignment's snap and sweep (an electrical turn, 1.33 mm) on leg 1, none elsewhere
    assert abs(after[0] - before[0]) < 3000, (before[0], after[0])
    assert all(abs(a - b) < 50 for a, b in zip(after[1:], before[1:]))


def test_a_drive_left_enabled_by_another_master_is_refused():
    sim, loop = cf.bench(2)
    from stilldeck.commission import Commissioner
    from stilldeck_emu.lockstep_sdo import LockstepSdo
    link = LockstepSdo(loop.bus, loop.nodes, sim, sim.state.t_s)
    loop.bus.now = loop.bus.free_at = sim.state.t_s
    for cw in (6, 7, 15):
        link.write(1, 0x6040, 0, "<H", cw)
    link.sleep(2.5)
    assert link.read(1, 0x6041, 0, "<H") & 0x6F == 0x27
    from stilldeck.errors import StillDeckError
    with pytest.raises(StillDeckError, match="node 1 is OPERATION ENABLED: another master"):
        Commissioner(link).commission(1)
    assert link.read(1, 0x6041, 0, "<H") & 0x6F == 0x27       # left as it was: not ours to stop


def test_lockstep_nodes_store_parameters_across_a_power_cycle():
    """The emulated nodes have the firmware's parameter store (the host library's
    NVM, two 16 KiB banks per node): 0x1010 "save" is accepted (no 0x08000020
    abort), the stored set survives the drive's power cycle, 0x1011 "load"
    brings the defaults back at the next one."""
    sim, loop = cf.bench(3, plant=PlantConfig.preset("ideal"))
    from stilldeck.commission import SAVE_SIGNATURE
    from stilldeck_emu.lockstep_sdo import LockstepSdo
    link = LockstepSdo(loop.bus, loop.nodes, sim, sim.state.t_s)
    loop.bus.now = loop.bus.free_at = sim.state.t_s
    assert loop.nodes.store_status[2] == 1                         # attached, defaults
    link.write(2, 0x607C, 0, "<i", -87_654)
    link.write(2, 0x1010, 1, "<I", SAVE_SIGNATURE)
    link.write(3, 0x607C, 0, "<i", -11_111)                        # node 3: changed, not stored
    for leg in (2, 3):
        sim.inject_power_loss(leg)
    link.sleep(0.05)
    for leg in (2, 3):
        sim.inject_power_restore(leg)
    link.sleep(0.3)
    assert link.read(2, 0x607C, 0, "<i") == -87_654 and loop.nodes.store_status[2] == 2    # loaded
    assert link.read(3, 0x607C, 0, "<i") == 0
    link.write(2, 0x1011, 1, "<I", 0x64616F6C)                    # "load": defaults from the next start
    sim.inject_power_loss(2)
    link.sleep(0.05)
    sim.inject_power_restore(2)
    link.sleep(0.3)
    assert link.read(2, 0x607C, 0, "<i") == 0


class _ScriptedLink:
    """A link whose drives answer statuswords from a script (one per read), on
    a clock that advances by each sleep: enough for Commissioner._wait_all."""

    def __init__(self, script):
        self.script = {n: list(sws) for n, sws in script.items()}
        self.t = 0.0
        self.reads = []

    def now(self):
        return self.t

    def sleep(self, dt):
        self.t += dt

    def read(self, n, index, sub, fmt):
        if index != 0x6041:
            return 0
        self.reads.append((round(self.t, 3), n))
        sws = self.script[n]
        return sws.pop(0) if len(sws) > 1 else sws[0]


def test_homing_together_fails_at_once_when_any_drive_faults():
    """Legs homing together: a fault on the last drive stops the step at its
    first poll, while the first drive is still moving (a wait drive by drive
    would have waited the first one out: the others retract while one is braked)."""
    from stilldeck.commission import Commissioner, StepFailed
    moving, fault, homed = 0x0237, 0x0218, 0x1637
    link = _ScriptedLink({1: [moving] * 1000 + [homed], 2: [moving, moving, fault]})
    c = Commissioner(link)
    with pytest.raises(StepFailed, match="node 2: homing failed"):
        c._wait_all([1, 2], lambda s: (s & 0x1400) == 0x1400, 60.0, "homing",
                    failed=lambda s: bool(s & 0x2000))
    assert link.t < 0.1                                     # three passes of 20 ms, not 1000
    homing_error = 0x2000 | moving
    link = _ScriptedLink({1: [moving], 2: [homing_error]})
    with pytest.raises(StepFailed, match="node 2"):
        Commissioner(link)._wait_all([1, 2], lambda s: (s & 0x1400) == 0x1400, 60.0, "homing",
                                     failed=lambda s: bool(s & 0x2000))
    assert link.t == 0.0
    link = _ScriptedLink({1: [moving, homed], 2: [moving, moving, homed]})
    assert Commissioner(link)._wait_all([1, 2], lambda s: (s & 0x1400) == 0x1400, 60.0, "homing") == \
        {1: homed, 2: homed}
    link = _ScriptedLink({1: [moving], 2: [homed]})
    with pytest.raises(StepFailed, match="node 1: homing not finished within 0.5 s"):
        Commissioner(link)._wait_all([1, 2], lambda s: (s & 0x1400) == 0x1400, 0.5, "homing")
