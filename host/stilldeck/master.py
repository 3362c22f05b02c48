"""The motion-compensation master: one class used both by ``stilldeck
compensate`` (real time, python-can) and by ``stilldeck-emu run --via-can``
(lockstep, the emulated bus in simulated time).

It is transport-agnostic: it sends through ``send(can_id, data)``, is told
about every received frame through :meth:`CompensationMaster.on_frame` and is
given the time through :meth:`CompensationMaster.poll`, which returns when it
wants to be called next. Nothing in it sleeps or blocks.

What it does (CiA 301 / CiA 402 master; docs/host-tool.md has the figures):

0. listen ``listen_s`` before sending anything: another master's SYNC
   (0x080) or heartbeat (0x77F) -> refuse (``MasterError`` kind ``busy``),
   the running master is left alone;
1. set-up, all drives in parallel, by expedited SDO in pre-operational:
   heartbeat producer 0x1017, consumer of the master's heartbeat 0x1016:1,
   mode 0x6060 = 8 (cyclic synchronous position), interpolation period
   0x60C2, SYNC supervision 0x1006, TPDO1/TPDO2 transmission types; then it
   reads the limits it must respect: soft limits 0x607D, speed clamp
   0x2005:4, synchronised-stop time 0x2010:1 (contract section 2; the
   default 100 ms when a drive does not have it);
2. NMT start, SYNC running, targets = the drives' actual positions (no jump),
   CiA 402 transitions by RPDO1 controlword to Operation Enabled (a latched
   fault is reset once; if it stays, that is an error);
3. ramp in (smoothstep over ``ramp_s``) to the leg lengths that cancel the
   deck motion measured by the MRU (node 0x30, TPDO1 0x1B0), predicted
   ``lead_s`` ahead to cover the pipeline (a target sent after SYNC k is
   latched at SYNC k+1 and reached by the interpolation at SYNC k+2), through
   the workspace limiter (:mod:`stilldeck.workspace`): never a target outside
   the soft limits less the stopping distance, never faster than the legs;
4. every cycle: SYNC, then RPDO2 (target position + velocity offset) per drive;
5. supervision, with ride-through of isolated losses: a drive is lost after
   ``heartbeat_timeout_s`` without heartbeat (10 periods at 100 ms) or
   ``tpdo_timeout_s`` without TPDO1 (20 cycles at 5 ms: an unpowered drive
   sends nothing, not even an EMCY; 20 lost in a row at 10 % random loss is
   1e-20 per cycle); the MRU after
   ``mru_timeout_s`` (meanwhile the prediction is extrapolated at most
   ``mru_extrapolate_s`` beyond its usual horizon and then held, smoothly);
   every MRU sample passes the plausibility gate (:mod:`stilldeck.mru_gate`:
   range ends, value, rate and acceleration bounds) before the predictor sees
   it; a rejected one counts as not received, so ``mru_timeout_s`` without a
   plausible sample is the same loss as a silent MRU;
   a drive leaving Operation Enabled, its EMCY, its boot-up, another master's
   SYNC or heartbeat stop at once. Any of them -> the coordinated stop;
6. coordinated stop (:meth:`abort`, or any supervision error): every leg on
   the same synchronised stop along the commanded path (velocity ramped
   linearly to zero over the drives' stop time: the top keeps its pose
   relative to the deck consistent), as CSP targets to the drives still
   enabled and, when the drives have the synchronised stop (0x2010), also a
   quick stop to all at once; supervision continues until every leg is still;
7. hand-back, on every exit path (``stop()`` after the ramp-out to neutral,
   or after the coordinated stop): Disable Voltage to every drive (the drive
   engages its brake before its power stage goes off), heartbeat consumer
   0x1016:1 and SYNC supervision 0x1006 disarmed, NMT pre-operational, SYNC
   and heartbeat off. Every drive then is in SWITCH ON DISABLED (FAULT if it
   faulted: the master does not reset a fault it did not see cleared),
   braked, pre-operational, supervising nothing.
"""
from __future__ import annotations

import collections
import dataclasses
import math
import struct

import numpy as np

from . import cia402
from . import kinematics
from . import workspace
from .mru_gate import GateConfig, MruGate
from .errors import abort_meaning
from .estimator import OnlineDeckEstimator

MRU_NODE = 0x30
MRU_COB = 0x180 + MRU_NODE          # 0x1B0
MASTER_NODE = 0x7F
MASTER_HB_COB = 0x700 + MASTER_NODE
SYNC_COB = 0x080
NMT_START, NMT_STOP, NMT_PREOP, NMT_RESET, NMT_RESET_COMM = 0x01, 0x02, 0x80, 0x81, 0x82
MOTION_STATES = ("ramp-in", "run", "ramp-out", "settle")
OFF_STATES = ("SWITCH ON DISABLED", "FAULT", "NOT READY TO SWITCH ON")
# EMCY codes that do not mean "this drive is leaving Operation Enabled": error reset,
# RPDO too short (one bad frame, the next good one clears it), CAN overrun / error passive
EMCY_WARNINGS = (0x0000, 0x8210, 0x8110, 0x8120)
NO_OBJECT_ABORTS = (0x06020000, 0x06090011)
MRU_CLOCK_WINDOW = 40               # MRU frames (0.2 s at 200 Hz) for the sample-clock estimate


def decode_mru(data: bytes):
    """MRU TPDO1: heave int16 [10 um], roll int16 [10 urad], pitch int16 [10 urad],
    counter u8, status u8 (bit0 valid) -> (heave_m, roll_rad, pitch_rad, counter, valid)."""
    if len(data) < 8:
        raise ValueError(f"MRU frame of {len(data)} bytes, expected 8")
    h, r, p, cnt, st = struct.unpack_from("<hhhBB", data)
    return h * 1e-5, r * 1e-5, p * 1e-5, cnt, bool(st & 1)


