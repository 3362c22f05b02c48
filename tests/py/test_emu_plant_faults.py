"""The non-ideal plant and its fault injection, each doing what it says, through
the Simulation (emulator). The kernel-vs-reference agreement is in
test_emu_plant_ref.py."""
import math

import numpy as np
import pytest

from emu_helpers import Hold, LocalDeck, require_libs
from stilldeck_emu import plant, stewart
from stilldeck_emu.plant import PlantConfig

pytestmark = pytest.mark.timeout(240)


@pytest.fixture(scope="module")
def libs():
    require_libs()


class Deck(LocalDeck):
    """The local deck motion (emu_helpers.LocalDeck); no sensor or estimator (the sources here need none)."""

    def make_sensor(self, seed=0):
        raise AssertionError("not used")

    def make_estimator(self):
        raise AssertionError("not used")


class Off:
    """Drives never enabled."""

    def start(self, sim):
        pass

    def step(self, sim, t):
        pass


# what the present firmware copes with: it cannot yet align, calibrate or home (K1b)
COPES = dict(powerup_stroke=False, elec_offset=False)


def _sim(deck=None, source=None, plant_cfg=None, controller="pid", seed=3, record=None, **cfg_kw):
    from stilldeck_emu.sim import SimConfig, Simulation
    cfg = SimConfig(plant=plant_cfg or PlantConfig.preset("nonideal"), chunk_s=cfg_kw.pop("chunk_s", 0.001),
                    **cfg_kw)
    rec = []

    def on_chunk(sim, t):
        if record is not None:
            rec.append(record(sim, t))
    sim = Simulation(deck or Deck(), controller, seed=seed, config=cfg, setpoint_source=source or Off(),
                     on_chunk=on_chunk)
    sim.rec = rec
    return sim


def _signals(sim, leg):
    ffi, lib = sim.fw
    s = ffi.new("sd_signals_t *")
    lib.sd_drive_signals(sim.drives[leg - 1], s)
    return s


def _tell_drives_the_rotor_offsets(sim):
    """What commissioning would store (K1b): each drive's elec_offset_counts."""
    ffi, lib = sim.fw
    for i, c in enumerate(sim.drive_configs):
        c.elec_offset_counts = int(round(sim.truth.elec_offset_counts[i]))
        c.encoder_absolute = 1                    # known: no alignment at the enable
        assert lib.sd_drive_configure(sim.drives[i], c) == 0


# ---- values drawn per leg ---------------------------------------------------------

def test_drawn_values_lie_in_their_ranges_and_follow_the_seed(libs):
    from stilldeck_emu.sim import Simulation
    truths = [Simulation(Deck(), "pid", seed=s, setpoint_source=Off(),
                         config=_sim().cfg.__class__(plant=PlantConfig.preset("nonideal"))).truth for s in range(8)]
    elec = np.concatenate([t.elec_offset_counts for t in truths])
    assert elec.min() >= 0 and elec.max() < 16384 / 5 and np.ptp(elec) > 0.7 * 16384 / 5   # one electrical turn
    off = np.concatenate([t.adc_offset_counts for t in truths])
    gain = np.concatenate([t.adc_gain_err for t in truths])
    assert np.abs(off).max() <= 60 and np.ptp(off) > 80
    assert np.abs(gain).max() <= 0.02 and np.ptp(gain) > 0.03
    strokes = np.concatenate([t.powerup_stroke_m for t in truths]) * 1e3
    assert np.abs(strokes).max() < 99.0 + 1e-9 and np.ptp(strokes) > 120
    rel = np.concatenate([t.brake_release_s for t in truths])
    assert np.all(np.abs(rel - 0.040) <= 0.004 + 1e-12) and np.all(np.concatenate(
        [t.brake_engage_s for t in truths]) == 0.020)
    assert truths[0].brake_hold_nm[0] == pytest.approx(3 * plant.MotorParams().rated_torque_nm)
    # the same seed, the same plant; plant_seed decouples it from the run's seed
    again = Simulation(Deck(), "pid", seed=0, setpoint_source=Off()).cfg.__class__(plant=PlantConfig.preset("nonideal"))
    a = Simulation(Deck(), "pid", seed=0, setpoint_source=Off(), config=again).truth
    assert np.array_equal(a.elec_offset_counts, truths[0].elec_offset_counts)
    b = Simulation(Deck(), "pid", seed=5, setpoint_source=Off(),
                   config=again.__class__(plant=PlantConfig.preset("nonideal", seed=0))).truth
    assert np.array_equal(b.powerup_stroke_m, truths[0].powerup_stroke_m)
    # switching one non-ideality off leaves the others' values as they were
    c = Simulation(Deck(), "pid", seed=0, setpoint_source=Off(),
                   config=again.__class__(plant=PlantConfig.preset("nonideal", current_sensor=False))).truth
    assert np.array_equal(c.elec_offset_counts, truths[0].elec_offset_counts) and not np.any(c.adc_offset_counts)
    # the default plant is the non-ideal one (the values drawn from the run's seed)
    d = Simulation(Deck(), "pid", seed=0, setpoint_source=Off())
    assert d.regime == plant.DEFAULT_PLANT == "nonideal"
    assert np.array_equal(d.truth.elec_offset_counts, truths[0].elec_offset_counts)
    # the ideal plant: nothing drawn
    i = Simulation(Deck(), "pid", seed=0, setpoint_source=Off(),
                   config=again.__class__(plant=PlantConfig.preset("ideal"))).truth
    assert not np.any(i.elec_offset_counts) and not np.any(i.powerup_stroke_m) and not np.any(i.adc_gain_err)


