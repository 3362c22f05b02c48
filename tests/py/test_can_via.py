"""Compensation over CAN: lockstep (stilldeck-emu run --via-can) against the
direct-call path, the bus budget, supervision by the master, and the real-time
path (stilldeck-emu serve + stilldeck compensate in two processes over
udp_multicast)."""
import json
import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from host_helpers import validate
from stilldeck_emu.plant import PlantConfig

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PY = sys.executable


def _fw_ready():
    try:
        from stilldeck_emu import fw, kernel
        _, lib = fw.load()
        kernel.load()
        return hasattr(lib, "sd_node_init")
    except Exception:
        return False


pytestmark = [pytest.mark.timeout(180),
              pytest.mark.skipif(not _fw_ready(), reason="firmware host library with the CANopen node not built")]


def _ideal():
    """The ideal plant (no homing pre-roll): for the tests about the bus and the master."""
    from stilldeck_emu.sim import SimConfig
    return SimConfig(plant=PlantConfig.preset("ideal"))


@pytest.fixture(scope="module")
def regular_runs():
    """Direct and over CAN on the default (non-ideal) plant: the drives home in
    the pre-roll, by direct call and over the bus (stilldeck.commission.home_all)."""
    from stilldeck_emu import scenarios, via_can
    from stilldeck_emu.sim import Simulation
    scen = scenarios.make_scenario("regular")
    direct = Simulation(scen, "pid").run(3.0, progress=False).to_json()
    res, summary = via_can.run(scenarios.make_scenario("regular"), "pid", duration_s=3.0, progress=False)
    return direct, res.to_json(), summary


def test_over_can_close_to_direct(regular_runs):
    direct, can_run, _ = regular_runs
    for k in ("heave_mm", "roll_deg", "pitch_deg"):
        d, c, u = direct["rmse"][k], can_run["rmse"][k], can_run["uncompensated_rmse"][k]
        assert c < u / 20, (k, c, u)                 # compensation works through the bus
        assert abs(c - d) <= 0.25 * d + 0.02 * (1 if k == "heave_mm" else 0.01), (k, c, d)


def test_bus_budget_and_latency(regular_runs):
    _, _, s = regular_runs
    assert 0.2 < s["bus_load"] <= 0.5 and s["bus_load_max_100ms"] <= 0.5
    assert s["can"]["error_frames"] == 0 and s["can"]["lost_frames"] == 0
    assert s["can"]["master"]["overruns"] == 0 and s["can"]["master"]["mru_lost"] == 0
    # sample -> SYNC that latches the target: one cycle plus the drives' 1 ms chunk, plus the sample age
    assert 5.0 <= s["latency_ms"] <= 11.0
    assert s["latency_to_reference_ms"] == pytest.approx(s["latency_ms"] + 5.0)
    assert 0.05 < s["mru_to_master_ms"] < 1.0


def test_cli_run_via_can_json():
    p = subprocess.run([PY, "-m", "stilldeck_emu.cli", "run", "--scenario", "irregular", "--controller", "bppid",
                        "--duration", "2", "--via-can", "--json", "--ideal-plant"], capture_output=True, text=True,
                       timeout=150,
                       cwd=ROOT)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    for key in ("scenario", "controller", "seed", "duration_s", "wall_s", "realtime_factor", "rmse", "max_abs",
                "uncompensated_rmse", "bus_load", "latency_ms"):
        assert key in d
    assert d["controller"] == "bppid" and d["bus_load"] <= 0.5


def test_compensate_without_drives_says_no_node():
    port = 48000 + random.randrange(1000)
    p = subprocess.run([PY, "-m", "stilldeck.cli", "-i", "udp_multicast", "--port", str(port), "--timeout", "0.3",
                        "compensate", "--duration", "1"], capture_output=True, text=True, timeout=30, cwd=ROOT)
    assert p.returncode == 4, p.stderr
    assert "no answer from node(s) 1, 2, 3, 4, 5, 6" in p.stderr


