"""Compensation over CAN in lockstep: the emulator's six drives are the drives
inside six firmware CANopen nodes (``sd_node_*`` of the host library), the
MRU is node 0x30, and the host tool's :class:`stilldeck.master.CompensationMaster`
(the same code as ``stilldeck compensate``) talks to them over the emulated
bus (:mod:`stilldeck_emu.canbus`), everything in simulated time.

Timeline: the CANopen set-up (SDO, NMT, CiA 402 enable) runs in a pre-roll
before t = 0. With a plant that has holding brakes (the non-ideal regime) the
physics runs from power-up at the pre-roll's start: the brakes hold the
platform on the moving deck until the drives release them, after their
enable sequence (current-sensor calibration, alignment, brake release) ran on
the live plant. Without brakes (the ideal regime, the paper comparison) the
plant stays frozen in the pre-roll and its physics starts at t = 0; the drives
are ticked meanwhile on what the frozen plant's sensors read, so their enable
sequence runs before they report Operation Enabled. At t = 0 the MRU starts
streaming and the master ramps in as the direct path does. Per chunk of ``chunk_s`` (default 1 ms, the log period): the bus advances to the
chunk's start (deliveries to the nodes' receive rings, the master, the MRU,
an optional gateway), every node runs ``sd_node_process(dt_us)`` and its
frames go on the bus, then the master and the MRU run. A frame delivered
inside a chunk is handled at the next chunk boundary, as a drive polling its
CAN FIFO every ``chunk_s`` would.

Latency (reported): from the MRU's sample instant to the SYNC at which the
target computed from it is latched by the drives (``latency_ms``), and to
the end of the CSP interpolation, where the leg reference reaches it
(``latency_to_reference_ms``); the master predicts the deck motion ``lead``
ahead (default 2 SYNC cycles) from its last sample to cover it.
"""
from __future__ import annotations

import math
import time

import numpy as np

from .canbus import CanBus, CanFrame, make_bus
from . import mru as mrumod

DEFAULT_CYCLE_MS = 5.0
DEFAULT_CHUNK_S = 0.001
PREROLL_S = 0.6     # the master listens 0.3 s for another master, then sets up (~30 ms)


