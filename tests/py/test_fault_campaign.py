"""The fault-injection campaign (issue 10, stilldeck_emu.campaign): its injection
hooks each doing what they say, its figures against reference computations,
its pass/fail judgement, and the short form of the campaign end to end
(stilldeck-emu campaign --short --json, lockstep over the emulated CAN bus)."""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from emu_helpers import fw_can_ready

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
needs_fw = pytest.mark.skipif(not fw_can_ready(), reason="firmware host library with the CANopen node not built")
pytestmark = pytest.mark.timeout(300)


# ---- hooks -------------------------------------------------------------------------------------

def _mru_frames(tamper=None, t_end=0.1):
    from stilldeck_emu import mru, scenarios
    sent = []
    node = mru.MruNode(lambda cid, data, t: sent.append((cid, bytes(data), t)), scenarios.make_scenario("regular"))
    node.tamper = tamper
    node.poll(t_end)
    return node, [(d, t) for cid, d, t in sent if cid == mru.TPDO1_COB]


def test_mru_tamper_silences_or_replaces_samples_and_the_counter_runs_on():
    from stilldeck.master import decode_mru
    from stilldeck_emu import mru
    node, frames = _mru_frames()
    assert len(frames) == 21 and node.counter == 21          # 0 .. 100 ms at 200 Hz
    node, frames = _mru_frames(lambda t, h, r, p, cnt: None)
    assert frames == [] and node.counter == 21 and node.frames == 0
    node, frames = _mru_frames(lambda t, h, r, p, cnt: mru.encode_raw(32767, 32767, -32768, cnt, 1)
                               if t >= 0.05 else mru.encode(h, r, p, cnt))
    dec = [decode_mru(d) for d, _ in frames]
    assert [x[3] for x in dec] == list(range(21))              # counters unbroken
    assert all(abs(x[0]) < 0.1 for x in dec[:10])
    assert all(x[:3] == pytest.approx((0.32767, 0.32767, -0.32768)) and x[4] for x in dec[10:])
    # encode() itself would have flagged such values as saturated (invalid)
    assert decode_mru(mru.encode(0.5, 0.5, -0.5, 0))[4] is False


def _loop_run(duration, event=None, t_event=0.5):
    """A short lockstep run over CAN (ideal plant: no pre-roll physics) with event(loop) at t_event."""
    from stilldeck_emu import scenarios, via_can
    from stilldeck_emu.sim import SimConfig, Simulation
    scen = scenarios.make_scenario("regular")
    loop = via_can.CanLoop(scen, chunk_s=0.001, raise_on_fault=False)
    from stilldeck_emu.plant import PlantConfig
    cfg = SimConfig(plant=PlantConfig.preset("ideal"))
    cfg.chunk_s = 0.001
    log = []
    loop.bus.taps.append(lambda d: log.append((d.t_start, d.sender, d.frame.can_id)))

    class Src:
        def start(self, sim):
            loop.start(sim)

        def step(self, sim, t):
            if event is not None and abs(t - t_event) < 1e-9:
                event(loop)
            loop.step(sim, t)

    sim = Simulation(scen, "pid", config=cfg, drive_factory=loop.nodes.drive_factory, setpoint_source=Src(),
                     fw=loop.fw)
    res = sim.run(duration, progress=False)
    return loop, res, log


@needs_fw
def test_sync_jitter_spreads_the_cycle_by_plus_minus_one_ms():
    loop, res, log = _loop_run(1.5, lambda lp: lp.sync_jitter(1e-3, seed=4))
    syncs = np.array([t for t, who, cid in log if cid == 0x080 and t >= 0.5])
    dt = np.diff(syncs) * 1e3
    assert 3.0 - 0.01 <= dt.min() and dt.max() <= 7.0 + 0.01            # 5 ms +- 2 x 1 ms
    assert dt.max() - dt.min() > 3.0 and dt.mean() == pytest.approx(5.0, abs=0.05)
    # every cycle's targets follow its SYNC (never before it)
    tgt = np.array([t for t, who, cid in log if 0x301 <= cid <= 0x306 and t >= 0.51])
    k = np.searchsorted(syncs, tgt) - 1
    assert np.all(tgt - syncs[k] < 2.5e-3), (tgt - syncs[k]).max()     # 12 PDOs after the SYNC: < 2 ms
    assert loop.master.state == "run" and not any(res.faults)