# ---- encoder, index, home switch ------------------------------------------------------

def test_incremental_encoder_index_and_home_switch(libs):
    """Legs left coasting (no brakes) sink from given strokes onto the retracted stops:
    each counter starts at 0 where its leg stood and counts down as it retracts; an index
    pulse per motor turn, always at the same count modulo the turn; the home switch comes
    on 90 mm below mid-stroke, within +-0.05 mm."""
    strokes = (-80.0, -75.0, -85.0, -70.0, -82.0, -78.0)
    pc = PlantConfig.preset("nonideal", brakes=False, powerup_strokes_mm=strokes)
    first = {}

    def rec(sim, t):
        st = sim.state
        return (t, [st.leg_m[i] for i in range(6)], [st.enc_count[i] for i in range(6)],
                [st.enc_index_seq[i] for i in range(6)], [st.enc_index_count[i] for i in range(6)],
                [st.din[i] for i in range(6)])

    class First(Off):
        def start(self, sim):
            first["enc"] = [sim.state.enc_count[i] for i in range(6)]
            first["seq"] = [sim.state.enc_index_seq[i] for i in range(6)]
    sim = _sim(Deck(0.0), First(), pc, record=rec)
    sim.run(3.0, progress=False)
    assert first["enc"] == [0] * 6 and first["seq"] == [0] * 6
    cpr = sim.truth.encoder_cpr
    k = sim.cfg.screw.k_m_per_rad
    truth = sim.plant_truth()
    for i in range(6):
        legs = np.array([r[1][i] for r in sim.rec])
        enc = np.array([np.int32(np.uint32(r[2][i])) for r in sim.rec], dtype=np.int64)
        stroke0 = strokes[i] * 1e-3
        # counts follow the stroke, negative as the leg retracts (the counter was sampled
        # one tick before the logged length: up to ~2 counts at the sinking speed)
        expect = np.floor((legs - stewart.LEG_NEUTRAL_M - stroke0) / k / (2 * math.pi) * cpr)
        assert np.max(np.abs(enc - expect)) <= 3, i
        assert legs[-1] < stewart.LEG_MIN_M and enc[-1] < -2 * cpr
        # index: one pulse per turn crossed, all at the same count modulo cpr
        seq = np.array([r[3][i] for r in sim.rec])
        th0, th1 = stroke0 / k, (legs[-1] - stewart.LEG_NEUTRAL_M) / k
        idx = sim.truth.index_angle_rad[i]
        crossed = math.floor((th0 - idx) / (2 * math.pi)) - math.floor((th1 - idx) / (2 * math.pi))
        assert seq[-1] == crossed and crossed >= 2
        caps = {r[4][i] % cpr for r in sim.rec if r[3][i] > 0}
        assert caps == {truth["index_count_mod_cpr"][i]}
        # home switch: on below -90 mm (+-0.05 mm, plus one chunk of motion)
        din = np.array([r[5][i] for r in sim.rec])
        j = int(np.argmax(din & plant.SD_DIN_HOME))
        assert not (din[:j] & plant.SD_DIN_HOME).any() and (din[j:] & plant.SD_DIN_HOME).all()
        v = abs(legs[j] - legs[j - 1])
        assert abs((legs[j] - stewart.LEG_NEUTRAL_M) * 1e3 + 90.0) <= 0.05 + v * 1e3 + 1e-6, i


