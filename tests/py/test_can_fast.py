"""The fast CAN bus (canbus_fast.FastCanBus, the loop in C) against the
readable reference (canbus.CanBus): frame lengths, and a long random sequence
of traffic, answers from receive callbacks, acceptance filters, FIFO and
priority queues, lost and corrupted frames, raw error frames, bus-off and
recovery, taps and the log must give identical timing and statistics."""
import random

import pytest

from stilldeck_emu import canbus as cb
from stilldeck_emu import canbus_fast as cf
from stilldeck_emu.canbus import CanBus, CanFrame

pytestmark = pytest.mark.timeout(120)


def _random_frame(rng, ids=None):
    ext = rng.random() < 0.1
    rtr = rng.random() < 0.05
    n = rng.randrange(9)
    data = b"" if rtr else bytes(rng.choice((0, 0xFF, 0x0F, 0x3C, rng.randrange(256))) for _ in range(n))
    if ext:
        cid = rng.randrange(1 << 29)
    else:
        cid = rng.choice(ids) if ids and rng.random() < 0.7 else rng.randrange(0x800)
    return CanFrame(cid, data, rtr=rtr, extended=ext, dlc=n if rtr else None)


def test_frame_bits_match_the_reference():
    rng = random.Random(21)
    for _ in range(5000):
        f = _random_frame(rng)
        assert cf.frame_bits(f) == cb.frame_bits_reference(f) == cb.frame_bits(f), f


def _scenario(bus_cls, seed, *, inject=True, steps=2500):
    """Random traffic on a bus of class bus_cls; returns everything observable."""
    rng = random.Random(seed)
    bus = bus_cls(bitrate=rng.choice((1_000_000, 500_000, 125_000)), seed=seed, keep_log=True,
                  load_window_s=rng.choice((0.01, 0.1)))
    rx = {}
    taps = []
    bus.taps.append(lambda d: taps.append(("all", d.frame.can_id, d.t_end)))
    bus.tap(lambda d: taps.append(("sync", d.t_start)), ids=(0x080, 0x1B0))
    ids = [0x000, 0x080, 0x181, 0x182, 0x201, 0x281, 0x1B0, 0x581, 0x601, 0x701, 0x7FF]
    nodes = []
    for k in range(6):
        name = f"n{k}"
        rx[name] = []
        accept = None if k % 3 else (0x000, 0x080, 0x601, 0x581, "extended")

        def on_rx(fr, t, name=name, k=k):
            rx[name].append((fr, t))
            # a server: answers a request at the delivery instant (they compete from then on)
            if fr.can_id == 0x601 and k == 1:
                bus.nodes[name].send(CanFrame(0x581, bytes(8)))
            elif fr.can_id == 0x080 and k == 2 and rng.random() < 0.5:
                bus.nodes[name].send(CanFrame(0x182, bytes([len(rx[name]) & 0xFF] * 6)))
        nodes.append(bus.attach(name, on_rx if k != 5 else None, queue="fifo" if k == 4 else "priority",
                                max_queue=rng.choice((4, 16, 64)), accept=accept))
    if inject:
        bus.inject.lose(0.02)
        bus.inject.corrupt(lambda fr, who: fr.can_id == 0x281 and who == "n3", count=40)
        bus.inject.corrupt(0.01)
    t = 0.0
    for step in range(steps):
        r = rng.random()
        nd = rng.choice(nodes)
        if r < 0.75:
            when = None if rng.random() < 0.3 else t + rng.uniform(-1e-4, 2e-3)
            nd.send(_random_frame(rng, ids), when)
        elif r < 0.77 and inject:
            bus.inject_error_frame(None if rng.random() < 0.5 else t + rng.uniform(0, 1e-3))
        elif r < 0.771 and inject:
            bus.force_bus_off(nd.name, auto_recover=rng.random() < 0.7)
        elif r < 0.776:
            bus.recover(nd.name)
        elif r < 0.778:
            nd.clear_queue()
        elif r < 0.7795 and inject:
            # persistent errors from one node: TEC up to bus-off
            bus.inject.corrupt(lambda fr, who, w=nd.name: who == w, count=rng.randrange(10, 40))
        if step == steps // 2:
            bus.reset_stats()
        t += rng.choice((0.0, 1e-5, 1e-4, 1e-3, 3e-3))
        bus.advance_to(t)
    bus.advance_to(t + 0.05)
    log = [(d.frame, d.t_queued, d.t_start, d.t_end, d.sender) for d in bus.log]
    counters = {n: (x.tec, x.bus_off, x.dropped, x.sent, x.received, x.bus_off_events, x.queued)
                for n, x in bus.nodes.items()}
    return log, rx, taps, bus.stats(), counters, bus.now, bus.free_at


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_traffic_identical_to_the_reference(seed):
    ref = _scenario(CanBus, seed)
    fast = _scenario(cf.FastCanBus, seed)
    assert len(ref[0]) > 1200 and ref[3]["frames"] > 500
    assert ref[3]["error_frames"] > 10 and ref[3]["lost_frames"] > 10
    assert any(c[5] for c in ref[4].values()), "no node went bus-off"
    for a, b, what in zip(ref, fast, ("log", "rx", "taps", "stats", "counters", "now", "free_at")):
        assert a == b, what


def test_clean_traffic_identical_to_the_reference():
    ref = _scenario(CanBus, 9, inject=False)
    fast = _scenario(cf.FastCanBus, 9, inject=False)
    assert ref == fast and ref[3]["error_frames"] == 0


def test_make_bus_picks_the_engine(monkeypatch):
    assert isinstance(cb.make_bus(), cf.FastCanBus)
    assert isinstance(cb.make_bus(engine="reference"), CanBus)
    monkeypatch.setenv("STILLDECK_CAN_ENGINE", "reference")
    assert isinstance(cb.make_bus(), CanBus)
    with pytest.raises(ValueError, match="CAN engine"):
        cb.make_bus(engine="turbo")
    with pytest.raises(ValueError, match="accept"):
        cf.FastCanBus().attach("x", accept=(0x800,))


def _fw_ready():
    try:
        from stilldeck_emu import fw
        return hasattr(fw.load()[1], "sd_node_init")
    except Exception:
        return False


@pytest.mark.skipif(not _fw_ready(), reason="firmware host library with the CANopen node not built")
@pytest.mark.parametrize("scenario", ["regular", "irregular-noise"])
def test_via_can_run_identical_on_both_engines(scenario):
    """run --via-can with the C bus (firmware nodes served in C) and with the
    reference bus: bit-identical top pose, legs and bus figures."""
    from stilldeck_emu import scenarios, via_can
    from stilldeck_emu.plant import PlantConfig
    from stilldeck_emu.sim import SimConfig
    out = {}
    for engine in ("fast", "reference"):      # the ideal plant: about the bus engines, no homing pre-roll
        res, summary = via_can.run(scenarios.make_scenario(scenario), "pid", duration_s=2.0, progress=False,
                                   engine=engine, sim_config=SimConfig(plant=PlantConfig.preset("ideal")))
        out[engine] = (res, summary)
    (a, sa), (b, sb) = out["fast"], out["reference"]
    assert a.top.shape[0] >= 1999
    assert a.top.tobytes() == b.top.tobytes()
    assert a.legs_mm.tobytes() == b.legs_mm.tobytes()
    assert sa == sb and sa["can"]["frames"] > 1000