@needs_fw
def test_kill_master_silences_it_and_the_drives_stop_on_the_lost_sync():
    loop, res, log = _loop_run(1.0, lambda lp: lp.kill_master())
    assert [t for t, who, _ in log if who == "master" and t > 0.5 + 1e-3] == []
    assert max(t for t, who, _ in log if who == "master") <= 0.5 + 1e-3
    ffi, lib = loop.fw
    st = ffi.new("sd_node_stats_t *")
    for node in loop.nodes.nodes.values():
        lib.sd_node_get_stats(node, st)
        assert st.ds402_state != 4            # no drive stays in Operation Enabled without its master


@needs_fw
def test_babbling_node_takes_the_whole_bus():
    loop, res, log = _loop_run(1.0, lambda lp: lp.babble(0x001))
    late = [(t, cid) for t, who, cid in log if t > 0.6]
    assert late and all(cid in (0x001, 0x000) for _, cid in late)     # only the babbler (and NMT) gets through
    assert loop.bus.stats()["max_window_load"] > 0.99
    assert loop.bus.stats()["per_id"]["0x001"] > 0.45 * 1e6 / 130    # ~ back to back for 0.5 s


# ---- figures ------------------------------------------------------------------------------------

def test_pose_difference_against_forward_kinematics():
    from stilldeck_emu import campaign, stewart
    rng = np.random.default_rng(1)
    poses = np.column_stack([rng.uniform(-0.02, 0.02, (20, 3)), rng.uniform(-0.08, 0.08, (20, 3))])
    a = stewart.inverse_kinematics(poses)
    b = a + rng.uniform(-0.01, 0.01, a.shape)
    dist, ang = campaign.pose_difference(a, b)
    for i in range(20):
        pa, pb = stewart.forward_kinematics(a[i]), stewart.forward_kinematics(b[i])
        za = stewart.rotation(*pa[3:])[:, 2]
        zb = stewart.rotation(*pb[3:])[:, 2]
        assert dist[i] == pytest.approx(np.linalg.norm(pa[:3] - pb[:3]) * 1e3, rel=1e-6, abs=1e-6)
        assert ang[i] == pytest.approx(math.degrees(math.acos(min(1.0, float(za @ zb)))), rel=1e-5, abs=1e-6)
    assert np.all(campaign.pose_difference(a, a)[1] < 1e-9)


def test_the_sea_beyond_the_envelope_is_beyond_it_and_the_regular_sea_is_not():
    from stilldeck_emu import campaign, scenarios
    t = campaign.sea_exceeds_stroke(scenarios.make_scenario("irregular", **campaign.BEYOND_SEA), 6.0)
    assert t is not None and t < campaign.T_EVENT_S
    assert campaign.sea_exceeds_stroke(scenarios.make_scenario("regular"), 20.0) is None


def _row_out(**kw):
    out = {"plant_error": None, "excursion_deg": 0.2, "end_stop": [], "master_state": "run", "master_error": None,
           "drive_faults": {}, "residual": {"heave_mm": 0.2, "roll_deg": 0.03, "pitch_deg": 0.04},
           "still_braked_after_s": None, "stroke_max_mm": 70.0, "range_errors": 0}
    out.update(kw)
    return out