# ---- rotor offset and current sensing, closed loop ---------------------------------------

def test_rotor_offset_and_current_sensing_in_closed_loop(libs):
    """Closed loop on the regular sea: with each drive told its rotor offset (what
    commissioning stores) the non-ideal plant compensates like the ideal one; the
    current-sensor errors (calibrated at every enable, gains not) cost a little; an
    unknown rotor offset is identified by the drive's alignment in the pre-roll."""
    from stilldeck_emu.scenarios import make_scenario

    def run(pc, tell=True):
        sim = _sim(make_scenario("regular", seed=2), None, pc, seed=2, chunk_s=None)
        from stilldeck_emu.sim import DirectSetpoints
        sim.setpoint_source = DirectSetpoints(seed=2)
        if tell:
            _tell_drives_the_rotor_offsets(sim)
        return sim.run(3.0, progress=False).to_json()

    ideal = run(PlantConfig.preset("ideal"))
    offset_only = run(PlantConfig.preset("nonideal", powerup_stroke=False, current_sensor=False))
    sensing = run(PlantConfig.preset("nonideal", powerup_stroke=False, elec_offset=False))
    unknown = run(PlantConfig.preset("nonideal", powerup_stroke=False, current_sensor=False), tell=False)
    for r in (ideal, offset_only, sensing):
        assert r["faults"] == [0] * 6, r
    for key in ("heave_mm", "roll_deg", "pitch_deg"):
        assert offset_only["rmse"][key] == pytest.approx(ideal["rmse"][key], rel=0.02), key
        assert ideal["rmse"][key] * 0.95 < sensing["rmse"][key] < ideal["rmse"][key] * 1.25, key
    assert unknown["faults"] == [0] * 6, unknown
    for key in ("heave_mm", "roll_deg", "pitch_deg"):
        assert unknown["rmse"][key] == pytest.approx(ideal["rmse"][key], rel=0.05), key
    assert offset_only["regime"] == "nonideal (modified: current_sensor, powerup_stroke)"


# ---- brakes ----------------------------------------------------------------------------

def test_brakes_hold_an_unpowered_platform_on_a_moving_deck(libs):
    """From power-up (random strokes), drives off: every brake holds its leg; the top
    rides the deck rigidly."""
    sim = _sim(Deck(1.0), Off(), PlantConfig.preset("nonideal"))
    res = sim.run(2.0, progress=False)
    legs0 = sim.truth.powerup_stroke_m * 1e3 + stewart.LEG_NEUTRAL_M * 1e3
    assert np.max(np.abs(res.legs_mm - legs0)) < 0.002                # 2 um
    assert all(sim.state.brake_closed[i] and sim.state.brake_stuck[i] for i in range(6))
    assert np.ptp(res.top[:, 0]) > 40                                   # heave 30 mm amplitude rides along
    assert np.all(np.abs(np.array(list(sim.state.brake_nm))) < sim.truth.brake_hold_nm)


def test_brake_release_and_engage_delays(libs):
    """The drives enable at t = 0 and sequence their brakes (brake_source "drive"):
    current-sensor calibration with the brake closed, then the coil on; each brake opens
    its release delay (40 ms +-10 %, seeded) after the coil. Leg 1 disabled at 0.5 s:
    coil off at once, the loops hold while the brake closes (20 ms), the bridge goes off
    only after it: the leg never coasts, then the brake holds it."""
    def disable1(sim):
        sim.fw[1].sd_drive_enable(sim.drives[0], False)

    def rec(sim, t):
        st = sim.state
        return (t, [st.brake_closed[i] for i in range(6)], st.pwm_on[0], [st.coil[i] for i in range(6)],
                st.leg_m[0])
    sim = _sim(Deck(0.0), Hold({0.5: disable1}), PlantConfig.preset("nonideal", **COPES), record=rec)
    assert sim.brake_source == "drive"
    sim.run(0.7, progress=False)
    t = np.array([r[0] for r in sim.rec])
    closed = np.array([r[1] for r in sim.rec])
    coil = np.array([r[3] for r in sim.rec])
    pwm = np.array([r[2] for r in sim.rec])
    for i in range(6):
        t_coil = t[np.argmax(coil[:, i] == 1)]
        t_open = t[np.argmax(closed[:, i] == 0)]
        assert 0.01 < t_coil < 0.1, i                                     # after the calibration
        assert t_open - t_coil == pytest.approx(sim.truth.brake_release_s[i], abs=0.0021), i
        assert closed[t < t_coil, i].all(), i
    j = int(np.argmax((t > 0.5) & (closed[:, 0] == 1)))
    assert t[j] == pytest.approx(0.5 + 0.020, abs=0.0021)
    assert not coil[(t > 0.502), 0].any()                                # coil off at the disable
    assert pwm[(t > 0.5) & (t <= t[j])].all()                            # powered until the brake holds
    assert not pwm[t > 0.5 + 0.045].any()                                # then off (engage time 40 ms)
    leg = np.array([r[4] for r in sim.rec])
    assert np.ptp(leg[j + 1:]) < 2e-6                                      # the brake holds it