class FirmwareNodes:
    """Firmware CANopen nodes (one per leg) attached to the emulated bus. On the
    fast bus (canbus_fast.FastCanBus) the nodes are served in C (acceptance
    filter, sd_node_rx, sd_node_process, transmit ring: the same steps as the
    Python path here, which the reference bus uses)."""

    # the parameter store: two 16 KiB banks per node, as the target's flash
    # sectors 2 and 3 (firmware/port/stm32f405/port_f405.h)
    STORE_BANK = 0x4000

    def __init__(self, bus: CanBus, fw, node_ids=(1, 2, 3, 4, 5, 6), filter: bool = True, param_store="ram"):
        self.bus = bus
        self.native = hasattr(bus, "attach_firmware")
        self.filter = filter
        self.ffi, self.lib = fw
        self.node_ids = tuple(node_ids)
        self.nodes = {}            # node-ID -> sd_node_t *
        self.ports = {}            # node-ID -> BusNode
        self._keep = []
        self._rx = self.ffi.new("sd_can_frame_t *")
        self._tx = self.ffi.new("sd_can_frame_t *")
        self.t_last = None
        self._rx_dropped = 0
        self._bus_off_seen = {}
        self.silent = set()        # node-IDs without power: neither receive nor process
        self._cfgs = {}
        self.flash = None          # flash.FlashSet: emulated flash + bootloader per node (serve)
        # parameter store per node (0x1010 / 0x1011, node_store.c) on the host
        # library's NVM (sd_host_nvm): "ram" (kept across the node's reboots in
        # this process), a directory (file DIR/node<N>.nvm per node: kept across
        # runs), or None (no store: 0x1010 aborts 0x08000020)
        self.param_store = param_store
        self._stores = {}
        self.store_status = {}     # node-ID -> SD_STORE_* at its last start (0x2015:1)
        if param_store not in (None, "ram"):
            import os
            if not os.path.isdir(param_store):
                raise ValueError(f"parameter store directory {param_store!r} does not exist")

    def set_powered(self, node_id, on):
        """A drive lost (on=False) or regained power (Simulation.power_listeners)."""
        if on:
            self.silent.discard(node_id)
        elif node_id in self.nodes:
            self.silent.add(node_id)
        if self.native and node_id in self.nodes:
            self.bus.set_silent(f"drive{node_id}", node_id in self.silent)

    @property
    def rx_dropped(self) -> int:
        """Frames a node's receive ring refused (sd_node_rx false)."""
        if self.native:
            return sum(p.rx_dropped for p in self.ports.values())
        return self._rx_dropped

    def reboot(self, node_id):
        """Power back: the node starts from reset (sd_node_init with its config: boot-up
        frame, Pre-operational, the drive's memory cleared). False if not a node here."""
        if node_id not in self.nodes:
            return False
        if self.flash is not None:
            self.flash.boot(self.nodes, node_id, self.nodes[node_id], self._cfgs[node_id], self.silent, self.t_last)
            self._attach_store(node_id)
            return True
        if self.lib.sd_node_init(self.nodes[node_id], node_id, self._cfgs[node_id]) != self.lib.SD_OK:
            raise RuntimeError(f"sd_node_init failed for node {node_id} at its power-up")
        self._attach_store(node_id)
        return True

    def _attach_store(self, nid):
        """Give node nid its parameter store (the stored set, if any, applies now)."""
        if self.param_store is None or nid in self.silent:
            return
        ffi, lib = self.ffi, self.lib
        if nid not in self._stores:
            import os
            nv = ffi.new("sd_host_nvm_t *")
            mem = ffi.new("uint8_t[]", 2 * self.STORE_BANK)
            path = b"" if self.param_store == "ram" else os.fsencode(os.path.join(self.param_store, f"node{nid}.nvm"))
            if lib.sd_host_nvm_init(nv, mem, 2 * self.STORE_BANK, self.STORE_BANK, path) != 0:
                raise RuntimeError(f"node {nid}: parameter store {path.decode()!r} cannot be read")
            port = ffi.new("sd_port_t *")
            lib.sd_host_nvm_port(nv, port)
            self._stores[nid] = (nv, mem, port)
        self.store_status[nid] = int(lib.sd_node_set_param_store(self.nodes[nid], self._stores[nid][2], 0,
                                                                 self.STORE_BANK))

    def drive_factory(self, leg, cfg):
        """For Simulation(drive_factory=...): the drive inside node ``leg``."""
        ffi, lib = self.ffi, self.lib
        if leg not in self.node_ids:
            raise ValueError(f"leg {leg} has no CANopen node (nodes {self.node_ids})")
        size = lib.sd_node_size()
        buf = ffi.new("uint64_t[]", (size + 7) // 8)
        self._keep.append(buf)
        node = ffi.cast("sd_node_t *", buf)
        rc = lib.sd_node_init(node, leg, cfg)
        if rc != lib.SD_OK:
            raise RuntimeError(f"sd_node_init failed for node {leg} ({rc})")
        self.nodes[leg] = node
        self._cfgs[leg] = cfg
        if self.flash is not None:
            # emulated flash and bootloader (serve --firmware): the nodes are served
            # from Python, where the flash model sees their frames and power cuts
            self.native = False
            self.flash.boot(self.nodes, leg, node, cfg, self.silent)
        self._attach_store(leg)
        if self.native:
            self.ports[leg] = self.bus.attach_firmware(f"drive{leg}", node, leg, fw_ffi=ffi, filter=self.filter,
                                                       max_queue=256)
        else:
            self.ports[leg] = self.bus.attach(f"drive{leg}", self._receiver(node), max_queue=256)
        return lib.sd_node_drive(node)

    @staticmethod
    def accepts(node_id: int, can_id: int) -> bool:
        """The acceptance filter of a drive's CAN controller: NMT, SYNC, its own
        RPDOs and SDO requests (predefined connection set) and every heartbeat
        (the consumer watches the master's) and every EMCY (the drives consume
        each other's, 0x1028). Saves the work of handing the other nodes'
        PDOs to every drive; a drive whose PDO COB-IDs are moved off the
        predefined set needs ``filter=False``. (hil_can.c's hil_can_fw_accepts
        is the same filter.)"""
        if can_id == 0x000 or 0x080 <= can_id <= 0x0FF or can_id >= 0x700:
            return True
        return (can_id & 0x7F) == node_id and (0x200 <= can_id < 0x580 and (can_id & 0x80) == 0
                                              or can_id == 0x600 + node_id)

    def _receiver(self, node):
        ffi, lib, f = self.ffi, self.lib, self._rx
        nid = int(lib.sd_node_id(node))
        accepts = self.accepts if self.filter else (lambda n, c: True)

        def on_rx(frame: CanFrame, t):
            if not accepts(nid, frame.can_id) or nid in self.silent:
                return
            f.id = frame.can_id
            f.dlc = frame.dlc
            f.rtr = 1 if frame.rtr else 0
            ffi.memmove(f.data, frame.data.ljust(8, b"\0"), 8)
            if not lib.sd_node_rx(node, f):
                self._rx_dropped += 1
        return on_rx

    def process(self, t):
        """Run every node's deferred processing for the time since the last call
        and move their frames onto the bus (queued at t)."""
        dt_us = 0 if self.t_last is None else int(round((t - self.t_last) * 1e6))
        self.t_last = t
        if self.native:
            self.bus.process_firmware(t, dt_us)
            return
        for nid, node in self.nodes.items():
            if nid not in self.silent:
                self._process_one(nid, node, dt_us, t)
            if self.flash is not None:
                self.flash.poll(self.nodes, nid, node, self.silent, t)

    def _process_one(self, nid, node, dt_us, t):
        lib, ffi, f = self.lib, self.ffi, self._tx
        port = self.ports[nid]
        # the controller's state, as a target's CAN driver reports it: bus-off
        # now or since the last pass (a short one is not missed)
        off = port.bus_off or port.bus_off_events != self._bus_off_seen.get(nid, 0)
        self._bus_off_seen[nid] = port.bus_off_events
        lib.sd_node_can_status(node, lib.SD_CAN_BUS_OFF if off else 0)
        lib.sd_node_process(node, dt_us)
        if port.bus_off:
            return                        # frames wait in the node (EMCY only) until it is back
        while lib.sd_node_tx_pop(node, f):
            if self.flash is not None and self.flash.dead(nid):
                continue                  # power cut while writing flash: the frame never leaves
            dlc = min(int(f.dlc), 8)
            data = b"" if f.rtr else bytes(ffi.buffer(f.data, 8))[:dlc]
            port.send(CanFrame(int(f.id) & 0x7FF, data, rtr=bool(f.rtr), dlc=dlc), t)


class CanLoop:
    """Everything on the bus side of one lockstep run; serves as the
    Simulation's setpoint source (``start(sim)``, ``step(sim, t)``)."""

    def __init__(self, scenario, *, seed=0, bitrate=1_000_000, cycle_ms=DEFAULT_CYCLE_MS, chunk_s=DEFAULT_CHUNK_S,
                 ramp_s=1.0, lead_ms=None, node_ids=(1, 2, 3, 4, 5, 6), fw=None, master_kw=None,
                 preroll_s=PREROLL_S, realtime=False, loss=0.0, errors=0.0, engine=None, commission=None,
                 raise_on_fault=True, mru_in_preroll=False, home=None):
        from . import fw as fwmod
        from stilldeck.master import CompensationMaster, EstimatorAdapter
        self.fw = fw or fwmod.load()
        self.scenario = scenario
        self.chunk_s = chunk_s
        # commissioning (stilldeck.commission, the code of `stilldeck commission`)
        # before the CANopen set-up: Commissioner keywords plus budget_s, the
        # pre-roll time it may take (the plant runs from power-up before it)
        self.commission_kw = None if commission is None else dict(commission)
        self.commission_budget_s = 0.0 if commission is None else float(self.commission_kw.pop("budget_s", 300.0))
        self.commission_results = None
        self.commission_s = None
        # homing (stilldeck.commission.home_all: every leg together, then to
        # mid-stroke) before the CANopen set-up: home_all keywords plus budget_s
        self.home_kw = None if home is None else dict(home)
        self.home_budget_s = 0.0 if home is None else float(self.home_kw.pop("budget_s", 120.0))
        self.home_results = None
        self.setup_s = preroll_s
        self.preroll_s = preroll_s + self.commission_budget_s + self.home_budget_s
        # engine: "fast" (C, the default) or "reference" (canbus.CanBus): bit-identical runs
        self.bus = make_bus(bitrate, "realtime" if realtime else "lockstep", engine=engine, seed=seed,
                            load_window_s=0.1)
        self.bus.now = self.bus.free_at = self.bus.t_stats0 = -self.preroll_s
        self.bus.reset_stats()
        # fault injection during the run (t >= 0): random lost frames and
        # corrupted frames (error frame + retransmission), seeded
        self.loss, self.errors = loss, errors
        # False: a master that stopped on a fault does not end the run (the fault
        # campaign watches the platform come to rest and brake after it)
        self.raise_on_fault = raise_on_fault
        self.master_dead = False         # kill_master(): the master process is gone
        self._jitter = None              # sync_jitter(): (rng, max delay s, present delay s)
        self._babbler = None             # babble(): (port, frame)
        self.nodes = FirmwareNodes(self.bus, self.fw, node_ids)
        self.master_port = self.bus.attach("master", self._master_rx, max_queue=256)
        self.mru_port = self.bus.attach("mru", self._mru_rx, max_queue=16, accept=mrumod.ACCEPT)
        self.mru_sample_t = {}
        kw = dict(master_kw or {})
        # mru_in_preroll: the MRU streams from the pre-roll's start (as a real one does
        # from power-up), so a master whose drives finish their enable sequence
        # early in a long pre-roll (brakes, commissioning) ramps in before t = 0; the
        # estimator's warm-up then ends where the stream starts
        self.mru_in_preroll = mru_in_preroll
        est_kw = {"warmup_end_s": -preroll_s} if mru_in_preroll else {}
        # SYNC one chunk after each MRU sample (the sample is then at the master),
        # lead = 2 cycles + one chunk (the drives handle the SYNC at the next chunk)
        kw.setdefault("sync_phase_s", chunk_s)
        self.master = CompensationMaster(
            self._master_send, nodes=node_ids, cycle_s=cycle_ms * 1e-3,
            lead_s=(2 * cycle_ms * 1e-3 + chunk_s) if lead_ms is None else lead_ms * 1e-3, ramp_s=ramp_s,
            predictor=EstimatorAdapter(scenario.make_estimator(**est_kw)), sync_watchdog=True, **kw)
        self.mru = mrumod.MruNode(self._mru_send, scenario, seed=seed,
                                  t_start=-preroll_s if mru_in_preroll else 0.0)
        self.gateways = []
        self.sync_times = []
        self.mru_rx_delay = []
        self.bus.tap(self._tap, ids=(0x080, mrumod.TPDO1_COB))
        self.started = False

    # -- bus glue --------------------------------------------------------------
    def _master_send(self, can_id, data):
        if self.master_dead:
            return
        if self._jitter is None:
            self.master_port.send(CanFrame(can_id, bytes(data)))
            return
        rng, span, _ = self._jitter
        if can_id == 0x080:               # a new cycle: its frames all leave late by one draw
            self._jitter = (rng, span, rng.uniform(0.0, span))
        self.master_port.send(CanFrame(can_id, bytes(data)), self.bus.now + self._jitter[2])

    def _master_rx(self, frame, t):
        if not self.master_dead:
            self.master.on_frame(frame.can_id, frame.data, t)

    # -- fault hooks (the fault campaign, stilldeck_emu.campaign) -----------------
    def kill_master(self):
        """The master process dies now: it sends nothing more (no SYNC, heartbeat,
        targets; what it had queued in its controller is dropped) and hears nothing."""
        self.master_dead = True
        self.master_port.clear_queue()

    def sync_jitter(self, jitter_s, seed=0):
        """The master's cycle jitters by +-jitter_s: every cycle's frames (its SYNC
        and the targets after it) leave uniformly 0..2 jitter_s late, i.e. +-jitter_s
        around a mean delay of jitter_s (a master that knows its mean latency adds
        it to its lead). None or 0: off."""
        import random
        self._jitter = (random.Random(seed), 2.0 * jitter_s, 0.0) if jitter_s else None

    def babble(self, can_id=0x001, data=b"\xff" * 8):
        """A babbling node from now on: back-to-back frames with can_id (default
        0x001, above every CANopen object but NMT) from its own controller,
        refilled every tick so its queue never runs dry. babble(None) stops it."""
        if can_id is None:
            if self._babbler is not None:
                self._babbler[0].clear_queue()
            self._babbler = None
            return
        port = self.bus.nodes.get("babbler") or self.bus.attach("babbler", None, queue="fifo", max_queue=64)
        self._babbler = (port, CanFrame(can_id, bytes(data)))

    def _babble(self, t):
        port, frame = self._babbler
        while port.queued < 32:
            port.send(frame, t)

    def _mru_send(self, can_id, data, t):
        if can_id == mrumod.TPDO1_COB:
            self.mru_sample_t[data[6]] = t
        self.mru_port.send(CanFrame(can_id, bytes(data)), t)

    def _mru_rx(self, frame, t):
        self.mru.on_frame(frame.can_id, frame.data, t)

    def _tap(self, d):
        if d.frame.can_id == 0x080:
            self.sync_times.append(d.t_end)
        elif d.frame.can_id == mrumod.TPDO1_COB:
            self.mru_rx_delay.append(d.t_end - self.mru_sample_t.get(d.frame.data[6], d.t_queued))

    def tick(self, t):
        """One lockstep step at time t (see the module docstring)."""
        for g in self.gateways:
            g.poll()
        if self._babbler is not None:
            self._babble(t)
        self.bus.advance_to(t)
        self.nodes.process(t)
        if not self.master_dead:
            self.master.poll(t)
        if t >= 0 or self.mru_in_preroll:
            self.mru.poll(t)
        if self.master.state == "fault" and self.raise_on_fault:
            raise RuntimeError(f"compensation master: {self.master.error}")

    # -- Simulation setpoint source -------------------------------------------------
    def start(self, sim):
        """The pre-roll: CANopen set-up up to t = 0; the plant runs meanwhile if it
        has brakes (sim.physics_in_preroll), else it stays frozen."""
        sim.power_listeners.append(self.nodes.set_powered)
        self.mru.deck = sim.true_deck_block      # the MRU measures the deck the plant moves on
        if self.commission_kw is not None:
            self._commission(sim)
        elif self.home_kw is not None:
            self._home(sim)
        n = int(round(self.setup_s / self.chunk_s))
        hold = int(round(self.chunk_s * sim.cfg.current_hz))
        for k in range(n):
            t = -self.setup_s + k * self.chunk_s
            self.tick(t)
            if sim.physics_in_preroll:
                sim.advance_plant(t + self.chunk_s)
            else:
                sim.hold_drives(hold)          # the drives' enable sequence, plant frozen
        ok = ("ramp-in", "run") if self.mru_in_preroll else ("enable",)
        if self.master.state not in ok or any(st.state != "OPERATION ENABLED"
                                                 for st in self.master.nodes.values()):
            raise RuntimeError(f"CANopen set-up not finished in the {self.preroll_s:g} s pre-roll "
                               f"(master state {self.master.state})")
        self.bus.advance_to(0.0)
        self.bus.reset_stats()       # bus load and latency over the run itself
        if self.loss:
            self.bus.inject.lose(self.loss)
        if self.errors:
            self.bus.inject.corrupt(self.errors)
        self.started = True

    def step(self, sim, t):
        self.tick(t)

    def _commission(self, sim):
        """Commission every drive in turn from the plant's power-up (-preroll_s)
        by SDO, then wait, brakes holding, until the CANopen set-up at -setup_s."""
        from stilldeck.commission import commission_all
        from .lockstep_sdo import LockstepSdo
        link = LockstepSdo(self.bus, self.nodes, sim, -self.preroll_s, chunk_s=self.chunk_s)
        self.commission_results, err = commission_all(link, self.nodes.node_ids, **self.commission_kw)
        self.commission_s = link.t + self.preroll_s
        if err is not None:
            raise RuntimeError(f"commissioning: {err}")
        if link.t > -self.setup_s + 1e-9:
            raise RuntimeError(f"commissioning took {self.commission_s:.1f} s, more than its "
                               f"{self.commission_budget_s:g} s budget")
        self._idle_until_setup(link)

    def _idle_until_setup(self, link):
        idle = -self.setup_s - link.t          # brakes holding, drives off: 10 ms chunks
        link.chunk_s = 0.01
        link.sleep(idle - idle % 0.01)
        link.chunk_s = self.chunk_s
        link.sleep(-self.setup_s - link.t)

    def _home(self, sim):
        """Home every drive together from the plant's power-up (-preroll_s) by
        SDO (stilldeck.commission.home_all), legs to mid-stroke, brakes closed;
        then wait until the CANopen set-up at -setup_s."""
        from stilldeck.commission import home_all
        from .lockstep_sdo import LockstepSdo
        link = LockstepSdo(self.bus, self.nodes, sim, -self.preroll_s, chunk_s=self.chunk_s)
        try:
            self.home_results = home_all(link, self.nodes.node_ids, **self.home_kw)
        except Exception as e:
            raise RuntimeError(f"homing over CAN: {e}") from None
        if link.t > -self.setup_s + 1e-9:
            raise RuntimeError(f"homing took {self.home_results['duration_s']:.1f} s, more than its "
                               f"{self.home_budget_s:g} s budget")
        sim.preroll.update({"homing_over_can_s": self.home_results["duration_s"],
                            "home_count_repeat": [r["home_count_repeat"] for r in self.home_results["nodes"]],
                            "home_offset_um": [r["home_offset_um"] for r in self.home_results["nodes"]],
                            "position_um": [r["position_um"] for r in self.home_results["nodes"]]})
        self._idle_until_setup(link)

    # -- results -----------------------------------------------------------------------
    def latency(self):
        """(to latch, to reference) in ms, means over the cycles with a sample."""
        syncs = np.asarray(self.sync_times)
        lat = []
        for t_sync, _t_meas, cnt in self.master.trace:
            if cnt is None or cnt not in self.mru_sample_t:
                continue
            t_s = self.mru_sample_t[cnt]
            if t_s > t_sync:     # counter wrapped onto a newer sample
                continue
            i = np.searchsorted(syncs, t_sync + 0.5 * self.master.cycle_s)
            if i >= len(syncs):
                continue
            # handled by the node at the first chunk boundary after delivery
            t_latch = math.ceil(syncs[i] / self.chunk_s - 1e-9) * self.chunk_s
            lat.append(t_latch - t_s)
        if not lat:
            return None, None
        m = 1e3 * float(np.mean(lat))
        return m, m + self.master.cycle_s * 1e3

    def summary(self) -> dict:
        s = self.bus.stats()
        lat, lat_ref = self.latency()
        return {
            "bus_load": round(s["bus_load"], 4),
            "bus_load_max_100ms": round(s["max_window_load"], 4),
            "latency_ms": None if lat is None else round(lat, 3),
            "latency_to_reference_ms": None if lat_ref is None else round(lat_ref, 3),
            "mru_to_master_ms": round(1e3 * float(np.mean(self.mru_rx_delay)), 4) if self.mru_rx_delay else None,
            "can": {
                "bitrate": s["bitrate"], "cycle_ms": self.master.cycle_s * 1e3,
                "lead_ms": self.master.lead_s * 1e3, "frames": s["frames"],
                "frames_per_s": round(s["frames"] / max(s["elapsed_s"], 1e-9), 1),
                "queue_latency_mean_us": round(s["queue_latency_mean_us"], 2),
                "queue_latency_max_us": round(s["queue_latency_max_us"], 2),
                "error_frames": s["error_frames"], "lost_frames": s["lost_frames"],
                "master": self.master.stats(), "node_rx_dropped": self.nodes.rx_dropped,
            },
        }


def run(scenario, controller="pid", *, seed=0, duration_s=10.0, sim_config=None, cycle_ms=DEFAULT_CYCLE_MS,
        chunk_s=DEFAULT_CHUNK_S, bitrate=1_000_000, lead_ms=None, progress=None, fw=None, loss=0.0, errors=0.0,
        feedforward=True, envelope_policy="saturate", engine=None):
    """One lockstep run over CAN; returns (RunResult, summary dict). engine: the
    CAN bus, "fast" (default) or "reference" (canbus.make_bus)."""
    from .sim import SimConfig, Simulation, homing_preroll_s, needs_homing
    cfg = sim_config or SimConfig()
    cfg.chunk_s = chunk_s
    home = None
    if needs_homing(cfg.plant):
        # the legs stood anywhere at power-up: the drives home together over the
        # bus (stilldeck.commission.home_all) before the master's set-up; the
        # budget is the direct path's homing bound from the drive configuration
        from . import fw as fwmod
        fw = fw or fwmod.load()
        c = fw[0].new("sd_drive_config_t *")
        fw[1].sd_drive_default_config(c)
        for k, v in cfg.config_overrides.items():
            setattr(c, k, v)
        home = {"budget_s": homing_preroll_s(c) + 5.0}
    loop = CanLoop(scenario, seed=seed, bitrate=bitrate, cycle_ms=cycle_ms, chunk_s=chunk_s, ramp_s=cfg.ramp_s,
                   lead_ms=lead_ms, fw=fw, loss=loss, errors=errors,
                   master_kw={"feedforward": feedforward, "envelope_policy": envelope_policy},
                   engine=engine, home=home)
    sim = Simulation(scenario, controller, seed=seed, config=cfg, drive_factory=loop.nodes.drive_factory,
                     setpoint_source=loop, fw=loop.fw)
    res = sim.run(duration_s, progress=progress)
    return res, loop.summary()


# ---------------------------------------------------------------------------
# figures: python -m stilldeck_emu.via_can [--duration S] [--realtime]

def compare_direct(duration_s=10.0, cases=None, controllers=("pid", "bppid"), seed=0, progress=True):
    """RMSE over CAN against direct calls for each case and controller."""
    import sys
    from .scenarios import SCENARIOS, make_scenario
    from .sim import Simulation
    rows = []
    for case in cases or SCENARIOS:
        for ctl in controllers:
            if progress:
                print(f"{case} / {ctl}: direct, then over CAN ({duration_s:g} s) ...", file=sys.stderr, flush=True)
            d = Simulation(make_scenario(case, seed=seed), ctl, seed=seed).run(duration_s, progress=False).to_json()
            res, s = run(make_scenario(case, seed=seed), ctl, seed=seed, duration_s=duration_s, progress=False)
            c = res.to_json()
            rows.append({"case": case, "controller": ctl, "direct": d["rmse"], "can": c["rmse"],
                         "uncompensated": c["uncompensated_rmse"], "bus_load": s["bus_load"],
                         "bus_load_max_100ms": s["bus_load_max_100ms"], "latency_ms": s["latency_ms"],
                         "latency_to_reference_ms": s["latency_to_reference_ms"],
                         "realtime_factor_can": c["realtime_factor"], "realtime_factor_direct": d["realtime_factor"]})
    return rows


def format_compare(rows) -> str:
    out = [f"{'case':<16}{'ctl':<6}{'direction':<12}{'direct RMSE':>12}{'CAN RMSE':>12}{'diff':>9}"
           f"{'bus load':>10}{'latency ms':>12}"]
    for r in rows:
        for k, label in (("heave_mm", "heave mm"), ("roll_deg", "roll deg"), ("pitch_deg", "pitch deg")):
            d, c = r["direct"][k], r["can"][k]
            out.append(f"{r['case']:<16}{r['controller']:<6}{label:<12}{d:>12.4g}{c:>12.4g}"
                       f"{(c - d) / d * 100 if d else 0:>8.1f}%{r['bus_load']:>10.3f}{r['latency_ms']:>12.2f}")
    return "\n".join(out)


def realtime_check(duration_s=8.0, scenario="regular", port=None):
    """serve and stilldeck compensate in two processes over udp_multicast."""
    import json
    import os
    import random
    import subprocess
    import sys
    port = port or 45000 + random.randrange(5000)
    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    serve = subprocess.Popen([sys.executable, "-m", "stilldeck_emu.cli", "serve", "-i", "udp_multicast", "--port",
                              str(port), "--scenario", scenario, "--duration", str(duration_s + 20), "--quiet"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=repo)
    try:
        time.sleep(1.5)
        comp = subprocess.run([sys.executable, "-m", "stilldeck.cli", "-i", "udp_multicast", "--port", str(port),
                               "--json", "compensate", "--duration", str(duration_s), "--ramp-s", "0.5",
                               "--max-s", str(duration_s + 15)],
                              capture_output=True, text=True, timeout=duration_s + 30, cwd=repo)
    finally:
        serve.terminate()
        out, err = serve.communicate(timeout=30)
    if comp.returncode != 0:
        raise RuntimeError("compensate failed: " + comp.stderr.strip().splitlines()[-1])
    return json.loads(comp.stdout), json.loads(out)


def main(argv=None):
    import argparse
    import json
    ap = argparse.ArgumentParser(prog="python -m stilldeck_emu.via_can",
                                 description="Figures of compensation over CAN: RMSE against direct calls, bus "
                                 "load and latency (lockstep), or the real-time serve + compensate check.")
    ap.add_argument("--duration", type=float, default=10.0, help="seconds per run (default 10)")
    ap.add_argument("--realtime", action="store_true", help="serve + stilldeck compensate over udp_multicast")
    ap.add_argument("--cases", default=None, help="comma-separated scenarios (default all four)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if not args.duration > 0:
        ap.error("--duration must be positive")
    if args.realtime:
        comp, srv = realtime_check(args.duration)
        win = [w for w in srv["windows"] if w["enabled_fraction"] == 1.0 and w["rms_heave_mm"] is not None]
        if args.json:
            print(json.dumps({"compensate": comp, "serve": srv}))
            return 0
        print("real time, serve + stilldeck compensate over udp_multicast (regular):")
        for w in win:
            print(f"  t={w['t_s']:5.1f} s residual heave {w['rms_heave_mm']:.3f} mm (deck {w['uncomp_heave_mm']:.1f}),"
                  f" roll {w['rms_roll_deg']:.4f} deg, pitch {w['rms_pitch_deg']:.4f} deg (deck "
                  f"{w['uncomp_roll_deg']:.3f})")
        p = srv["pacer"]
        print(f"  serve: realtime ratio {srv['realtime_ratio']}, CPU {srv['cpu_per_sim_s'] * 100:.0f} % of a core "
              f"per simulated second, late chunks {p['late_fraction'] * 100:.1f} %, lag max {p['max_lag_ms']:.1f} ms "
              f"mean {p['mean_lag_ms']:.2f} ms, scheduling {srv['scheduling']}")
        print(f"  compensate: cycles {comp['cycles']}, overruns {comp['overruns']}, MRU lost {comp['mru_lost']}, "
              f"latency estimate {comp['latency_est_ms']:.2f} ms, scheduling {comp['scheduling']}")
        return 0
    cases = args.cases.split(",") if args.cases else None
    if cases:
        from .scenarios import SCENARIOS
        bad = [c for c in cases if c not in SCENARIOS]
        if bad:
            ap.error("unknown scenario %s; choose from %s" % (", ".join(bad), ", ".join(SCENARIOS)))
    rows = compare_direct(args.duration, cases)
    if args.json:
        print(json.dumps(rows))
    else:
        print(f"RMSE over CAN (lockstep, SYNC 5 ms, 1 Mbit/s) against direct calls, {args.duration:g} s runs:")
        print(format_compare(rows))
    return 0


if __name__ == "__main__":
    import sys
    sys.exit(main())