def test_judgement_applies_the_bars():
    from stilldeck_emu import campaign
    ref = _row_out(residual={"heave_mm": 0.15, "roll_deg": 0.03, "pitch_deg": 0.04})
    row = {r.name: r for r in campaign.ROWS}

    def judge(name, **kw):
        out = _row_out(**kw)
        campaign._judge(out, row[name], ref)
        return out["passed"], " ".join(out["why"])

    assert judge("loss-1%") == (True, "")
    assert judge("loss-1%", residual={"heave_mm": 0.31, "roll_deg": 0.03, "pitch_deg": 0.04})[0] is False
    assert "tilted 2.50 deg" in judge("loss-1%", excursion_deg=2.5)[1]
    ok, why = judge("gate-fault", master_state="fault", still_braked_after_s=0.3,
                    end_stop=[{"leg": 2, "t_s": 3.0, "speed_mm_s": 12.0}])
    assert not ok and "leg 2 hit its end stop at 12.0 mm/s" in why
    assert judge("gate-fault", master_state="fault", still_braked_after_s=0.3,
                 end_stop=[{"leg": 2, "t_s": 3.0, "speed_mm_s": 4.0}]) == (True, "")
    assert "only 0.700 s" in judge("gate-fault", master_state="fault", still_braked_after_s=0.7)[1]
    assert "not still and braked" in judge("gate-fault", still_braked_after_s=None)[1]
    assert judge("loss-10%", master_state="fault", still_braked_after_s=0.2)[0] is True      # the stop branch
    assert judge("sea-beyond-envelope", stroke_max_mm=98.5)[0] is False
    assert judge("sea-beyond-envelope", residual={"heave_mm": 9.0, "roll_deg": 1.0, "pitch_deg": 1.0})[0] is True


def test_cli_rejects_bad_rows_and_durations():
    for args, msg in ((["--rows", "nope"], "unknown row(s) nope"), (["--duration", "2"], "must exceed")):
        p = subprocess.run([sys.executable, "-m", "stilldeck_emu.cli", "campaign", *args], capture_output=True,
                           text=True, timeout=60, cwd=ROOT)
        assert p.returncode == 2 and msg in p.stderr, p.stderr


# ---- the short form ------------------------------------------------------------------------------

@needs_fw
def test_short_campaign_passes_with_its_figures():
    from stilldeck_emu import campaign
    p = subprocess.run([sys.executable, "-m", "stilldeck_emu.cli", "campaign", "--short", "--json"],
                       capture_output=True, text=True, timeout=280, cwd=ROOT)
    d = json.loads(p.stdout)
    assert [r["name"] for r in d["rows"]] == list(campaign.SHORT_ROWS)
    failed = [(r["name"], r["why"]) for r in d["rows"] if not r["passed"]]
    assert p.returncode == 0 and not failed, failed
    assert d["regime"].startswith("nonideal") and d["passed"] is True
    by = {r["name"]: r for r in d["rows"]}
    for r in d["rows"]:
        for k in ("expected", "excursion_mm", "excursion_deg", "leg_speed_max_mm_s", "still_braked_after_s",
                  "end_stop", "frames_lost"):
            assert k in r, (r["name"], k)
        assert r["excursion_deg"] <= campaign.TILT_MAX_DEG
    assert by["loss-1%"]["frames_lost"] > 20 and by["reference"]["frames_lost"] == 0
    for name in ("gate-fault", "encoder-frozen", "mru-out-of-range", "master-killed"):
        assert by[name]["still_braked_after_s"] <= by[name]["within_s"]
    # the encoder plausibility check (0x7305 within ms) and the MRU gate (the lost-MRU stop)
    assert by["encoder-frozen"]["emcy_seen"] == ["0x7305"] and by["encoder-frozen"]["reaction_after_s"] < 0.02
    assert "no plausible sample" in by["mru-out-of-range"]["master_error"]
    assert by["reference"]["still_braked_after_s"] is None and by["reference"]["master_state"] == "run"


def test_estimator_warm_up_can_end_before_t0_for_an_mru_streaming_in_the_pre_roll():
    from stilldeck_emu import scenarios
    scen = scenarios.make_scenario("regular")
    d = scen.deck_motion(np.array([-2.995]))
    early = scen.make_estimator(warmup_end_s=-3.0)
    early.update(-2.995, float(d.heave_m[0]), float(d.roll_rad[0]), float(d.pitch_rad[0]))
    with pytest.raises(ValueError, match="time must increase"):
        scen.make_estimator().update(-2.995, float(d.heave_m[0]), float(d.roll_rad[0]), float(d.pitch_rad[0]))