def test_brake_source_pwm_is_the_legacy_coil(libs):
    """brake_source "pwm" (a drive without a brake output: the coil follows
    pwm_enable): the brakes open when the bridges come on, whatever the firmware's
    brake output says."""
    sim = _sim(Deck(0.0), Hold(), PlantConfig.preset("nonideal", brake_source="pwm", **COPES))
    sim.run(0.3, progress=False)
    assert sim.brake_source == "pwm"
    assert all(not sim.state.brake_closed[i] and sim.state.pwm_on[i] for i in range(6))


def test_brake_slips_beyond_its_holding_torque(libs):
    """Drives off, still deck: brakes rated below the legs' gravity load slip (at their
    holding torque) and the platform sinks; the default brakes hold it."""
    weak = PlantConfig.preset("nonideal", brake_hold_x_rated=0.02 / 2.4, powerup_strokes_mm=(0.0,) * 6)
    sim = _sim(Deck(0.0), Off(), weak)
    res = sim.run(1.0, progress=False)
    assert np.all(res.legs_mm[-1] < stewart.LEG_NEUTRAL_M * 1e3 - 1.0)           # sank by > 1 mm
    assert np.allclose(np.abs(list(sim.state.brake_nm)), 0.02, rtol=1e-9)
    strong = _sim(Deck(0.0), Off(), PlantConfig.preset("nonideal", powerup_strokes_mm=(0.0,) * 6))
    res = strong.run(1.0, progress=False)
    assert np.max(np.abs(res.legs_mm - stewart.LEG_NEUTRAL_M * 1e3)) < 0.002


def test_platform_moves_with_the_free_legs_while_the_others_are_braked(libs):
    """Legs 1-3 coasting (coil on, bridge off), legs 4-6 braked, moving deck: the braked
    legs keep their length, the free ones are backdriven and the top moves."""
    sim = _sim(Deck(1.0), Off(), PlantConfig.preset("nonideal", brake_release_ms=1.0, brake_source="drive"))
    sim.start_kernel(0.0)
    hffi, _ = sim.hil
    duty = np.zeros((6, 3), np.uint16)
    en = np.array([2, 2, 2, 0, 0, 0], np.uint8)
    l0 = np.array(list(sim.state.leg_m))
    pose0 = np.array(list(sim.state.pose))
    for _ in range(100):
        sim._ensure_deck(sim.state.t_s + 0.005)
        sim._run_ticks(100, None, 0, sim._deck_table, 1.0 / sim.cfg.deck_hz,
                       duty_in=hffi.cast("uint16_t *", hffi.from_buffer(duty)),
                       enable_in=hffi.cast("uint8_t *", hffi.from_buffer(en)))
    l1 = np.array(list(sim.state.leg_m))
    assert np.max(np.abs(l1[3:] - l0[3:])) < 2e-6
    assert np.min(np.abs(l1[:3] - l0[:3])) > 0.5e-3
    rel = np.array(list(sim.state.pose)) - pose0
    assert np.linalg.norm(rel[:3]) > 1e-3


# ---- gate driver, stalled interrupt, power ---------------------------------------------------

def _rec_leg(i):
    def rec(sim, t):
        st = sim.state
        s = _signals(sim, i + 1)
        return (t, st.din[i], st.pwm_on[i], st.iq_a[i], s.enabled, s.tick_count,
                [st.duty_held[3 * i + c] for c in range(3)], st.brake_closed[i], st.coil[i], st.enc_count[i],
                st.leg_m[i])
    return rec