def smoothstep(x: float) -> tuple[float, float]:
    """(s, ds/dx) of 3x^2 - 2x^3 on [0, 1]."""
    x = min(max(x, 0.0), 1.0)
    return x * x * (3 - 2 * x), 6 * x * (1 - x)


class DeckPredictor:
    """Default deck-motion predictor: least-squares quadratic over the last
    ``window`` MRU samples per channel, evaluated at the wanted time (value and
    rate). Lag: none for motion that is quadratic over the window (40 ms at
    200 Hz); noise is averaged over the window."""

    def __init__(self, window: int = 8):
        self.window = window
        self.t: list[float] = []
        self.y: list[tuple[float, float, float]] = []

    def update(self, t, heave_m, roll_rad, pitch_rad):
        self.t.append(t)
        self.y.append((heave_m, roll_rad, pitch_rad))
        if len(self.t) > self.window:
            del self.t[0], self.y[0]

    @property
    def ready(self):
        return len(self.t) >= 1

    def predict_at(self, t):
        ts = np.asarray(self.t)
        ys = np.asarray(self.y)
        n = len(ts)
        if n == 1:
            return (*ys[0], 0.0, 0.0, 0.0)
        deg = 2 if n >= 4 else 1
        x = ts - ts[-1]
        coef = np.polyfit(x, ys, deg)                      # (deg+1, 3)
        dx = t - ts[-1]
        pos = sum(coef[k] * dx ** (deg - k) for k in range(deg + 1))
        vel = sum((deg - k) * coef[k] * dx ** (deg - k - 1) for k in range(deg))
        return (*pos, *vel)


class EstimatorAdapter:
    """Use an estimator with ``update(t, h, r, p)`` and ``predict(t_ahead)``
    (relative to its last update, returning h, r, p and their rates) as the
    predictor. The emulator uses it to give the master its scenario's
    estimator in lockstep runs (a labelled upper bound: it knows the sea)."""

    def __init__(self, est):
        self.est = est
        self.t_last = None

    def update(self, t, h, r, p):
        self.est.update(t, h, r, p)
        self.t_last = t

    @property
    def ready(self):
        return self.t_last is not None

    def predict_at(self, t):
        return tuple(float(v) for v in self.est.predict(t - self.t_last))


@dataclasses.dataclass
class NodeStatus:
    node: int
    statusword: int | None = None
    position_um: int | None = None
    velocity_um_s: int | None = None
    torque_permille: int | None = None
    t_tpdo: float | None = None
    t_heartbeat: float | None = None
    nmt_state: int | None = None
    emcy: list = dataclasses.field(default_factory=list)
    start_um: float = 0.0
    still_count: int = 0            # consecutive TPDO1 with (almost) no motion
    t_tpdo2: float | None = None
    answered: bool = False          # answered an SDO at set-up (worth an SDO at hand-back)

    @property
    def state(self):
        return None if self.statusword is None else cia402.state_of(self.statusword)


class MasterError(RuntimeError):
    def __init__(self, kind: str, message: str, node: int | None = None):
        super().__init__(message)
        # kind: no-node, fault, sdo-abort, supervision, busy (another master), interrupted
        self.kind, self.node = kind, node


class _Wait:
    def __init__(self, cond, timeout_s, what, kind="no-node", soft=False):
        self.cond, self.timeout_s, self.what, self.kind, self.soft = cond, timeout_s, what, kind, soft
        self.deadline = None
        self.timed_out = False


