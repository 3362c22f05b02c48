"""``stilldeck-emu serve``: the six drives (firmware CANopen nodes), the
platform, the ship and the MRU in real time behind a python-can bus, until
stopped (Ctrl-C / SIGTERM stop cleanly, or ``--duration``).

No compensation master runs here: an external one (``stilldeck compensate``,
python-canopen, a PLC) drives the legs over the bus. Legs not listed in
``--nodes`` hold mid-stroke by direct calls (so one leg can be tried alone).

Per chunk of simulated time (1 ms): frames from outside are queued on the
emulated bus, the bus advances to the chunk's start after the wall clock
reached it (:class:`stilldeck_emu.canbus.Pacer`), the nodes run
``sd_node_process``, the MRU samples, then the 20 kHz kernel runs the chunk.
Holding brakes: with a plant that has them (the non-ideal regime) the
physics runs from power-up, the drives command their brakes (brake_release,
sequenced by the firmware after its current-sensor calibration and
alignment) and a closed brake holds its leg. The ideal regime has no brakes
and keeps the old stand-in: while any drive is not ready the legs are locked
(the kernel is not stepped: the top moves rigidly with the deck; the drives
are ticked on what the frozen plant's sensors read, so their enable sequence
runs); when every drive is ready the top is placed where the legs and the
deck put it (hil_init_state).
Status lines go to stderr every second: the residual motion of the top
platform over that second (RMS, inertial frame), the drive states, and how
late the loop is against the wall clock. The summary (JSON, stdout) at the
end has the same per-second windows, the pacing figures (lag, CPU time per
simulated second) and the bus statistics.
"""
from __future__ import annotations

import json
import math
import signal
import sys
import time

import numpy as np

from . import mru as mrumod
from . import stewart
from .canbus import Pacer, make_bus, realtime_priority
from .gateway import Gateway
from .via_can import FirmwareNodes

CHUNK_S = 0.001


class _Stop:
    def __init__(self):
        self.flag = False

    def __call__(self, signum, frame):
        self.flag = True