def test_gate_driver_fault_turns_the_bridge_off_and_sets_the_break_input(libs):
    from stilldeck_emu.sim import PlantEvent
    pc = PlantConfig.preset("nonideal", **COPES)
    sim = _sim(Deck(1.0), Hold(), pc, record=_rec_leg(1),
               events=[PlantEvent(0.3, "gate_fault", 2), PlantEvent(0.5, "gate_fault", 2, {"on": False})])
    sim.run(0.6, progress=False)
    before = [r for r in sim.rec if 0.1 < r[0] < 0.3]
    during = [r for r in sim.rec if 0.3 < r[0] < 0.5]
    after = [r for r in sim.rec if r[0] > 0.5]
    assert all(r[1] == 0 and r[2] == 1 and r[3] != 0 for r in before)
    # the plant turned the bridge off; the drive sees the break input and latches
    # SD_FAULT_BREAK: disabled, brake coil off (the brake holds the leg)
    assert all(r[1] == plant.SD_DIN_BREAK and r[2] == 0 and r[3] == 0 for r in during)
    late = [r for r in during if r[0] > 0.31]
    assert all(r[4] == 0 and r[8] == 0 for r in late) and all(r[7] for r in late if r[0] > 0.35)
    ffi, lib = sim.fw
    assert lib.sd_drive_faults(sim.drives[1]) & lib.SD_FAULT_BREAK
    # the input gone, the fault stays latched (a fault reset is needed): still off
    assert all(r[1] == 0 and r[2] == 0 for r in after)


def test_stalled_current_loop_keeps_the_pwm_duties(libs):
    """Leg 3's current-loop interrupt stalls at 0.3 s: the drive is not ticked, the PWM
    keeps its duties (the held voltage vector drives current), the brake coil drops
    (contracts section 1) so the brake engages after 20 ms; at 0.4 s it runs again."""
    from stilldeck_emu.sim import PlantEvent
    sim = _sim(Deck(1.0), Hold(), PlantConfig.preset("nonideal", **COPES), record=_rec_leg(2),
               events=[PlantEvent(0.3, "stall", 3), PlantEvent(0.4, "stall", 3, {"on": False})])
    sim.run(0.5, progress=False)
    during = [r for r in sim.rec if 0.3 < r[0] < 0.4]
    ticks = [r[5] for r in during]
    assert len(set(ticks)) == 1                                            # the drive is not ticked
    assert len({tuple(r[6]) for r in during}) == 1 and all(r[2] == 1 for r in during)   # duties held, bridge on
    assert any(abs(r[3]) > 0.01 for r in during)                           # the held voltage drives current
    assert all(r[8] == 0 for r in during)                                   # coil off: not ticked
    assert next(r[0] for r in during if r[7] == 1) == pytest.approx(0.320, abs=0.0011)
    after = [r for r in sim.rec if r[0] > 0.41]
    assert after[-1][5] > ticks[0] + 1000                                   # ticked again


def test_drive_power_loss_and_return(libs):
    """Leg 4's drive loses power at 0.3 s: not ticked, bridge off, coil off (the brake
    engages after 20 ms); power back at 0.5 s: the drive starts from reset, its counter
    at 0 where the leg stands, the brake stays closed."""
    from stilldeck_emu.sim import PlantEvent
    powered = []
    sim = _sim(Deck(1.0), Hold(), PlantConfig.preset("nonideal", **COPES), record=_rec_leg(3),
               events=[PlantEvent(0.3, "power", 4), PlantEvent(0.5, "power", 4, {"on": True})])
    sim.power_listeners.append(lambda leg, on: powered.append((leg, on)))
    sim.run(0.6, progress=False)
    assert powered == [(4, False), (4, True)]
    off = [r for r in sim.rec if 0.3 < r[0] < 0.5]
    assert len({r[5] for r in off}) == 1 and all(r[2] == 0 and r[8] == 0 for r in off)
    closed_at = next(r[0] for r in off if r[7] == 1)
    assert closed_at == pytest.approx(0.320, abs=0.0011)
    back = [r for r in sim.rec if r[0] > 0.5]
    assert back[0][5] <= 20 + 1 and back[0][4] == 0                         # fresh from reset, disabled
    assert abs(np.int32(np.uint32(back[0][9]))) <= 1                        # counter restarted at 0
    assert all(r[7] == 1 for r in back)