def _lockstep_with_event(action, t_event=1.0):
    """A lockstep run over CAN whose bus gets action(loop) at t_event."""
    from stilldeck_emu import scenarios, via_can
    from stilldeck_emu.sim import Simulation, SimConfig
    scen = scenarios.make_scenario("regular")
    loop = via_can.CanLoop(scen, chunk_s=0.001)
    cfg = SimConfig(plant=PlantConfig.preset("ideal"))     # about the bus, not the plant
    cfg.chunk_s = 0.001

    class Breaker:
        def start(self, sim):
            loop.start(sim)

        def step(self, sim, t):
            if abs(t - t_event) < 1e-9:
                action(loop)
            loop.step(sim, t)

    sim = Simulation(scen, "pid", config=cfg, drive_factory=loop.nodes.drive_factory, setpoint_source=Breaker(),
                     fw=loop.fw)
    return loop, sim


def test_drive_lost_from_bus_stops_with_a_clear_error():
    """A drive going bus-off mid-run: the master sees its heartbeat and TPDO stop."""
    loop, sim = _lockstep_with_event(lambda lp: lp.bus.force_bus_off("drive3", auto_recover=False))
    with pytest.raises(RuntimeError, match="node 3 (sends no TPDO1|heartbeat lost)"):
        sim.run(5.0, progress=False)      # detection, coordinated stop, then the hand-back (its SDOs to the lost node time out: ~3 s)
    # the others were quick-stopped
    assert loop.master.state == "fault"