def serve(interface="virtual", channel=None, *, nodes=(1, 2, 3, 4, 5, 6), scenario="regular", seed=0,
          bitrate=1_000_000, port=None, duration_s=None, status_s=1.0, chunk_s=CHUNK_S, sensor="ideal",
          quiet=False, stop=None, ready=None, rt_priority=True, vessel=None, vessel_rao=None, plant=None,
          events=(), firmware=None, cut_power=None, param_store="ram") -> dict:
    """plant: a plant.PlantConfig or a regime name (default plant.DEFAULT_PLANT);
    events: sim.PlantEvent list (times from the start of serving);
    firmware: image or update bundle (bytes) in every node's emulated flash (default: a placeholder
    image "0.0.0-emu"); cut_power: {node: n} cuts that node's power at byte n of a program download
    (stilldeck_emu.flash); param_store: "ram", a directory or None (via_can.FirmwareNodes)."""
    from .plant import DEFAULT_PLANT, PlantConfig
    from .scenarios import make_scenario
    from .vessel import DEFAULT_FAITHFUL
    from .sim import PlantError, SimConfig, Simulation
    from . import fw as fwmod

    # the vessel shapes the irregular cases; serve's default is the most faithful model
    if vessel_rao or vessel:
        vkw = {"vessel_rao": vessel_rao} if vessel_rao else {"vessel": vessel}
    else:
        vkw = {"vessel": DEFAULT_FAITHFUL} if scenario.startswith("irregular") else {}
    scen = make_scenario(scenario, seed=seed, sensor=sensor, **vkw)
    fw = fwmod.load()
    ffi, lib = fw
    pacer = Pacer()
    bus = make_bus(bitrate, "realtime", seed=seed, pacer=pacer, load_window_s=1.0)   # the C bus unless
    # STILLDECK_CAN_ENGINE=reference
    fwnodes = FirmwareNodes(bus, fw, nodes, param_store=param_store)
    from .flash import FlashSet
    fwnodes.flash = FlashSet(ffi, lib, nodes, firmware, cut_power)

    def factory(leg, cfg):
        if leg in nodes:
            return fwnodes.drive_factory(leg, cfg)
        size = lib.sd_drive_size()
        buf = ffi.new("uint64_t[]", (size + 7) // 8)
        fwnodes._keep.append(buf)
        d = ffi.cast("sd_drive_t *", buf)
        if lib.sd_drive_init(d, cfg) != lib.SD_OK:
            raise RuntimeError(f"sd_drive_init failed for leg {leg}")
        return d

    factory.reboot = fwnodes.reboot               # a node regaining power boots again
    cfg = SimConfig()
    cfg.chunk_s = chunk_s
    if plant is None or isinstance(plant, str):
        plant = PlantConfig.preset(plant or DEFAULT_PLANT)
    cfg.plant = plant
    cfg.events = list(events)
    sim = Simulation(scen, "pid", seed=seed, config=cfg, drive_factory=factory, fw=fw)
    sim.power_listeners.append(fwnodes.set_powered)
    off_bus = [d for leg, d in enumerate(sim.drives, 1) if leg not in nodes]
    for d in off_bus:                              # legs off the bus hold mid-stroke
        lib.sd_drive_set_mode(d, lib.SD_MODE_POSITION)
    if off_bus:
        sim.enable_drives(off_bus)

    mru_port = bus.attach("mru", None, max_queue=16, accept=mrumod.ACCEPT)
    mru = mrumod.MruNode(lambda cid, data, t: mru_port.send(_frame(cid, data), t), scen, seed=seed)
    mru_port.on_receive = lambda fr, t: mru.on_frame(fr.can_id, fr.data, t)
    kw = {"port": port} if (port is not None and interface == "udp_multicast") else {}
    gw = Gateway(bus, interface, channel, **kw)

    hffi, hlib = sim.hil
    _rows = sim.deck_rows
    nchunk = int(round(chunk_s * cfg.current_hz))
    # an unbounded run: each chunk gets its own 3-row deck table from its start
    deck = np.zeros((3, 9))
    # the deck rows at k * chunk_s, evaluated in closed form a block of chunks at a time
    deck_blk, deck_k0 = None, 0
    DECK_BLOCK = 1000
    log_div = nchunk                      # one log row per chunk
    log = hffi.new("hil_log_row_t[]", 1)
    log_buf = np.frombuffer(hffi.buffer(log), dtype=np.float64).reshape(1, 19)
    sim.start_kernel(0.0)
    legacy_lock = not sim.physics_in_preroll   # no brakes: the old lock-until-enabled stand-in
    plant_error = None

    sig = ffi.new("sd_signals_t *")

    def power_on():
        for d in sim.drives:
            lib.sd_drive_signals(d, sig)
            if not sig.ready:
                return False
        return True

    braked = True          # holding brakes on until every power stage is on
    brake_events = 0
    sched = realtime_priority() if rt_priority else "normal"
    stop = stop or _Stop()
    old = {}
    if isinstance(stop, _Stop):
        for s in (signal.SIGINT, signal.SIGTERM):
            old[s] = signal.signal(s, stop)
    windows = []
    acc = [0.0] * 6                        # sums of squares: top heave, roll, pitch, then the deck's
    acc_n = 0
    enabled_n = 0
    chunks_in_window = 0
    chunk_sum = 0.0
    win_sum = 0.0                         # compute in the present status window
    chunk_max = [0.0, 0.0]
    t_next_status = status_s
    t = 0.0
    k = 0
    wall0 = time.monotonic()
    cpu0 = time.process_time()
    pacer.start(0.0)
    if ready is not None:
        ready()
    if not quiet:
        print(f"serve: {len(nodes)} drive node(s) {','.join(map(str, nodes))} + MRU 0x30 on "
              f"{interface}:{gw.channel}, scenario {scenario}, {bitrate} bit/s, scheduling {sched}; Ctrl-C stops",
              file=sys.stderr, flush=True)
    try:
        while not stop.flag and (duration_s is None or t < duration_s - 1e-9):
            c0 = time.perf_counter()
            gw.poll()
            bus.advance_to(t)
            fwnodes.process(t)
            mru.poll(t)
            j = k - deck_k0
            if deck_blk is None or j + 3 > len(deck_blk):
                deck_k0, j = k, 0
                deck_blk, _ = _rows((k + np.arange(DECK_BLOCK + 2)) * chunk_s)
            d2 = deck_blk[j:j + 3]
            deck[:] = d2
            on = power_on()
            if legacy_lock and braked and on:   # release: the top where the legs and the deck put it
                for i in range(6):
                    sim.state.omega_rad_s[i] = 0.0
                    sim.state.id_a[i] = sim.state.iq_a[i] = 0.0
                b = np.ascontiguousarray(d2[0])
                if hlib.hil_init_state(sim.params, sim.state, hffi.cast("double *", hffi.from_buffer(b))) != 0:
                    raise RuntimeError("kernel: forward kinematics failed on brake release")
                braked = False
            elif legacy_lock and not braked and not on:  # a power stage went off: brakes hold the legs
                braked = True
                brake_events += 1
            elif not legacy_lock:
                if not on and not braked:     # a drive left ready (its brake engages)
                    brake_events += 1
                braked = not on
            if legacy_lock and braked:        # plant frozen: the drives' enable sequence runs on
                sim.hold_drives(nchunk)
            if not (legacy_lock and braked):
                try:
                    n = sim._run_ticks(nchunk, log, log_div, deck, chunk_s, deck_t0=sim.state.t_s)
                except PlantError as e:
                    plant_error = str(e)
                    if not quiet:
                        print(f"serve: stopped: {e}", file=sys.stderr, flush=True)
                    break
                if n != 1:
                    raise RuntimeError(f"kernel returned {n}")
            else:                        # legs locked: the kernel's clock still follows, faults arrive on time
                sim.state.t0_s += chunk_s
                sim.state.t_s = sim.state.t0_s + sim.state.ticks / cfg.current_hz
                sim._apply_events(sim.state.t_s)
            k += 1
            t = k * chunk_s
            if on:
                z, roll, pitch = log_buf[0, 3:6].tolist()
                top = ((z - stewart.HOME_HEIGHT_M) * 1e3, math.degrees(roll), math.degrees(pitch))
                dz, droll, dpitch = d2[1, 0:3].tolist()
                r22 = math.cos(droll) * math.cos(dpitch)      # stewart.rotation(roll, pitch, 0)[2, 2]
                unc = ((dz + r22 * stewart.HOME_HEIGHT_M - stewart.HOME_HEIGHT_M) * 1e3,
                       math.degrees(droll), math.degrees(dpitch))
                for i, v in enumerate(top + unc):
                    acc[i] += v * v
                acc_n += 1
                enabled_n += 1
            chunks_in_window += 1
            dc = time.perf_counter() - c0 - pacer.last_sleep
            chunk_sum += dc
            win_sum += dc
            if dc > chunk_max[0]:
                chunk_max[:] = [dc, t]
            if t >= t_next_status - 1e-9:
                rms = np.sqrt(np.array(acc) / acc_n) if acc_n else np.full(6, np.nan)
                w = {"t_s": round(t, 3), "rms_heave_mm": _r(rms[0], 4), "rms_roll_deg": _r(rms[1], 5),
                     "rms_pitch_deg": _r(rms[2], 5), "uncomp_heave_mm": _r(rms[3], 3),
                     "uncomp_roll_deg": _r(rms[4], 4), "uncomp_pitch_deg": _r(rms[5], 4),
                     "enabled_fraction": round(enabled_n / max(chunks_in_window, 1), 3),
                     "lag_ms": round(1e3 * (pacer.wall() - t), 2), "bus_load": round(bus.last_window_load, 3),
                     "compute_ms": round(1e3 * win_sum / max(chunks_in_window, 1), 4)}
                windows.append(w)
                if not quiet and acc_n == 0:
                    print(f"t={t:7.1f}s drives not all enabled (brakes hold), lag {w['lag_ms']:.1f} ms",
                          file=sys.stderr, flush=True)
                elif not quiet:
                    states = " ".join(f"{nid}:{lib.sd_node_statusword(fwnodes.nodes[nid]):04X}" for nid in nodes)
                    print(f"t={t:7.1f}s residual heave {w['rms_heave_mm']:.3f} mm roll {w['rms_roll_deg']:.4f} "
                          f"pitch {w['rms_pitch_deg']:.4f} deg (deck {w['uncomp_heave_mm']:.1f} mm) "
                          f"sw {states} lag {w['lag_ms']:.1f} ms", file=sys.stderr, flush=True)
                acc = [0.0] * 6
                acc_n = enabled_n = chunks_in_window = 0
                win_sum = 0.0
                t_next_status += status_s
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        gw.close()
    wall = time.monotonic() - wall0
    cpu = time.process_time() - cpu0
    bs = bus.stats()
    return {
        "regime": sim.regime, "plant_error": plant_error,
        "sim_s": round(t, 3), "wall_s": round(wall, 3), "scheduling": sched,
        "realtime_ratio": round(t / wall, 4) if wall > 0 else None,
        "cpu_per_sim_s": round(cpu / t, 4) if t > 0 else None,
        "chunk_compute_mean_ms": round(1e3 * chunk_sum / max(k, 1), 4),
        "chunk_compute_max_ms": round(1e3 * chunk_max[0], 3), "chunk_compute_max_at_s": round(chunk_max[1], 3),
        "pacer": {k2: (round(v, 3) if isinstance(v, float) else v) for k2, v in pacer.stats().items()},
        "bus_load": round(bs["bus_load"], 4), "bus_frames": bs["frames"], "gateway": gw.stats(),
        "node_rx_dropped": fwnodes.rx_dropped, "brake_events": brake_events, "windows": windows,
        "flash": fwnodes.flash.summary(),
        "param_store": {"where": param_store or "none", "status": {str(n): v for n, v in fwnodes.store_status.items()}},
        "flash_events": [{"t_s": None if t_ is None else round(t_, 3), "node": n_, "what": w_, "detail": d_}
                         for t_, n_, w_, d_ in fwnodes.flash.events],
    }


def _r(x, n):
    return None if not math.isfinite(x) else round(float(x), n)


def _frame(cid, data):
    from .canbus import CanFrame
    return CanFrame(cid, bytes(data))


def main_serve(args) -> int:
    from .cli import plant_config
    res = serve(args.interface, args.channel, nodes=args.nodes, scenario=args.scenario, seed=args.seed,
                bitrate=args.bitrate, port=args.port, duration_s=args.duration, sensor=args.sensor,
                quiet=args.quiet, vessel=getattr(args, "vessel", None), vessel_rao=getattr(args, "vessel_rao", None),
                plant=plant_config(args), firmware=args.firmware.read_bytes() if args.firmware else None,
                cut_power=dict(args.cut_power or []), param_store=args.param_store)
    print(json.dumps(res))
    return 1 if res["plant_error"] else 0