def test_power_loss_silences_the_canopen_node(libs):
    """Over the emulated bus: an SDO request to node 2 is answered before its power loss,
    not while it is off, and after power returns the node boots again (boot-up frame)."""
    from stilldeck_emu.canbus import CanBus, CanFrame
    from stilldeck_emu.sim import PlantEvent, SimConfig, Simulation
    from stilldeck_emu.via_can import FirmwareNodes
    from stilldeck_emu import fw
    bus = CanBus(1_000_000, "lockstep", seed=0)
    nodes = FirmwareNodes(bus, fw.load())
    seen = []
    tester = bus.attach("tester", lambda fr, t: seen.append((round(t, 4), fr.can_id, bytes(fr.data))))

    class Bus:
        def start(self, sim):
            sim.power_listeners.append(nodes.set_powered)

        def step(self, sim, t):
            if abs(t * 10 - round(t * 10)) < 1e-9:                         # every 100 ms: read 0x1000
                tester.send(CanFrame(0x602, bytes([0x40, 0x00, 0x10, 0, 0, 0, 0, 0])), t)
            bus.advance_to(t)
            nodes.process(t)

    cfg = SimConfig(plant=PlantConfig.preset("nonideal", **COPES), chunk_s=0.001,
                    events=[PlantEvent(0.25, "power", 2), PlantEvent(0.55, "power", 2, {"on": True})])
    Simulation(Deck(0.0), "pid", seed=0, config=cfg, drive_factory=nodes.drive_factory,
               setpoint_source=Bus()).run(0.8, progress=False)
    sdo = [t for t, cid, _ in seen if cid == 0x582]
    assert any(t < 0.25 for t in sdo) and not any(0.26 < t < 0.55 for t in sdo) and any(t > 0.6 for t in sdo)
    boot = [t for t, cid, d in seen if cid == 0x702 and d == b"\x00"]
    assert any(0.55 <= t < 0.6 for t in boot)


# ---- encoder failures ---------------------------------------------------------------------------

def test_encoder_failures_frozen_jumping_and_a_single_jump(libs):
    from stilldeck_emu.sim import PlantEvent
    strokes = (-30.0, -30.0, -30.0, 0.0, 0.0, 0.0)
    ev = [PlantEvent(0.2, "encoder", 1, {"mode": "frozen"}),
          PlantEvent(0.2, "encoder", 2, {"mode": "jumping", "prob": 0.002, "counts": 40}),
          PlantEvent(0.2, "encoder", 3, {"jump": 1000})]

    def rec(sim, t):
        st, p = sim.state, sim.params
        true = [plant.encoder_raw(st.theta_rad[i], st.enc_origin_rad[i], p.encoder_dir[i], 0.0,
                                  sim.truth.encoder_cpr) for i in range(3)]
        return t, [st.enc_count[i] for i in range(3)], true, [st.enc_err_counts[i] for i in range(3)]
    sim = _sim(Deck(0.0), Off(), PlantConfig.preset("nonideal", brakes=False, powerup_strokes_mm=strokes),
               record=rec, events=ev)
    sim.run(0.6, progress=False)
    late = [r for r in sim.rec if r[0] > 0.21]
    diff = np.array([[np.int32(np.uint32((r[1][i] - r[2][i]) & 0xFFFFFFFF)) for i in range(3)] for r in late])
    assert len({r[1][0] for r in late}) == 1 and len({r[2][0] for r in late}) > 10   # frozen while the leg moves
    err2 = np.array([r[3][1] for r in late])
    assert err2[-1] != 0 and np.all(np.abs(np.diff(err2)) <= 40) and len(set(err2)) > 3
    # (the counter was sampled a tick before the recorded angle: ~2 counts of motion)
    assert np.max(np.abs(diff[:, 1] - err2)) <= 3
    assert np.max(np.abs(diff[:, 2] - 1000)) <= 3
    early = [r for r in sim.rec if r[0] < 0.2]
    assert all(abs(np.int32(np.uint32((r[1][i] - r[2][i]) & 0xFFFFFFFF))) <= 3 for r in early for i in range(3))


# ---- DC bus -------------------------------------------------------------------------------------