@pytest.mark.timeout(400)
def test_realtime_serve_and_compensate_hold_the_platform_still():
    """serve's default plant (non-ideal: the legs anywhere at power-up): compensate
    refuses drives that are not homed, naming `stilldeck home`; `stilldeck home`
    homes the six legs together and brings them to mid-stroke; then compensate
    holds the platform still."""
    port = 45000 + random.randrange(3000)
    serve = subprocess.Popen([PY, "-m", "stilldeck_emu.cli", "serve", "-i", "udp_multicast", "--port", str(port),
                              "--duration", "200", "--scenario", "regular"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        # the master starts once serve listens (its first stderr line): frames sent
        # before that would be lost, and serve's start-up takes seconds on a loaded machine
        early = []
        while not (early and early[-1].startswith("serve:")):
            line = serve.stderr.readline()
            assert line, "serve ended before serving: " + "".join(early)
            early.append(line)
        time.sleep(0.3)
        bus = [PY, "-m", "stilldeck.cli", "-i", "udp_multicast", "--port", str(port)]
        refused = subprocess.run(bus + ["compensate", "--duration", "1"], capture_output=True, text=True,
                                 timeout=60, cwd=ROOT)
        assert refused.returncode == 5 and "not homed" in refused.stderr and "stilldeck home" in refused.stderr, \
            refused.stderr
        homed = subprocess.run(bus + ["--json", "home"], capture_output=True, text=True, timeout=150, cwd=ROOT)
        assert homed.returncode == 0, homed.stderr
        hres = validate(homed.stdout, "home")
        assert all(abs(r["position_um"]) < 1000 and r["home_count_repeat"] in (-1, 0, 1) for r in hres["nodes"]), hres
        comp = subprocess.Popen([PY, "-m", "stilldeck.cli", "-i", "udp_multicast", "--port", str(port), "--json",
                                 "compensate", "--ramp-s", "0.5", "--settle-s", "0.3", "--max-s", "30"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        time.sleep(3.5)
        # watch the running master's PDOs from a third process (once it cycles: its
        # start-up takes longer on a loaded machine)
        for _ in range(20):
            mon = subprocess.run([PY, "-m", "stilldeck.cli", "-i", "udp_multicast", "--port", str(port), "--json",
                                  "monitor", "--passive", "--count", "2", "--period", "0.3"],
                                 capture_output=True, text=True, timeout=30, cwd=ROOT)
            if mon.returncode == 0 or comp.poll() is not None:
                break
            time.sleep(0.5)
        time.sleep(3.0)
        comp.send_signal(signal.SIGINT)              # Ctrl-C: ramp out, settle at neutral, switch off
        comp_out, comp_err = comp.communicate(timeout=40)
        time.sleep(0.5)
    finally:
        serve.terminate()
        out, err = serve.communicate(timeout=20)
    assert comp.returncode == 130, comp_err               # Ctrl-C: ramped out, handed back, then 128 + SIGINT
    stats = json.loads(comp_out)
    assert mon.returncode == 0, mon.stderr
    legs = json.loads(mon.stdout.splitlines()[-1])["legs"]
    assert [leg["state"] for leg in legs] == ["OPERATION ENABLED"] * 6, legs
    assert all(abs(leg["position_um"]) < 100_000 for leg in legs)     # the host tool's JSON: drive units
    assert stats["state"] == "done" and stats["cycles"] > 500     # no --duration: done only via Ctrl-C
    summary = json.loads(out)
    win = [w for w in summary["windows"] if w["enabled_fraction"] == 1.0 and w["rms_heave_mm"] is not None]
    assert len(win) >= 3, summary["windows"]
    best = sorted(win, key=lambda w: w["rms_heave_mm"])[:3]     # the windows with full compensation
    for w in best:
        assert w["rms_heave_mm"] < w["uncomp_heave_mm"] / 10, w
        assert w["rms_roll_deg"] < w["uncomp_roll_deg"] / 5, w
        assert w["rms_pitch_deg"] < w["uncomp_pitch_deg"] / 5, w
    # how well serve kept real time is measured and printed (make hosttool-rt), not asserted
    print("serve pacing:", summary["pacer"], "cpu per sim s", summary["cpu_per_sim_s"], summary["scheduling"])
    print("residual windows:", [(w["t_s"], w["rms_heave_mm"], w["rms_roll_deg"]) for w in win])
    print("serve compute per 1 ms chunk, windows with every drive enabled (ms):",
          [w["compute_ms"] for w in win], "mean", summary["chunk_compute_mean_ms"])


def test_lockstep_deterministic_and_robust_to_injected_faults():
    import random as _random
    from stilldeck_emu import scenarios, via_can
    clean = via_can.run(scenarios.make_scenario("regular"), "pid", sim_config=_ideal(), duration_s=3.0,
                        progress=False)[0].to_json()
    again, s_again = via_can.run(scenarios.make_scenario("regular"), "pid", sim_config=_ideal(), duration_s=3.0,
                                 progress=False)
    assert again.to_json()["rmse"] == clean["rmse"]                 # same seed, same numbers
    rng = _random.Random(3)
    res, s = via_can.run(scenarios.make_scenario("regular"), "pid", sim_config=_ideal(), duration_s=3.0,
                         progress=False,
                         loss=lambda fr, who: fr.can_id != 0x080 and rng.random() < 0.01, errors=0.01)
    d = res.to_json()
    assert s["can"]["lost_frames"] > 30 and s["can"]["error_frames"] > 30
    assert s["bus_load"] > s_again["bus_load"]                      # error frames + retransmissions
    assert s["can"]["master"]["mru_lost"] > 0
    # 1 % loss (a lost RPDO leaves a leg on its previous target for a cycle)
    # stays far below the uncompensated motion and within 2x of the clean run
    for k in ("heave_mm", "roll_deg", "pitch_deg"):
        assert d["rmse"][k] < 2.0 * clean["rmse"][k] + 0.02, (k, d["rmse"][k], clean["rmse"][k])


def _lose_syncs(first, count):
    n = {"sync": 0}

    def rule(fr, who):
        if fr.can_id != 0x080:
            return False
        n["sync"] += 1
        return first <= n["sync"] < first + count
    return rule


def test_lost_syncs_ride_through_until_five_in_a_row():
    """One or four SYNCs lost at ~1 s are ridden through: the drives go on
    along their last CSP segment and pick the stream up again, the run ends
    normally. Five in a row (> 5.5 cycles of 0x1006, which the master sets in
    lockstep) trip the drives' SYNC supervision: each stops the synchronised
    way, EMCY 0x8100 (SYNC loss, not the heartbeat's 0x8130); the master sees
    it in its EMCY or the next TPDO1, whichever comes first, and stops with
    that reason."""
    from stilldeck_emu import scenarios, via_can
    clean, _ = via_can.run(scenarios.make_scenario("regular"), "pid", sim_config=_ideal(), duration_s=2.0,
                           progress=False)
    for count in (1, 4):
        res, s = via_can.run(scenarios.make_scenario("regular"), "pid", sim_config=_ideal(), duration_s=2.0,
                             progress=False,
                             loss=_lose_syncs(200, count))
        assert s["can"]["lost_frames"] == count
        for k in ("heave_mm", "roll_deg", "pitch_deg"):
            assert res.to_json()["rmse"][k] < 2.0 * clean.to_json()["rmse"][k] + 0.02, (count, k)
    with pytest.raises(RuntimeError, match="(left OPERATION ENABLED: QUICK STOP ACTIVE.*|sent )EMCY 0x8100"):
        via_can.run(scenarios.make_scenario("regular"), "pid", sim_config=_ideal(), duration_s=2.0,
                             progress=False,
                    loss=_lose_syncs(200, 5))


def test_short_bus_off_reaches_canopen_and_the_other_drives():
    """A drive bus-off for 1.4 ms (automatic recovery) mid-run: its node learns
    it from the controller's state (sd_node_can_status), stops the
    synchronised way (0x6007 = 3) and, back on the bus, sends EMCY 0x8140; the
    other five drives consume it (0x1028) and the master stops with it."""
    loop, sim = _lockstep_with_event(lambda lp: lp.bus.force_bus_off("drive3"))
    with pytest.raises(RuntimeError, match="node 3.*0x8140"):
        sim.run(2.0, progress=False)
    ffi, lib = loop.fw
    st = ffi.new("sd_node_stats_t *")
    for n, node in loop.nodes.nodes.items():
        lib.sd_node_get_stats(node, st)
        if n == 3:
            assert st.can_bus_off == 1 and st.ds402_state in (1, 5)     # stopping / stopped by itself
        else:
            assert st.emcy_consumed >= 1


# ---- workspace, coordinated stop, ride-through (the master over the firmware nodes) ----------

def _big_slow_sea():
    """The regular case three times slower with 2.2x the heave: +-132 mm at a
    6.3 s period, +-2 deg roll and pitch: beyond the stroke at every crest."""
    from stilldeck_emu import scenarios
    sc = scenarios.make_scenario("regular")
    sc.omega = sc.omega / 3.0
    sc.coef = sc.coef * [2.2, 1.0, 1.0, 2.2]
    return sc


def test_sea_beyond_the_stroke_over_can_runs_without_fault_inside_the_soft_limits():
    from stilldeck_emu import via_can
    res, s = via_can.run(_big_slow_sea(), "pid", sim_config=_ideal(), duration_s=6.0, progress=False)
    d = res.to_json()
    env = s["can"]["master"]["envelope"]
    assert d["faults"] == [0] * 6, d["faults"]
    assert env["saturated_share"] > 0.1 and env["hard_clips"] == 0 and env["tilt_scale_min"] == 1.0
    stroke = res.legs_mm - 426.0
    lim = s["can"]["master"]["limits"]
    assert stroke.max() < lim["stroke_max_um"][0] / 1e3 - 1.0 and stroke.min() > lim["stroke_min_um"][0] / 1e3 + 1.0
    w = res.window()
    # roll and pitch kept while the heave is given up
    assert d["rmse"]["roll_deg"] < 0.1 * d["uncompensated_rmse"]["roll_deg"]
    assert d["rmse"]["pitch_deg"] < 0.1 * d["uncompensated_rmse"]["pitch_deg"]
    assert d["rmse"]["heave_mm"] < 0.6 * d["uncompensated_rmse"]["heave_mm"]
    assert np.abs(res.top[w, 0]).max() > 20.0                # it did give heave up


def _run_with_event(event, duration_s=2.2):
    """Regular sea over CAN with ``event(loop, sim, t)`` called every chunk; the
    run goes on after the master's stop (the drives keep being simulated).
    Returns (loop, RunResult, [(t, can_id, data) the master sent])."""
    from stilldeck_emu import scenarios, via_can
    from stilldeck_emu.sim import Simulation, SimConfig
    scen = scenarios.make_scenario("regular")
    # the reference engine: the events hook Python per-port receive callbacks (the C bus serves the nodes itself)
    loop = via_can.CanLoop(scen, chunk_s=0.001, engine="reference")
    cfg = SimConfig(plant=PlantConfig.preset("ideal"))     # about the bus, not the plant
    cfg.chunk_s = 0.001
    sent = []
    inner = loop.master.send

    def record(cid, data):
        sent.append((loop.bus.now, cid, bytes(data)))
        inner(cid, data)
    loop.master.send = record

    class Source:
        def start(self, sim):
            loop.start(sim)

        def step(self, sim, t):
            event(loop, sim, t)
            if loop.master.done:
                loop.bus.advance_to(t)
                loop.nodes.process(t)
            else:
                try:
                    loop.tick(t)
                except RuntimeError:
                    pass
    sim = Simulation(scen, "pid", config=cfg, drive_factory=loop.nodes.drive_factory, setpoint_source=Source(),
                     fw=loop.fw)
    return loop, sim.run(duration_s, progress=False), sent


def _fk_tilt(legs_mm):
    from stilldeck import kinematics
    out, guess = [], None
    for l in legs_mm:
        guess = kinematics.forward_kinematics(np.asarray(l) / 1e3, guess=guess)
        out.append(guess[3:5])
    return np.degrees(np.array(out))


def test_a_drive_that_stops_on_its_own_stops_all_six_together():
    """Drive 3 stops hearing SYNC at 1.5 s: its SYNC supervision quick-stops it
    after five missing SYNCs (EMCY 0x8100). The master stops the other five on the same stop time along
    their path, waits until all are still, then switches every drive off."""
    import struct
    t_ev = 1.5

    def cut_sync(loop, sim, t):
        if abs(t - 0.0) < 1e-9:
            port = loop.nodes.ports[3]
            orig = port.on_receive
            port.on_receive = lambda fr, tt: None if (fr.can_id == 0x080 and tt >= t_ev) else orig(fr, tt)
    loop, res, sent = _run_with_event(cut_sync)
    m = loop.master
    assert m.state == "fault" and "node 3" in str(m.error) and "0x8100" in str(m.error)
    stop_s = m.limits.stop_s
    t_off = min(t for t, c, d in sent if 0x201 <= c <= 0x206 and d == b"\0\0" and t > t_ev)
    t, legs = res.t, res.legs_mm
    v = np.gradient(legs, t, axis=0)
    during = (t > t_ev) & (t < t_off)
    for i in range(6):
        moving = np.nonzero(during & (np.abs(v[:, i]) > 5.0))[0]       # mm/s
        assert len(moving) and t[moving[-1]] - t_ev <= stop_s + 0.05, (i + 1, t[moving[-1]] - t_ev)
    # the top's tilt relative to the deck, against the path the targets command (reached 2 cycles later)
    targets = {n: np.array([(tt, struct.unpack_from("<i", d)[0]) for tt, c, d in sent if c == 0x300 + n])
               for n in range(1, 7)}
    sel = np.nonzero((t > t_ev - 0.3) & (t < t_off))[0][::5]
    cmd = np.stack([np.interp(t[sel] - 2 * m.cycle_s, *targets[n].T) for n in range(1, 7)], -1) / 1e3 + 426.0
    dev = np.abs(_fk_tilt(legs[sel]) - _fk_tilt(cmd)).max(axis=1)
    before, after = dev[t[sel] < t_ev].max(), dev[t[sel] >= t_ev].max()
    print(f"tilt from the commanded path: {before:.3f} deg while compensating, {after:.3f} deg in the stop")
    assert after < 0.4 and after < before + 0.25
    assert m.stop_report["still_after_s"] is not None and m.stop_report["not_still"] == []
    assert m.handback_report["states"] == {n: "SWITCH ON DISABLED" for n in range(1, 7)}
    assert m.handback_report["not_disarmed"] == []


def test_master_rides_through_isolated_losses_of_its_own_frames():
    """1 % of every frame the master receives (TPDO1/2, heartbeats, EMCY, MRU)
    lost, and a 60 ms MRU gap: the master keeps compensating."""
    import random
    from stilldeck_emu import scenarios, via_can
    from stilldeck_emu.sim import Simulation, SimConfig
    scen = scenarios.make_scenario("regular")
    loop = via_can.CanLoop(scen, chunk_s=0.001)
    rng = random.Random(11)
    deliver = loop.master.on_frame
    lost = {"n": 0}

    def lossy(cid, data, t):
        if t > 0 and (rng.random() < 0.01 or (cid == 0x1B0 and 1.0 <= t < 1.06)):
            lost["n"] += 1
            return
        deliver(cid, data, t)
    loop.master.on_frame = lossy
    cfg = SimConfig(plant=PlantConfig.preset("ideal"))     # about the bus, not the plant
    cfg.chunk_s = 0.001
    sim = Simulation(scen, "pid", config=cfg, drive_factory=loop.nodes.drive_factory, setpoint_source=loop,
                     fw=loop.fw)
    d = sim.run(3.0, progress=False).to_json()
    assert lost["n"] > 30 and loop.master.error is None
    st = loop.master.stats()
    assert st["mru_lost"] > 10 and st["mru_held_cycles"] > 0
    assert d["rmse"]["heave_mm"] < d["uncompensated_rmse"]["heave_mm"] / 20


class _Listener:
    """Every frame on the udp_multicast bus, timestamped, from a thread."""

    def __init__(self, port):
        import threading
        from stilldeck.busio import BusConfig, UDP_DEFAULT_GROUP, open_bus
        self.bus = open_bus(BusConfig({"interface": "udp_multicast", "channel": UDP_DEFAULT_GROUP, "port": port},
                                      {}))
        self.frames = []
        self.run = True
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self):
        while self.run:
            msg = self.bus.recv(timeout=0.1)
            if msg is not None:
                self.frames.append((time.monotonic(), msg.arbitration_id, bytes(msg.data)))

    def wait_for(self, can_id, timeout_s):
        """Wait until a frame with ``can_id`` arrives (after now)."""
        t0 = time.monotonic()
        while time.monotonic() < t0 + timeout_s:
            if any(t > t0 and c == can_id for t, c, _ in self.frames[-400:]):
                return True
            time.sleep(0.05)
        return False

    def emcy_after(self, t0):
        return [(t, cid, d.hex()) for t, cid, d in list(self.frames)
                if 0x081 <= cid <= 0x086 and t > t0 and d[:2] != b"\0\0"]

    def close(self):
        self.run = False
        self.thread.join(timeout=2)
        self.bus.shutdown()


def _comp_cmd(port, *args):
    return [PY, "-m", "stilldeck.cli", "-i", "udp_multicast", "--port", str(port), "--json", "compensate",
            "--ramp-s", "0.5", "--settle-s", "0.2", "--max-s", "60", *args]


def _handed_back(stats):
    """The documented end state: SWITCH ON DISABLED, FAULT for a drive that faulted (not reset)."""
    ok = {"SWITCH ON DISABLED"} | ({"FAULT"} if stats["error_kind"] == "fault" else set())
    states = stats["handback"]["states"]
    assert set(states) == {str(n) for n in range(1, 7)} and set(states.values()) <= ok, stats["handback"]
    assert stats["handback"]["not_disarmed"] == []
    return [int(n) for n, st in states.items() if st == "FAULT"]


@pytest.mark.timeout(600)
def test_realtime_one_master_at_a_time_and_every_exit_hands_back():
    """serve + compensate over udp_multicast: a second master is refused (exit
    7, nothing sent) and the first one runs on; Ctrl-C once (ramp-out) and
    twice (coordinated stop) exit 130; a clean exit leaves no EMCY behind (the
    heartbeat consumer is disarmed); after each exit every drive is SWITCH ON
    DISABLED and still, read back by the master and again from outside.

    On this shared machine serve sometimes falls 0.2 s behind the wall clock
    and a drive trips (following error) before the Ctrl-C: such a run ends on
    the coordinated-stop path, whose hand-back is checked all the same, and
    the path under test is tried again (up to 3 times)."""
    port = 42000 + random.randrange(3000)
    serve = subprocess.Popen([PY, "-m", "stilldeck_emu.cli", "serve", "-i", "udp_multicast", "--port", str(port),
                              "--duration", "580", "--scenario", "regular", "--quiet", "--ideal-plant"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    listener = _Listener(port)

    def outside_view(faulted=()):
        mon = subprocess.run([PY, "-m", "stilldeck.cli", "-i", "udp_multicast", "--port", str(port), "--json",
                              "monitor", "--count", "1"], capture_output=True, text=True, timeout=90, cwd=ROOT)
        assert mon.returncode == 0, mon.stderr
        legs = json.loads(mon.stdout.splitlines()[-1])["legs"]
        assert [leg["state"] for leg in legs] == ["FAULT" if leg["node"] in faulted else "SWITCH ON DISABLED"
                                                  for leg in legs], legs
        # still (serve freezes the whole platform the moment any power stage goes off, so after a
        # drive tripped mid-motion its frozen speeds say nothing; after the master's stop they must be ~0)
        assert faulted or all(abs(leg.get("velocity_um_s") or 0) < 5000 for leg in legs), \
            [leg.get("velocity_um_s") for leg in legs]                   # drive units: under 5 mm/s

    def interrupted_run(presses):
        """One compensate stopped by `presses` Ctrl-C; True if the path ran as meant."""
        comp = subprocess.Popen(_comp_cmd(port), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                cwd=ROOT)
        assert listener.wait_for(0x301, 90), "the master never sent a target"
        refused = None
        if presses == 1:                                      # a second master while the first runs
            n_nmt = sum(1 for _, c, _ in listener.frames if c == 0x000)
            second = subprocess.run(_comp_cmd(port, "--duration", "1"), capture_output=True, text=True,
                                    timeout=90, cwd=ROOT)
            refused = (second.returncode == 7 and "another master is running on this bus" in second.stderr
                       and sum(1 for _, c, _ in listener.frames if c == 0x000) == n_nmt)
            assert refused or comp.poll() is not None, (second.returncode, second.stderr)
        time.sleep(2.0)
        running = comp.poll() is None
        comp.send_signal(signal.SIGINT)
        if presses == 2:
            time.sleep(0.15)
            comp.send_signal(signal.SIGINT)
        t_sig = time.monotonic()
        out, err = comp.communicate(timeout=90)
        took = time.monotonic() - t_sig
        stats = json.loads(out)
        outside_view(_handed_back(stats))                    # every exit path, this one included
        if not running:                                       # tripped before the Ctrl-C (see the docstring)
            assert comp.returncode in (1, 5) and stats["stop"]["moving"], (comp.returncode, err)
            print(f"run ended before the Ctrl-C ({stats['error']}); handed back; trying again")
            return False
        assert comp.returncode == 130, err
        if presses == 2 and not (stats.get("stop") or {}).get("moving"):
            print("the second Ctrl-C was handled after the ramp-out (a starved process); trying again")
            return False
        if presses == 1:
            assert stats["state"] == "done" and stats["error"] is None
        else:
            assert stats["error_kind"] == "interrupted" and stats["stop"]["moving"]
            assert stats["stop"]["still_after_s"] is not None, stats["stop"]
            assert took < 15, took
        return refused is not False

    try:
        time.sleep(1.5)
        for presses in (1, 2):
            assert any(interrupted_run(presses) for _ in range(3)), f"the {presses} Ctrl-C path never ran through"
        # clean exit (--duration): no EMCY from any drive afterwards
        for _ in range(3):
            out = subprocess.run(_comp_cmd(port, "--duration", "2"), capture_output=True, text=True, timeout=120,
                                 cwd=ROOT)
            t_clean = time.monotonic()
            stats = json.loads(out.stdout)
            outside_view(_handed_back(stats))
            if out.returncode == 0:
                break
            print(f"clean run tripped ({stats['error']}); handed back; trying again")
        assert out.returncode == 0, out.stderr
        assert stats["state"] == "done" and stats["error"] is None
        time.sleep(1.8)                                       # longer than the 1 s heartbeat consumer time
        assert listener.emcy_after(t_clean) == []
        outside_view()
    finally:
        listener.close()
        serve.terminate()
        serve.communicate(timeout=30)