class CompensationMaster:
    # states: init, listen, setup, enable, ramp-in, run, ramp-out, settle, stopping, handback, done, fault
    def __init__(self, send, *, nodes=(1, 2, 3, 4, 5, 6), cycle_s=0.004, lead_s=None, ramp_s=1.0,
                 settle_s=0.5, duration_s=None, predictor=None, mru_latency_s=130e-6, heartbeat_ms=100,
                 master_heartbeat_ms=100, consumer_timeout_ms=1000, sync_watchdog=False, tpdo2_every=4,
                 sdo_timeout_s=0.5, mru_timeout_s=0.1, mru_rate_hz=200.0, neutral_tolerance_um=1000,
                 heartbeat_timeout_s=1.0, tpdo_timeout_s=0.1, state_timeout_s=2.0,
                 sync_phase_s=None, feedforward=True, log=None, listen_s=0.3, envelope_policy="saturate",
                 envelope_config=None, mru_extrapolate_s=0.05, still_um=25, still_speed_um_s=5000,
                 still_timeout_s=1.0, mru_gate=None):
        if not 0.0005 <= cycle_s <= 0.1:
            raise ValueError(f"cycle {cycle_s * 1e3:g} ms outside 0.5..100 ms")
        if envelope_policy not in workspace.POLICIES:
            raise ValueError(f"envelope policy must be one of {', '.join(workspace.POLICIES)}, "
                             f"got {envelope_policy!r}")
        if not 0.0 <= listen_s <= 10.0:
            raise ValueError(f"listen time {listen_s:g} s outside 0..10 s")
        self.send = send
        self.feedforward = feedforward   # False: targets only, velocity offset 0x60B1 = 0
        if any(not 1 <= n <= 6 for n in nodes):
            raise ValueError(f"drive node-IDs are the legs 1..6, got {list(nodes)}")
        self.nodes = {n: NodeStatus(n) for n in nodes}
        self._leg_index = [n - 1 for n in self.nodes]
        self.cycle_s = cycle_s
        self.lead_s = 2 * cycle_s if lead_s is None else lead_s
        self.ramp_s, self.settle_s, self.duration_s = ramp_s, settle_s, duration_s
        self.predictor = predictor if predictor is not None else OnlineDeckEstimator()
        # the MRU plausibility gate: a MruGate, a GateConfig for one, or None for the defaults
        if mru_gate is not None and not isinstance(mru_gate, (MruGate, GateConfig)):
            raise ValueError(f"mru_gate must be a MruGate or a GateConfig, got {type(mru_gate).__name__}")
        self.mru_gate = mru_gate if isinstance(mru_gate, MruGate) else MruGate(mru_gate)
        self.mru_latency_s = mru_latency_s
        self.mru_period_s = 1.0 / mru_rate_hz
        self.mru_extrapolate_s = mru_extrapolate_s
        self.heartbeat_timeout_s, self.tpdo_timeout_s = heartbeat_timeout_s, tpdo_timeout_s
        self.state_timeout_s = state_timeout_s
        self.sync_phase_s = sync_phase_s   # SYNC at phase + k * cycle (None: from NMT start)
        self.heartbeat_ms, self.master_heartbeat_ms = heartbeat_ms, master_heartbeat_ms
        self.consumer_timeout_ms, self.sync_watchdog = consumer_timeout_ms, sync_watchdog
        self.tpdo2_every, self.sdo_timeout_s, self.mru_timeout_s = tpdo2_every, sdo_timeout_s, mru_timeout_s
        self.neutral_tolerance_um = neutral_tolerance_um
        self.listen_s = listen_s
        self.envelope_policy, self.envelope_config = envelope_policy, envelope_config
        self.still_um, self.still_speed_um_s, self.still_timeout_s = still_um, still_speed_um_s, still_timeout_s
        self.log = log or (lambda msg: None)
        self.state = "init"
        self.error: MasterError | None = None
        self.now = -math.inf
        self._gen = None
        self._wait: _Wait | None = None
        self._sdo_resp: dict[int, bytes] = {}
        self._sdo_pending: dict[int, bytes] = {}    # node -> multiplexer (index LE, sub) asked for
        self._sync_on = False
        self._hb_on = False
        self._next_sync = None
        self._next_hb = -math.inf
        self._stop_requested = False
        self._t_ramp = None
        self._t_prev_cycle = None
        self._mru_t = None
        self._mru_counter = None
        self._mru_last_rx = None
        self._mru_k = 0
        self._mru_offsets = collections.deque(maxlen=MRU_CLOCK_WINDOW)
        self._mru_lost = 0
        self._mru_valid_rx = None
        self._foreign: dict[str, float] = {}
        self.mru_frames = 0
        self.mru_held_cycles = 0
        self.cycles = 0
        self.overruns = 0
        self.t_run_start = None
        self.limits = workspace.DriveLimits.defaults()
        self.drive_sync_stop = False          # the drives have 0x2010 (the synchronised stop)
        self.envelope: workspace.Envelope | None = None
        # per cycle: (t_sync, t_meas_est of the newest MRU sample used, its counter)
        self.trace: list[tuple[float, float, int]] = []
        self.targets_um = np.zeros(len(self.nodes))
        self.vel_um_s = np.zeros(len(self.nodes))
        self._stop_from = None                # (t, targets, velocities) of the coordinated stop
        self.stop_report: dict | None = None
        self.handback_report: dict | None = None

    # ---- public ------------------------------------------------------------
    def stop(self):
        """Ramp out to neutral, settle, hand back (asynchronous; watch ``done``)."""
        self._stop_requested = True

    def abort(self, message="stop requested", kind="interrupted"):
        """Coordinated stop now (all legs together, then hand back); ``error`` tells why."""
        self._fail(kind, message)

    @property
    def done(self) -> bool:
        return self.state in ("done", "fault")

    def on_frame(self, can_id: int, data: bytes, t: float):
        self.now = max(self.now, t)
        if can_id == MRU_COB:
            self._on_mru(data, t)
            return
        if can_id in (SYNC_COB, MASTER_HB_COB):   # never our own: transports do not echo
            what = "SYNC (COB-ID 0x080)" if can_id == SYNC_COB else "heartbeat of node 0x7F (COB-ID 0x77F)"
            self._foreign.setdefault(what, t)
            if self.state not in ("init", "listen", "done", "fault", "stopping", "handback"):
                self._fail("busy", f"another master on the bus: {what} from someone else")
            return
        fn, node = can_id & 0x780, can_id & 0x7F
        st = self.nodes.get(node)
        if st is None:
            return
        if fn == 0x580:
            # only the answer to the request outstanding (its multiplexer): a late answer to an
            # earlier request that timed out must not be taken for the next one's
            if len(data) >= 4 and bytes(data[1:4]) == self._sdo_pending.get(node):
                self._sdo_resp[node] = bytes(data)
        elif fn == 0x180 and len(data) >= 6:
            prev = st.position_um
            st.statusword, st.position_um = struct.unpack_from("<Hi", data)
            st.t_tpdo = t
            st.still_count = st.still_count + 1 if prev is not None and abs(st.position_um - prev) <= self.still_um \
                else 0
            if self.state in MOTION_STATES:
                codes = [e[0] for e in st.emcy if e[0]]
                emcy = f", EMCY 0x{codes[-1]:04X}" if codes else ""
                if st.statusword & 0x08:
                    self._fail("fault", f"node {node} in FAULT (statusword 0x{st.statusword:04X}{emcy})", node)
                elif st.state != "OPERATION ENABLED":
                    self._fail("supervision", f"node {node} left OPERATION ENABLED: {st.state} "
                               f"(statusword 0x{st.statusword:04X}{emcy})", node)
        elif fn == 0x280 and len(data) >= 6:
            st.velocity_um_s, st.torque_permille = struct.unpack_from("<ih", data)
            st.t_tpdo2 = t
        elif fn == 0x700 and len(data) >= 1:
            st.t_heartbeat, st.nmt_state = t, data[0] & 0x7F
            if st.nmt_state == 0 and self.state in MOTION_STATES:
                self._fail("supervision", f"node {node} rebooted during operation (boot-up message)", node)
        elif fn == 0x080 and len(data) >= 3:
            code, reg = struct.unpack_from("<HB", data)
            st.emcy.append((code, reg, bytes(data[3:8]), t))
            if code != 0:
                self.log(f"node {node}: EMCY 0x{code:04X} (error register 0x{reg:02X})")
            if code not in EMCY_WARNINGS and self.state in MOTION_STATES:
                self._fail("fault", f"node {node} sent EMCY 0x{code:04X} (error register 0x{reg:02X})", node)

    def _on_mru(self, data, t):
        try:
            h, r, p, cnt, valid = decode_mru(data)
        except ValueError:
            return
        t_arr = t - self.mru_latency_s
        if self._mru_counter is None or t_arr - (self._mru_last_rx or t_arr) > 1.0:
            self._mru_k, self._mru_offsets = 0, collections.deque(maxlen=MRU_CLOCK_WINDOW)
        else:
            steps = (cnt - self._mru_counter) & 0xFF
            if steps == 0:
                return            # repeated frame
            self._mru_lost += steps - 1
            self._mru_k += steps
        self._mru_last_rx = t_arr
        # the sample clock: index x period plus the smallest arrival offset
        # of the last MRU_CLOCK_WINDOW frames (the least-delayed frames show
        # when the MRU samples; transport jitter only ever adds delay; a short
        # window, so an MRU clock a little slower than ours is not taken for
        # old samples)
        self._mru_offsets.append(t_arr - self._mru_k * self.mru_period_s)
        t_meas = self._mru_k * self.mru_period_s + min(self._mru_offsets)
        if self._mru_t is not None:       # samples are a period apart: never closer than half of one
            t_meas = max(t_meas, self._mru_t + 0.5 * self.mru_period_s)   # (a burst of late frames)
        self._mru_counter = cnt
        if valid and self.mru_gate.accept(t_meas, h, r, p):
            self._mru_t, self._mru_valid_rx = t_meas, t_arr
            self.predictor.update(t_meas, h, r, p)
            self.mru_frames += 1

    def poll(self, t: float) -> float:
        """Advance to time ``t``; returns the time of the next wanted call."""
        self.now = max(self.now, t)
        if self._gen is None and self.state == "init":
            self._gen = self._sequence()
            self._step(None)
        if self.done:
            return t + 1.0
        if self._hb_on and t >= self._next_hb and self.master_heartbeat_ms:
            self.send(MASTER_HB_COB, bytes([0x05]))
            self._next_hb = t + self.master_heartbeat_ms * 1e-3
        if self._sync_on and t >= self._next_sync - 1e-9:
            late = t - self._next_sync
            if late > self.cycle_s:
                skipped = int(late / self.cycle_s)
                self.overruns += skipped
                self._next_sync += skipped * self.cycle_s
            self._cycle(self._next_sync if late < self.cycle_s else t)
            self._next_sync += self.cycle_s
        self._supervise(t)
        if self._wait is not None and not self.done:
            w = self._wait
            if w.deadline is None:
                w.deadline = t + w.timeout_s
            if w.cond():
                self._wait = None
                self._step(None)
            elif t >= w.deadline:
                self._wait = None
                if w.soft:
                    w.timed_out = True
                    self._step(None)
                else:
                    self._step(MasterError(w.kind, w.what() if callable(w.what) else w.what))
        nxt = [t + 1.0]
        if self._hb_on and self.master_heartbeat_ms:
            nxt.append(self._next_hb)
        if self._sync_on:
            nxt.append(self._next_sync)
        if self._wait is not None:
            nxt.append(t + 0.001)
        return min(nxt)

    # ---- internals -------------------------------------------------------------
    def _fail(self, kind, message, node=None):
        """Record the first error and start the coordinated stop (then the hand-back)."""
        if self.error is not None or self.done or self.state == "handback":
            # already stopping or handing back (the end state either way): noted, nothing restarted
            if self.state in ("stopping", "handback") and message:
                self.log(f"while {'stopping' if self.state == 'stopping' else 'handing back'}: {message}")
            return
        self.error = MasterError(kind, message, node)
        self.log("error: " + message)
        self._wait = None
        if self.state in ("init", "listen"):        # nothing sent yet: nothing to hand back
            self.state = "fault"
            self._gen = None
            return
        self._gen = self._stop_sequence(moving=self.state in MOTION_STATES)
        self._step(None)

    def _step(self, exc):
        gen = self._gen
        try:
            w = gen.throw(exc) if exc is not None else next(gen)
        except StopIteration:
            if gen is self._gen:
                self.state = "fault" if self.error is not None else "done"
            return
        except MasterError as e:
            if gen is self._gen:
                self._fail(e.kind, str(e), e.node)
            return
        if gen is self._gen:
            self._wait = w           # checked at the next poll

    def _supervise(self, t):
        if self.state not in MOTION_STATES:
            return
        hb_to = max(3 * self.heartbeat_ms * 1e-3, self.heartbeat_timeout_s)
        for n, st in self.nodes.items():
            if self.heartbeat_ms and st.t_heartbeat is not None and t - st.t_heartbeat > hb_to:
                self._fail("supervision", f"node {n} heartbeat lost ({(t - st.t_heartbeat) * 1e3:.0f} ms silent)", n)
                return
            if st.t_tpdo is not None and t - st.t_tpdo > max(10 * self.cycle_s, self.tpdo_timeout_s):
                self._fail("supervision", f"node {n} sends no TPDO1 ({(t - st.t_tpdo) * 1e3:.0f} ms)", n)
                return
        if self.state in ("ramp-in", "run") and (self._mru_valid_rx is None or
                                                 t - self._mru_valid_rx > self.mru_timeout_s):
            g = self.mru_gate
            if g.run:                      # frames came, but none plausible
                self._fail("supervision", "motion reference unit (node 0x30, COB-ID 0x1B0): no plausible sample "
                           f"for {self.mru_timeout_s * 1e3:.0f} ms ({g.run} rejected, the last: {g.reason})")
            else:
                self._fail("supervision", "motion reference unit (node 0x30, COB-ID 0x1B0) silent for "
                           f"{self.mru_timeout_s * 1e3:.0f} ms (no valid frame)")

    # SDO (expedited) ---------------------------------------------------------
    def _sdo_download_all(self, index, sub, fmt, value, nodes=None, best_effort=False):
        raw = struct.pack(fmt, value)
        cs = 0x23 | ((4 - len(raw)) << 2)
        nodes = list(self.nodes) if nodes is None else list(nodes)
        for n in nodes:
            self._sdo_resp.pop(n, None)
            self._sdo_pending[n] = bytes([index & 0xFF, index >> 8, sub])
            self.send(0x600 + n, bytes([cs, index & 0xFF, index >> 8, sub]) + raw.ljust(4, b"\0"))
        w = _Wait(lambda: all(n in self._sdo_resp for n in nodes), self.sdo_timeout_s,
                  self._no_answer_msg(f"SDO write 0x{index:04X}:{sub}", nodes), soft=best_effort)
        yield w
        failed = []
        for n in nodes:
            r = self._sdo_resp.get(n)
            if r is None:
                failed.append(n)
                continue
            self.nodes[n].answered = True
            if r[0] == 0x80:
                code = struct.unpack_from("<I", r, 4)[0]
                failed.append(n)
                if not best_effort:
                    raise MasterError("sdo-abort", f"node {n}: SDO write 0x{index:04X}:{sub} = {value} aborted with "
                                      f"0x{code:08X} ({abort_meaning(code)})", n)
            elif r[0] != 0x60:
                failed.append(n)
                if not best_effort:
                    raise MasterError("sdo-abort", f"node {n}: unexpected SDO answer {r.hex()}", n)
        return failed

    def _sdo_upload_all(self, index, sub, fmt, optional=False, nodes=None, best_effort=False):
        """{node: value}; with ``optional`` an absent object gives None instead of an
        error, with ``best_effort`` any failure does (no answer, abort)."""
        nodes = list(self.nodes) if nodes is None else list(nodes)
        for n in nodes:
            self._sdo_resp.pop(n, None)
            self._sdo_pending[n] = bytes([index & 0xFF, index >> 8, sub])
            self.send(0x600 + n, bytes([0x40, index & 0xFF, index >> 8, sub, 0, 0, 0, 0]))
        yield _Wait(lambda: all(n in self._sdo_resp for n in nodes), self.sdo_timeout_s,
                    self._no_answer_msg(f"SDO read 0x{index:04X}:{sub}", nodes), soft=best_effort)
        out = {}
        for n in nodes:
            r = self._sdo_resp.get(n)
            if r is None or (best_effort and (r[0] == 0x80 or r[0] & 0xE2 != 0x42)):
                out[n] = None
                continue
            if r[0] == 0x80:
                code = struct.unpack_from("<I", r, 4)[0]
                if optional and code in NO_OBJECT_ABORTS:
                    out[n] = None
                    continue
                raise MasterError("sdo-abort", f"node {n}: SDO read 0x{index:04X}:{sub} aborted with "
                                  f"0x{code:08X} ({abort_meaning(code)})", n)
            if r[0] & 0xE2 != 0x42:
                raise MasterError("sdo-abort", f"node {n}: SDO read 0x{index:04X}:{sub}: not an expedited "
                                  f"answer ({r.hex()})", n)
            out[n] = struct.unpack_from(fmt, r, 4)[0]
        return out

    def _sdo_retry(self, transfer, *args, nodes):
        """A best-effort transfer for the hand-back, asked once more of the drives that did not
        answer it (a host or drive that fell behind for a moment; one retry keeps a lost drive's
        cost at two SDO timeouts per object)."""
        got = yield from transfer(*args, nodes=nodes, best_effort=True)
        if isinstance(got, dict):                    # upload: {node: value or None}
            again = [n for n, v in got.items() if v is None and n not in self._sdo_resp]
            if again:
                got.update((yield from transfer(*args, nodes=again, best_effort=True)))
            return got
        again = [n for n in got if n not in self._sdo_resp]    # download: the nodes that failed
        if not again:
            return got
        failed = yield from transfer(*args, nodes=again, best_effort=True)
        return [n for n in got if n not in again] + failed

    def _no_answer_msg(self, what, nodes):
        def msg():
            missing = [n for n in nodes if n not in self._sdo_resp]
            return f"{what}: no answer from node(s) {', '.join(map(str, missing))}"
        return msg

    # the sequence ------------------------------------------------------------
    def _sequence(self):
        self.state = "listen"
        t0 = self.now
        yield _Wait(lambda: self._foreign or self.now >= t0 + self.listen_s, math.inf, "")
        if self._foreign:
            what, t = next(iter(self._foreign.items()))
            raise MasterError("busy", f"another master is running on this bus ({what} heard); not taking over")
        if self._stop_requested:             # stopped while listening: nothing was sent, nothing to hand back
            return
        self.state = "setup"
        self._hb_on, self._next_hb = True, self.now
        self.send(0x000, bytes([NMT_PREOP, 0]))
        t0 = self.now
        yield _Wait(lambda: self.now >= t0 + 0.005, 1.0, "")
        cyc_us = int(round(self.cycle_s * 1e6))
        if cyc_us % 1000 == 0 and cyc_us // 1000 <= 255:
            ip_val, ip_exp = cyc_us // 1000, -3
        else:
            ip_val, ip_exp = cyc_us // 100, -4
        writes = [
            (0x1017, 0, "<H", self.heartbeat_ms),
            (0x1016, 1, "<I", (MASTER_NODE << 16) | self.consumer_timeout_ms if self.consumer_timeout_ms else 0),
            (0x6060, 0, "<b", 8),
            (0x60C2, 1, "<B", ip_val),
            (0x60C2, 2, "<b", ip_exp),
            (0x1006, 0, "<I", cyc_us if self.sync_watchdog else 0),
            (0x1800, 2, "<B", 1),
            (0x1801, 2, "<B", self.tpdo2_every),
        ]
        for index, sub, fmt, value in writes:
            yield from self._sdo_download_all(index, sub, fmt, value)
        yield from self._read_limits()
        self.log(f"set-up done: CSP, SYNC {self.cycle_s * 1e3:g} ms, heartbeat {self.heartbeat_ms} ms; "
                 f"{self.limits.describe()}")
        self.send(0x000, bytes([NMT_START, 0]))
        for st in self.nodes.values():
            st.t_tpdo = None
        self._sync_on = True
        self._next_sync = self.now
        if self.sync_phase_s is not None:
            k = math.ceil((self.now - self.sync_phase_s) / self.cycle_s - 1e-9)
            self._next_sync = self.sync_phase_s + k * self.cycle_s
        self.state = "enable"
        yield _Wait(lambda: all(st.t_tpdo is not None for st in self.nodes.values()), self.state_timeout_s,
                    "no TPDO1 (statusword, position) after NMT start from node(s) " + ",".join(
                        str(n) for n in self.nodes))
        yield from self._enable_all()
        for st in self.nodes.values():
            st.start_um = float(st.position_um or 0)
        yield _Wait(lambda: self.predictor.ready, self.mru_timeout_s + 0.5,
                    "no data from the motion reference unit (node 0x30, COB-ID 0x1B0)", kind="supervision")
        if not self._stop_requested:
            self.log("drives enabled; ramping in")
            self.state = "ramp-in"
            self._t_ramp = self.now
            self.t_run_start = self.now
            yield _Wait(lambda: self.state == "run" and (self._stop_requested or (
                self.duration_s is not None and self.now - self.t_run_start >= self.duration_s)), math.inf, "")
            self.state = "ramp-out"
            self._t_ramp = self.now
            yield _Wait(lambda: self.state == "settle", math.inf, "")
            t_settle = self.now
            yield _Wait(lambda: self.now >= t_settle + self.settle_s, math.inf, "")
            worst = max(abs(st.position_um or 0) for st in self.nodes.values())
            if worst > self.neutral_tolerance_um:
                self.log(f"warning: a leg is {worst} um from neutral after settling")
        yield from self._handback()
        self.log("handed back: drives switched off and braked, supervision disarmed, pre-operational")

    def _read_limits(self):
        """Soft limits, speed clamp and stop time from the drives (section 1 of the docstring)."""
        lo = yield from self._sdo_upload_all(0x607D, 1, "<i")
        hi = yield from self._sdo_upload_all(0x607D, 2, "<i")
        vmax = yield from self._sdo_upload_all(0x2005, 4, "<I", optional=True)
        stop = yield from self._sdo_upload_all(0x2010, 1, "<I", optional=True)
        d = workspace.DriveLimits.defaults()
        smin, smax, speed = d.stroke_min_um.copy(), d.stroke_max_um.copy(), d.speed_max_um_s.copy()
        for n in self.nodes:
            smin[n - 1], smax[n - 1] = lo[n], hi[n]
            if vmax[n] is not None:
                speed[n - 1] = float(kinematics.speed_um_s_from_mrad_s(vmax[n]))
        stops = [v for v in stop.values() if v]
        self.drive_sync_stop = bool(stops) and len(stops) == len(self.nodes)
        try:
            self.limits = workspace.DriveLimits(smin, smax, speed,
                                                max(stops) * 1e-6 if stops else workspace.DEFAULT_STOP_S)
            self.limits.check()
        except ValueError as e:
            raise MasterError("fault", f"drive limits unusable: {e}") from None
        self.envelope = workspace.Envelope(self.limits, self.envelope_policy, ramp_s=self.ramp_s,
                                           config=self.envelope_config, log=self.log)

    def _enable_all(self):
        """CiA 402 to Operation Enabled, all drives together (one fault reset is tried)."""
        reset_tried = False
        for _ in range(8):
            states = {n: st.state for n, st in self.nodes.items()}
            if all(s == "OPERATION ENABLED" for s in states.values()):
                return
            faulted = [n for n, s in states.items() if s in ("FAULT", "FAULT REACTION ACTIVE")]
            if faulted and reset_tried:
                n = faulted[0]
                emcy = self.nodes[n].emcy
                raise MasterError("fault", f"node {n} stays in FAULT after fault reset" +
                                  (f" (EMCY 0x{emcy[-1][0]:04X})" if emcy else ""), n)
            if faulted:
                reset_tried = True
            expect = {}
            for n, s in states.items():
                steps = cia402.plan(s, "OPERATION ENABLED")
                if steps:
                    cw = steps[0]
                    if cw == cia402.CW_DISABLE_VOLTAGE and s == "FAULT":
                        self.send(0x200 + n, struct.pack("<H", 0))
                        cw = cia402.CW_FAULT_RESET
                    self.send(0x200 + n, struct.pack("<H", cw))
                    expect[n] = s
            yield _Wait(lambda: all(self.nodes[n].state != s for n, s in expect.items()), self.state_timeout_s,
                        "drives do not follow the controlword: " + ", ".join(
                            f"node {n} stays {s}" for n, s in expect.items()), kind="fault")
        raise MasterError("fault", "drives did not reach OPERATION ENABLED: " + ", ".join(
            f"node {n} {st.state}" for n, st in self.nodes.items()))

    def _stop_sequence(self, moving):
        """The coordinated stop (section 6), then the hand-back."""
        self.state = "stopping"
        t0 = self.now
        report = {"reason": str(self.error), "moving": moving, "sync_stop_by_drives": self.drive_sync_stop,
                  "stop_ms": round(self.limits.stop_s * 1e3, 1)}
        if moving:
            self._stop_from = (self._t_prev_cycle if self._t_prev_cycle is not None else t0,
                               self.targets_um.copy(), self.vel_um_s.copy())
            if self.drive_sync_stop:
                for n in self.nodes:
                    self.send(0x200 + n, struct.pack("<H", cia402.CW_QUICK_STOP))
            for st in self.nodes.values():
                st.still_count = 0

            def still(st):
                # its position has not moved for 4 TPDO1 (20 ms at 5 ms) and its own speed (TPDO2,
                # measured after the stop time) is below 5 mm/s: positions alone can fool, frames
                # from a drive that fell behind come in bursts with the same position
                return st.still_count >= 4 and st.t_tpdo2 is not None and st.t_tpdo2 >= t0 + self.limits.stop_s \
                    and abs(st.velocity_um_s or 0) <= self.still_speed_um_s
            w = _Wait(lambda: self.now >= t0 + self.limits.stop_s and all(
                still(st) or self._silent(st) for st in self.nodes.values()),
                self.limits.stop_s + self.still_timeout_s, "", soft=True)
            yield w
            moving_nodes = [n for n, st in self.nodes.items() if not still(st) and not self._silent(st)]
            report.update({"still_after_s": None if w.timed_out else round(self.now - t0, 4),
                           "not_still": moving_nodes, "silent": [n for n, st in self.nodes.items()
                                                                 if self._silent(st)]})
            if w.timed_out:
                self.log(f"warning: node(s) {', '.join(map(str, moving_nodes))} still moving "
                         f"{self.now - t0:.2f} s after the stop; switching off anyway")
        self.stop_report = report
        yield from self._handback()
        self.log("after the stop: drives switched off and braked, supervision disarmed, pre-operational")

    def _heard(self, st):
        """Heartbeat or TPDO1 from this drive within three heartbeat periods (0.3 s at 100 ms)."""
        recent = max(3 * self.heartbeat_ms * 1e-3, 0.3)
        return any(x is not None and self.now - x <= recent for x in (st.t_heartbeat, st.t_tpdo))

    def _silent(self, st):
        return st.t_tpdo is None or self.now - st.t_tpdo > max(10 * self.cycle_s, 0.1)

    def _handback(self):
        """Section 7: every drive switched off (brake first), supervision disarmed, pre-operational."""
        prev = self.state
        self.state = "handback"
        if prev not in ("setup",):          # the drives may be operational: power off first
            for n in self.nodes:
                self.send(0x200 + n, struct.pack("<H", cia402.CW_DISABLE_VOLTAGE))
            w = _Wait(lambda: all(st.state in OFF_STATES or self._silent(st) for st in self.nodes.values()),
                      self.state_timeout_s, "", soft=True)
            yield w
            if w.timed_out:
                self.log("warning: drives not switched off: " + ", ".join(
                    f"node {n} {st.state}" for n, st in self.nodes.items() if st.state not in OFF_STATES))
        # SDO only to drives still heard from (a lost drive would cost a timeout per object)
        ask = [n for n, st in self.nodes.items() if st.answered and self._heard(st)]
        failed, states, by_sdo = [], {}, []
        if ask:
            failed += yield from self._sdo_retry(self._sdo_download_all, 0x1016, 1, "<I", 0, nodes=ask)
            failed += yield from self._sdo_retry(self._sdo_download_all, 0x1006, 0, "<I", 0, nodes=ask)
            # the state each drive is left in, read back (a silent drive's last TPDO1 may be stale)
            words = yield from self._sdo_retry(self._sdo_upload_all, 0x6041, 0, "<H", nodes=ask)
            states = {n: cia402.state_of(w) for n, w in words.items() if w is not None}
            # one still powered (its RPDO controlword lost, or it left Operational on its own and
            # ignores RPDOs): Disable Voltage again by SDO, which works in every NMT state, then
            # read back until it is off (at most state_timeout_s)
            on = by_sdo = [n for n, s in states.items() if s not in OFF_STATES]
            if on:
                self.log("warning: still powered after Disable Voltage: " +
                         ", ".join(f"node {n} {states[n]}" for n in on) + "; Disable Voltage by SDO")
                yield from self._sdo_retry(self._sdo_download_all, 0x6040, 0, "<H", cia402.CW_DISABLE_VOLTAGE,
                                           nodes=on)
                t_off = self.now
                while on and self.now < t_off + self.state_timeout_s:
                    t_ask = self.now
                    yield _Wait(lambda: self.now >= t_ask + 0.05, math.inf, "")
                    words = yield from self._sdo_upload_all(0x6041, 0, "<H", nodes=on, best_effort=True)
                    states.update({n: cia402.state_of(w) for n, w in words.items() if w is not None})
                    on = [n for n in on if states[n] not in OFF_STATES]
        for n in self.nodes:               # per node: the MRU (node 0x30) keeps streaming
            self.send(0x000, bytes([NMT_PREOP, n]))
        self._sync_on = False
        self.handback_report = {
            "states": {n: states.get(n, "no answer") for n in self.nodes},
            "disarmed": [n for n in ask if n not in failed],
            "disable_voltage_by_sdo": by_sdo,
            "not_disarmed": sorted(set(failed) | (set(self.nodes) - set(ask)))}
        if self.handback_report["not_disarmed"]:
            self.log("warning: heartbeat consumer / SYNC supervision not disarmed on node(s) " +
                     ", ".join(map(str, self.handback_report["not_disarmed"])))

    # the cyclic part -----------------------------------------------------------
    def _deck_reference(self, t):
        """Predicted deck motion (q, q_dot) at t, never extrapolated further than
        a bounded time. The horizon past the newest sample is normally the lead
        plus the sample's age (up to ~2 MRU periods); it is held to
        ``max_horizon`` = lead + 4 MRU periods + a cycle, and when frames stop
        arriving (none for 2.5 MRU periods: one lost frame is nothing) it grows
        further only by mru_extrapolate_s x (1 - exp(-excess / mru_extrapolate_s)):
        the wish slows down smoothly and holds instead of running away (a
        quadratic extrapolated 0.2 s ahead is far off); mru_timeout_s after the
        last sample the master stops."""
        rate_scale = 1.0
        if self._mru_t is not None and self.mru_extrapolate_s > 0:
            max_horizon = self.lead_s + 4 * self.mru_period_s + self.cycle_s
            excess = (t - self._mru_t) - max_horizon
            if self._mru_valid_rx is not None:
                excess = max(excess, (self.now - self._mru_valid_rx) - 2.5 * self.mru_period_s)
            if excess > 0:
                x = self.mru_extrapolate_s
                rate_scale = math.exp(-excess / x)
                t = t - excess + x * (1.0 - rate_scale)
                self.mru_held_cycles += 1
        h, r, p, hv, rv, pv = self.predictor.predict_at(t)
        return np.array([h, r, p]), rate_scale * np.array([hv, rv, pv])

    def _cycle(self, t_sync):
        self.send(SYNC_COB, b"")
        self.cycles += 1
        dt = self.cycle_s if self._t_prev_cycle is None else max(t_sync - self._t_prev_cycle, 1e-4)
        if self.state == "enable":             # hold: target = actual
            for st in self.nodes.values():
                self._send_target(st.node, st.position_um or 0, 0)
            return
        if self.state == "settle":
            tgt, vel = np.zeros(len(self.nodes)), np.zeros(len(self.nodes))
        elif self.state in ("stopping", "handback"):
            tgt, vel = self._stop_path(t_sync)
        elif self.state in ("ramp-in", "run", "ramp-out"):
            tgt, vel = self._compensate(t_sync, dt)
        else:
            return
        self._t_prev_cycle = t_sync
        for i, st in enumerate(self.nodes.values()):
            self._send_target(st.node, tgt[i], vel[i])
        self.targets_um, self.vel_um_s = np.asarray(tgt, float), np.asarray(vel, float)

    def _compensate(self, t_sync, dt):
        """Targets and rates of the legs (this master's nodes) for the SYNC at t_sync."""
        t_tgt = t_sync + self.lead_s
        q, q_dot = self._deck_reference(t_tgt)
        start = np.array([st.start_um for st in self.nodes.values()])
        s, ds = smoothstep((t_tgt - self._t_ramp) / self.ramp_s)
        if self.state == "ramp-in":
            w, w_dot, blend, blend_dot = s, ds / self.ramp_s, 1.0 - s, -ds / self.ramp_s
            if s >= 1.0:
                self.state = "run"
        elif self.state == "run":
            w, w_dot, blend, blend_dot = 1.0, 0.0, 0.0, 0.0
        else:  # ramp-out to neutral
            w, w_dot, blend, blend_dot = 1.0 - s, -ds / self.ramp_s, 0.0, 0.0
            if s >= 1.0:
                self.state = "settle"
        legs, rates = self.envelope.step(t_tgt, w * q, w * q_dot + w_dot * q, dt)
        legs, rates = legs[self._leg_index], rates[self._leg_index]   # drive node n runs leg n
        self.trace.append((t_sync, self._mru_t, self._mru_counter))
        # ramp-in from where the legs stood (not necessarily mid-stroke)
        return legs + blend * start, rates + blend_dot * start

    def _stop_path(self, t_sync):
        """The synchronised stop from the last commanded state: every leg's
        velocity ramped linearly to zero over the stop time, path unchanged."""
        if self._stop_from is None:
            return self.targets_um, np.zeros(len(self.nodes))
        t0, s0, v0 = self._stop_from
        big_t = max(self.limits.stop_s, 1e-3)
        tau = min(max(t_sync - t0, 0.0), big_t)
        return s0 + v0 * (tau - tau * tau / (2 * big_t)), v0 * (1.0 - tau / big_t)

    def _send_target(self, node, target_um, vel_um_s):
        i = node - 1
        lo, hi = self.limits.stroke_min_um[i], self.limits.stroke_max_um[i]
        t = int(round(min(max(target_um, lo), hi)))      # the limiter keeps far inside; never outside
        v = int(round(max(-2**31, min(2**31 - 1, vel_um_s)))) if self.feedforward else 0
        self.send(0x300 + node, struct.pack("<ii", t, v))

    def stats(self) -> dict:
        lat = [ts + self.cycle_s - tm for ts, tm, _ in self.trace if tm is not None]
        return {"state": self.state, "error": str(self.error) if self.error else None,
                "error_kind": self.error.kind if self.error else None,
                "cycles": self.cycles, "overruns": self.overruns, "mru_frames": self.mru_frames,
                "mru_lost": self._mru_lost, "mru_held_cycles": self.mru_held_cycles,
                "mru_rejected": self.mru_gate.rejected, "mru_reject_reason": self.mru_gate.reason,
                "cycle_ms": self.cycle_s * 1e3, "lead_ms": self.lead_s * 1e3,
                "latency_est_ms": 1e3 * float(np.mean(lat)) if lat else None,
                "limits": {"stroke_min_um": [int(v) for v in self.limits.stroke_min_um],
                           "stroke_max_um": [int(v) for v in self.limits.stroke_max_um],
                           "speed_max_um_s": [int(v) for v in self.limits.speed_max_um_s],
                           "stop_ms": round(self.limits.stop_s * 1e3, 1),
                           "sync_stop_by_drives": self.drive_sync_stop},
                "envelope": self.envelope.stats() if self.envelope else None,
                "stop": self.stop_report, "handback": self.handback_report}