def test_dc_bus_stiff_by_default_dip_and_regeneration(libs):
    from stilldeck_emu.scenarios import make_scenario
    from stilldeck_emu.sim import DirectSetpoints, PlantEvent

    def vrec(sim, t):
        return t, sim.state.vbus_v, _signals(sim, 1).vbus_mv
    stiff = _sim(Deck(0.0), Hold(), PlantConfig.preset("nonideal", **COPES), record=vrec)
    stiff.run(0.2, progress=False)
    assert {r[1] for r in stiff.rec} == {310.0}
    assert abs(stiff.rec[-1][2] - 310000) < 200
    # a supply dip to 180 V behind 0.5 ohm and 10 mF: behind a diode front end the DC link
    # holds up (the holding drives draw little); with a supply that also sinks current the
    # bus follows with RC = 5 ms and the drives trip on bus under-voltage
    dip = dict(bus_c_f=10e-3, bus_r_ohm=0.5, **COPES)
    held = _sim(Deck(0.0), Hold(), PlantConfig.preset("nonideal", **dip), record=vrec,
                events=[PlantEvent(0.1, "supply", None, {"v": 180.0})])
    res = held.run(0.2, progress=False)
    assert held.rec[-1][1] > 300.0 and not any(res.faults)
    sim = _sim(Deck(0.0), Hold(), PlantConfig.preset("nonideal", bus_rectifier=False, **dip), record=vrec,
               events=[PlantEvent(0.1, "supply", None, {"v": 180.0})])
    res = sim.run(0.2, progress=False)
    v = {round(r[0], 4): r[1] for r in sim.rec}
    assert v[0.1] == pytest.approx(310.0, abs=0.5)
    assert v[0.105] == pytest.approx(180 + 130 * math.exp(-1.0), abs=2.0)
    assert v[0.2] == pytest.approx(180.0, abs=1.0)
    assert all(f & 32 for f in res.faults)                                  # vbus_under
    # regeneration into a small DC link (10 uF, diode front end): the bus rises well
    # above the supply on the regular sea, and a drive whose limit is 330 V trips
    sim = _sim(make_scenario("regular", seed=0), None,
               PlantConfig.preset("nonideal", bus_c_f=10e-6, bus_r_ohm=0.5, **COPES), seed=0, record=vrec)
    sim.setpoint_source = DirectSetpoints(seed=0)
    sim.run(4.0, progress=False)
    vmax = max(r[1] for r in sim.rec)
    assert vmax > 330.0
    sim = _sim(make_scenario("regular", seed=0), None,
               PlantConfig.preset("nonideal", bus_c_f=10e-6, bus_r_ohm=0.5, **COPES), seed=0, chunk_s=None,
               config_overrides={"vbus_max_mv": 330000})
    sim.setpoint_source = DirectSetpoints(seed=0)
    res = sim.run(4.0, progress=False)
    assert any(f & 16 for f in res.faults)                                  # vbus_over


# ---- events and bad input -------------------------------------------------------------------------

def test_events_apply_at_their_platform_step_and_bad_input_is_refused(libs):
    from stilldeck_emu.sim import PlantEvent, SimConfig, Simulation
    got = []

    class Probe(Off):
        def step(self, sim, t):
            pass
    sim = _sim(Deck(0.0), Probe(), PlantConfig.preset("nonideal"), events=[PlantEvent(0.2503, "gate_fault", 5)],
               record=lambda sim, t: (round(t, 4), sim.state.din[4] & plant.SD_DIN_BREAK, sim.state.t_s))
    sim.run(0.3, progress=False)
    d = dict((r[0], r[1]) for r in sim.rec)
    assert d[0.25] == 0 and d[0.251] == plant.SD_DIN_BREAK
    for bad in (PlantEvent(0.1, "meteor", 1), PlantEvent(0.1, "stall", 0), PlantEvent(0.1, "stall", 7),
                PlantEvent(float("nan"), "stall", 1)):
        with pytest.raises(ValueError):
            Simulation(Deck(), "pid", config=SimConfig(events=[bad]), setpoint_source=Off())
    with pytest.raises(ValueError, match="plant regime"):
        PlantConfig.preset("perfect")
    for kw in (dict(brake_source="magic"), dict(powerup_range_mm=(-120, 0)), dict(adc_offsets=(1.0,) * 5),
               dict(powerup_strokes_mm=(0, 0, 0, 0, 0, 150)), dict(bus_c_f=-1.0)):
        with pytest.raises(ValueError):
            Simulation(Deck(), "pid", config=SimConfig(plant=PlantConfig.preset("nonideal", **kw)),
                       setpoint_source=Off())
    with pytest.raises(ValueError, match="encoder fault mode"):
        sim2 = _sim(Deck(0.0), Off())
        sim2.start_kernel(0.0)
        sim2.inject_encoder_fault(1, mode="wobbly")


# ---- the platform never leaves its branch (issue 10) ----------------------------------------------------

def test_a_sea_beyond_the_stroke_stops_with_a_clear_error_not_impossible_angles(libs):
    """The issue's case (ideal plant: no brakes): a sea far beyond the stroke trips
    every drive, the legs coast and the platform slides towards a singularity. The run
    stops where a joint leaves its cone, with the reason; the angles reported up to there
    are ones the mechanism can take (before the fix: roll 152 deg, pitch 86 deg)."""
    from stilldeck_emu.scenarios import make_scenario
    from stilldeck_emu.sim import PlantError, SimConfig, Simulation
    sim = Simulation(make_scenario("irregular", seed=0, hs=6.0, tp=9.0), "pid", seed=0,
                     config=SimConfig(plant=PlantConfig.preset("ideal")))
    sim.setpoint_source.envelope_policy = "off"        # no workspace limiter: the wish into the end stops
    with pytest.raises(PlantError) as e:
        sim.run(35.0, progress=False)
    err = e.value
    assert err.code == stewart.ERR_JOINT and 25.0 < err.t_s < 35.0
    assert "joint" in str(err) and "coasting" in str(err) and "stroke_limit" in str(err)
    top = err.result.top
    assert len(top) > 20000 and np.max(np.abs(top[:, 1:])) < 30.0
    # with holding brakes the same sea: the first leg that trips stops every leg
    # together (the coordinated stop), and the platform is left braked where it stopped
    sim = Simulation(make_scenario("irregular", seed=0, hs=6.0, tp=9.0), "pid", seed=0,
                     config=SimConfig(plant=PlantConfig.preset("nonideal", **COPES)))
    sim.setpoint_source.envelope_policy = "off"
    res = sim.run(35.0, progress=False)
    src = sim.setpoint_source
    assert any(res.faults) and src.stop_t is not None and set(src.stop_legs) <= {i + 1 for i, f in enumerate(res.faults) if f}
    assert all(sim.state.brake_closed[i] for i in range(6))
    assert np.all(res.legs_mm > stewart.LEG_MIN_M * 1e3 - 10) and np.all(res.legs_mm < stewart.LEG_MAX_M * 1e3 + 10)
    assert np.max(np.abs(res.top[:, 1:])) < 30.0
    legs_end = res.legs_mm[-2000:]
    assert np.ptp(legs_end, axis=0).max() < 0.01                            # held for the last 2 s


# ---- serve and the via-can pre-roll with brakes ------------------------------------------------------------

def test_via_can_preroll_runs_the_physics_with_brakes(libs):
    from stilldeck_emu import via_can
    from stilldeck_emu.scenarios import make_scenario
    from stilldeck_emu.sim import SimConfig
    seen = {}
    cfg = SimConfig(plant=PlantConfig.preset("nonideal", **COPES))
    orig = via_can.CanLoop.start

    def start(self, sim):
        seen["t0"] = sim.state.t_s
        orig(self, sim)
        seen["t1"] = sim.state.t_s
        seen["closed_at_0"] = [sim.state.brake_closed[i] for i in range(6)]
    via_can.CanLoop.start = start
    try:
        res, summary = via_can.run(make_scenario("regular", seed=0), "pid", seed=0, duration_s=2.5,
                                   sim_config=cfg, progress=False)
    finally:
        via_can.CanLoop.start = orig
    assert seen["t0"] == pytest.approx(-via_can.PREROLL_S) and seen["t1"] == pytest.approx(0.0, abs=1e-9)
    assert seen["closed_at_0"] == [0] * 6              # enabled in the pre-roll: brakes released by t = 0
    d = res.to_json()
    assert d["faults"] == [0] * 6 and d["regime"].startswith("nonideal")
    assert d["rmse"]["heave_mm"] < d["uncompensated_rmse"]["heave_mm"] / 20


def test_serve_runs_the_physics_from_power_up_with_brakes(libs):
    from stilldeck_emu.serve import serve
    res = serve("virtual", "k1a-serve-test", duration_s=0.6, quiet=True, rt_priority=False,
                plant=PlantConfig.preset("nonideal"))
    assert res["regime"] == "nonideal" and res["plant_error"] is None
    assert res["sim_s"] == pytest.approx(0.6)
    assert all(w["enabled_fraction"] == 0.0 for w in res["windows"])     # no master: the brakes hold
