"""Emulated classic CAN bus: bit timing with exact bit stuffing, arbitration by
identifier, per-node transmit queues, fault injection and statistics.

The bus runs in *simulated* time (seconds, float). ``advance_to(t)`` transmits
every frame that fits before ``t``, one at a time, the way a real bus does:

* when the bus is idle, every node offers the head of its transmit queue; the
  frame with the lowest arbitration field wins (dominant 0 beats recessive 1,
  so the lowest identifier wins; a standard frame beats an extended frame with
  the same 11-bit base identifier);
* the winner occupies the bus for its exact length in bits (SOF to the end of
  the 3-bit intermission, with the stuff bits this frame's bit pattern really
  needs) divided by the bit rate;
* at the end of the frame it is delivered to every other node's receive
  callback (a node may have an acceptance filter: ``attach(..., accept=IDs)``;
  a bus-off node receives nothing), which may queue answers (they compete
  from that instant on).

Two modes: ``lockstep`` (pure simulated time: deterministic, as fast as the
host can go) and ``realtime`` (``advance_to`` first waits for the wall clock,
see :class:`Pacer`, so external tools see frames at the right moments).

Fault injection (:class:`Injector`): lost frames (the frame uses the bus but no
receiver gets it), corrupted frames (error frame after the frame's bits, the
transmitter's error counter goes up by 8 and the frame is retried, as CAN
controllers do), raw error frames, and bus-off of a node (forced, or reached
when its transmit error counter passes 255; recovery after 128 x 11 recessive
bits, CAN 2.0 / ISO 11898-1); a bus-off node neither sends nor receives, and
``BusNode.bus_off_events`` counts its entries into bus-off.

Statistics (:meth:`CanBus.stats`): bus load (busy time / elapsed), the largest
load over any window of ``load_window_s``, frame counts per identifier, and
the queueing latency (queued -> start of transmission) and total latency
(queued -> delivered) of the frames.

:class:`CanBus` here is the readable reference. The fast bus with the same
interface and bit-identical results is :class:`stilldeck_emu.canbus_fast.FastCanBus`
(the loop in C, emulator/kernel/hil_can.c, firmware CANopen nodes served in C);
:func:`make_bus` picks one (the fast one by default).
"""
from __future__ import annotations

import dataclasses
import functools
import heapq
import itertools
import operator
import random
import time
from typing import Callable, Iterable

# one scheduling policy for serve and the host tool's master (it lives in the product)
from stilldeck.rt import realtime_priority  # noqa: F401

# the python-can interfaces the gateway (gateway.py) opens; here, without python-can,
# so that the command line can offer them without importing it (start-up time)
INTERFACES = ("virtual", "udp_multicast", "socketcan")

DEFAULT_BITRATE = 1_000_000

# Fixed (unstuffed) field lengths, bits.
_ERROR_FLAG_BITS = 6          # active error flag
_ERROR_ECHO_BITS = 6          # worst-case superposition of the other nodes' flags
_ERROR_DELIM_BITS = 8
IFS_BITS = 3                  # intermission
BUS_OFF_RECOVERY_BITS = 128 * 11


class CanFrame(tuple):
    """One classic CAN frame. ``data`` is bytes (0..8); a remote frame carries
    no data but its ``dlc`` (give ``dlc`` explicitly for remote frames).
    Immutable and hashable (a tuple of its five fields underneath: the bus
    makes thousands per simulated second, so it is cheap to build)."""
    __slots__ = ()

    def __new__(cls, can_id: int, data: bytes = b"", rtr: bool = False, extended: bool = False,
                dlc: int | None = None):
        data = bytes(data)
        n = len(data)
        limit = 0x1FFFFFFF if extended else 0x7FF
        if not isinstance(can_id, int) or not 0 <= can_id <= limit:
            raise ValueError(f"CAN identifier {can_id!r} out of range 0..0x{limit:X}")
        if n > 8:
            raise ValueError(f"classic CAN carries at most 8 data bytes, got {n}")
        if rtr and data:
            raise ValueError("a remote frame carries no data")
        if dlc is None:
            dlc = n
        elif not 0 <= dlc <= 8 or (not rtr and dlc != n):
            raise ValueError(f"DLC {dlc} does not match the {n} data bytes")
        return tuple.__new__(cls, (can_id, data, rtr, extended, dlc))

    can_id = property(operator.itemgetter(0))
    data = property(operator.itemgetter(1))
    rtr = property(operator.itemgetter(2))
    extended = property(operator.itemgetter(3))
    dlc = property(operator.itemgetter(4))

    def __repr__(self):
        return (f"CanFrame(can_id={self[0]!r}, data={self[1]!r}, rtr={self[2]!r}, extended={self[3]!r}, "
                f"dlc={self[4]!r})")

    def __getnewargs__(self):
        return tuple(self)


# ---------------------------------------------------------------------------
# Bit-level frame model
# ---------------------------------------------------------------------------

def _bits(value: int, n: int) -> list[int]:
    return [(value >> (n - 1 - i)) & 1 for i in range(n)]


def crc15(bits: Iterable[int]) -> int:
    """CAN CRC-15 (polynomial 0x4599, initial value 0) over unstuffed bits."""
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return crc


def stuffable_bits(frame: CanFrame) -> list[int]:
    """The frame's bits from SOF to the end of the CRC sequence (the part that
    is bit-stuffed), unstuffed."""
    if frame.extended:
        base, ext = frame.can_id >> 18, frame.can_id & 0x3FFFF
        head = [0] + _bits(base, 11) + [1, 1] + _bits(ext, 18) + [int(frame.rtr), 0, 0]
    else:
        head = [0] + _bits(frame.can_id, 11) + [int(frame.rtr), 0, 0]
    head += _bits(frame.dlc, 4)
    if not frame.rtr:
        for byte in frame.data:
            head += _bits(byte, 8)
    return head + _bits(crc15(head), 15)


def stuff(bits: list[int]) -> list[int]:
    """Insert a complementary bit after every 5 equal bits (stuff bits count
    towards the next run, as on the wire)."""
    out: list[int] = []
    last, run = -1, 0
    for b in bits:
        out.append(b)
        if b == last:
            run += 1
        else:
            last, run = b, 1
        if run == 5:
            s = 1 - b
            out.append(s)
            last, run = s, 1
    return out


# CRC delimiter, ACK slot, ACK delimiter, EOF (7), intermission (3).
_TAIL_BITS = 1 + 1 + 1 + 7 + IFS_BITS


def frame_bits_reference(frame: CanFrame) -> tuple[int, int]:
    """Readable reference of :func:`frame_bits`: build the bits, stuff them, count."""
    raw = stuffable_bits(frame)
    stuffed = len(stuff(raw))
    return stuffed + _TAIL_BITS, stuffed - len(raw)


def _crc15_table():
    tab = []
    for i in range(256):
        crc = i << 7
        for _ in range(8):
            crc = ((crc << 1) ^ 0x4599) & 0x7FFF if crc & 0x4000 else (crc << 1) & 0x7FFF
        tab.append(crc)
    return tab


_CRC_TAB = _crc15_table()


def _crc15_fast(head: int, head_bits: int, data: bytes) -> int:
    """CRC-15 of ``head_bits`` bits of ``head`` (MSB first) followed by ``data``
    (bytes, MSB first): bitwise for the head, table-driven for the bytes."""
    crc = 0
    for i in range(head_bits - 1, -1, -1):
        nxt = ((head >> i) & 1) ^ (crc >> 14)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    tab = _CRC_TAB
    for byte in data:
        crc = tab[((crc >> 7) ^ byte) & 0xFF] ^ ((crc << 8) & 0x7FFF)
    return crc


def _count_stuff(bitstr: str) -> int:
    """Stuff bits CAN inserts into ``bitstr`` ('0'/'1'): find the first run of
    5 equal bits, insert the complement after it, search on from the stuff
    bit (which may start the next run), using C-speed str.find."""
    n, i = 0, 0
    while True:
        a, b = bitstr.find("00000", i), bitstr.find("11111", i)
        if a < 0 and b < 0:
            return n
        p = a if b < 0 or (0 <= a < b) else b
        bitstr = bitstr[:p + 5] + ("1" if bitstr[p] == "0" else "0") + bitstr[p + 5:]
        n += 1
        i = p + 5


@functools.lru_cache(maxsize=4096)
def _head_crc(head: int, head_bits: int) -> int:
    return _crc15_fast(head, head_bits, b"")


def _crc15_continue(crc: int, data: bytes) -> int:
    tab = _CRC_TAB
    for byte in data:
        crc = tab[((crc >> 7) ^ byte) & 0xFF] ^ ((crc << 8) & 0x7FFF)
    return crc


def _frame_bits_fast(can_id: int, data: bytes, rtr: bool, extended: bool, dlc: int) -> tuple[int, int]:
    if extended:
        head = (((can_id >> 18) << 2 | 0b11) << 18 | (can_id & 0x3FFFF)) << 3 | (int(rtr) << 2)
        head = head << 4 | dlc
        head_bits = 1 + 11 + 2 + 18 + 3 + 4
    else:
        head = ((can_id << 3) | (int(rtr) << 2)) << 4 | dlc
        head_bits = 1 + 11 + 3 + 4
    payload = b"" if rtr else data
    crc = _crc15_continue(_head_crc(head, head_bits), payload)
    nbits = head_bits + 8 * len(payload) + 15
    value = ((head << (8 * len(payload))) | int.from_bytes(payload, "big")) << 15 | crc
    bitstr = format(value, "0%db" % nbits)
    nstuff = _count_stuff(bitstr)
    return nbits + nstuff + _TAIL_BITS, nstuff


@functools.lru_cache(maxsize=4096)
def _frame_bits_cached(can_id: int, data: bytes, rtr: bool, extended: bool, dlc: int) -> tuple[int, int]:
    return _frame_bits_fast(can_id, data, rtr, extended, dlc)


def frame_bits(frame: CanFrame) -> tuple[int, int]:
    """(total bits on the wire including the 3-bit intermission, stuff bits)
    for this exact frame (fast path; :func:`frame_bits_reference` is the
    readable model it is tested against)."""
    if len(frame.data) <= 2:   # SYNC, NMT, heartbeats, controlwords: few patterns, cache them
        return _frame_bits_cached(frame.can_id, frame.data, frame.rtr, frame.extended, frame.dlc)
    return _frame_bits_fast(frame.can_id, frame.data, frame.rtr, frame.extended, frame.dlc)


def worst_case_bits(n_bytes: int, extended: bool = False) -> int:
    """Textbook worst-case frame length including the intermission
    (Davis, Burns, Bril, Lukkien 2007): standard 47 + 8n + floor((34 + 8n - 1) / 4),
    extended 67 + 8n + floor((54 + 8n - 1) / 4)."""
    if extended:
        return 67 + 8 * n_bytes + (54 + 8 * n_bytes - 1) // 4
    return 47 + 8 * n_bytes + (34 + 8 * n_bytes - 1) // 4


def frame_duration(frame: CanFrame, bitrate: int = DEFAULT_BITRATE) -> float:
    return frame_bits(frame)[0] / bitrate


def arbitration_key(frame: CanFrame) -> int:
    """The arbitration field as an integer; the lowest key wins the bus.
    Standard: base ID, RTR, IDE=0; extended: base ID, SRR=1, IDE=1, ID ext, RTR."""
    if frame.extended:
        base, ext = frame.can_id >> 18, frame.can_id & 0x3FFFF
        return (base << 21) | (1 << 20) | (1 << 19) | (ext << 1) | int(frame.rtr)
    return (frame.can_id << 21) | (int(frame.rtr) << 20)


# ---------------------------------------------------------------------------
# Bus, nodes, injection, pacing
# ---------------------------------------------------------------------------

class BusOffError(RuntimeError):
    pass


@dataclasses.dataclass
class Delivery:
    frame: CanFrame
    t_queued: float
    t_start: float
    t_end: float
    sender: str


@dataclasses.dataclass
class _Pending:
    frame: CanFrame
    t_queued: float
    seq: int


def check_node_args(queue: str, max_queue: int, accept):
    """Validate attach() arguments; returns accept as a frozenset of standard
    IDs plus an "extended frames pass" flag, or (None, True)."""
    if queue not in ("priority", "fifo"):
        raise ValueError(f"queue must be 'priority' or 'fifo', not {queue!r}")
    if not isinstance(max_queue, int) or max_queue < 1:
        raise ValueError(f"max_queue must be a positive integer, got {max_queue!r}")
    if accept is None:
        return None, True
    ids = set()
    ext = False
    for a in accept:
        if a == "extended":
            ext = True
        elif isinstance(a, int) and 0 <= a <= 0x7FF:
            ids.add(a)
        else:
            raise ValueError(f"accept: standard IDs 0..0x7FF or 'extended', got {a!r}")
    return frozenset(ids), ext


class BusNode:
    """One controller on the bus: a transmit queue and a receive callback
    ``on_receive(frame, t)``. ``queue`` is ``"priority"`` (several mailboxes,
    lowest identifier first, FIFO among equal identifiers; what CANopen stacks
    use) or ``"fifo"`` (a single transmit FIFO: frames leave in the order
    they enter it, i.e. by queueing time, then send order). ``accept``: the controller's
    acceptance filter, standard IDs (plus ``"extended"`` to pass extended
    frames); None passes everything."""

    def __init__(self, bus: "CanBus", name: str, on_receive, queue: str, max_queue: int, accept=None):
        self.accept, self.accept_extended = check_node_args(queue, max_queue, accept)
        self.bus, self.name, self.on_receive = bus, name, on_receive
        self.queue_kind, self.max_queue = queue, max_queue
        self._heap: list = []
        self.t_min = None           # earliest queueing time among the queued frames
        self.tec = 0                # transmit error counter
        self.bus_off = False
        self._bus_off_until = None
        self.dropped = 0            # frames refused (queue full or bus-off)
        self.sent = 0
        self.received = 0
        self.bus_off_events = 0     # entries into bus-off (a bus-off shorter than a poll is still seen)

    def accepts(self, frame: CanFrame) -> bool:
        if self.accept is None:
            return True
        return self.accept_extended if frame.extended else frame.can_id in self.accept

    # -- transmit queue --------------------------------------------------
    def send(self, frame: CanFrame, t: float | None = None) -> bool:
        """Queue ``frame`` at time ``t`` (default: the bus's present time).
        False (and counted in ``dropped``) when the queue is full or the node is bus-off."""
        if self.bus_off or len(self._heap) >= self.max_queue:
            self.dropped += 1
            return False
        t = self.bus.now if t is None else max(t, self.bus.now)
        seq = next(self.bus._seq)
        # a FIFO takes frames in the order they enter it (their queueing time, then send order)
        key = (arbitration_key(frame), seq) if self.queue_kind == "priority" else (t, seq)
        heapq.heappush(self._heap, (key, _Pending(frame, t, seq)))
        if self.t_min is None or t < self.t_min:
            self.t_min = t
        return True

    def _head(self, t: float):
        """Head of the queue among frames queued at or before t (None if none)."""
        if not self._heap:
            return None
        p = self._heap[0][1]
        if self.queue_kind == "fifo" or p.t_queued <= t:
            return p if p.t_queued <= t else None
        best = None
        for key, p in self._heap:
            if p.t_queued <= t and (best is None or key < best[0]):
                best = (key, p)
        return None if best is None else best[1]

    def _earliest(self):
        return self.t_min

    def _remove(self, pending: _Pending):
        if self._heap[0][1] is pending:
            heapq.heappop(self._heap)
        else:
            for i, (_, p) in enumerate(self._heap):
                if p is pending:
                    self._heap.pop(i)
                    heapq.heapify(self._heap)
                    break
        if pending.t_queued == self.t_min:
            self.t_min = min((p.t_queued for _, p in self._heap), default=None)

    @property
    def queued(self) -> int:
        return len(self._heap)

    @property
    def error_passive(self) -> bool:
        return self.tec >= 128

    def clear_queue(self):
        self._heap.clear()
        self.t_min = None


class Injector:
    """Fault injection. Each rule is a predicate ``f(frame, sender_name) -> bool``
    or a probability (drawn from a seeded generator, so runs are repeatable)."""

    def __init__(self, seed: int = 0):
        self.rng = random.Random(seed)
        self._loss: list = []
        self._corrupt: list = []

    @staticmethod
    def _rule(rule, count):
        if callable(rule):
            return [rule, count]
        p = float(rule)
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"probability {p} outside 0..1")
        return [p, count]

    def lose(self, rule, count: int | None = None):
        """Frames matching ``rule`` use the bus but reach no receiver
        (``count``: only the next N matches)."""
        self._loss.append(self._rule(rule, count))

    def corrupt(self, rule, count: int | None = None):
        """Frames matching ``rule`` end in an error frame and are retransmitted."""
        self._corrupt.append(self._rule(rule, count))

    def clear(self):
        self._loss.clear()
        self._corrupt.clear()

    def _match(self, rules, frame, sender):
        for r in rules:
            rule, count = r
            if count is not None and count <= 0:
                continue
            hit = rule(frame, sender) if callable(rule) else self.rng.random() < rule
            if hit:
                if count is not None:
                    r[1] = count - 1
                return True
        return False


class Pacer:
    """Ties simulated time to the wall clock (real-time mode): ``wait_until(t)``
    sleeps until ``t`` seconds of wall time have passed since the start and
    records how late each call was (lag = wall - sim, s)."""

    def __init__(self, clock=time.monotonic, sleep=time.sleep):
        self.clock, self.sleep = clock, sleep
        self.t0 = None
        self.calls = 0
        self.late = 0
        self.max_lag = 0.0
        self.sum_lag = 0.0
        self.last_sleep = 0.0

    def start(self, t_sim: float = 0.0):
        self.t0 = self.clock() - t_sim

    def wall(self) -> float:
        if self.t0 is None:
            self.start()
        return self.clock() - self.t0

    def wait_until(self, t_sim: float) -> float:
        lag = self.wall() - t_sim
        self.last_sleep = 0.0
        if lag < 0:
            c = self.clock()
            self.sleep(-lag)
            self.last_sleep = self.clock() - c
            lag = 0.0
        self.calls += 1
        if lag > 0.001:
            self.late += 1
        self.max_lag = max(self.max_lag, lag)
        self.sum_lag += lag
        return lag

    def stats(self) -> dict:
        return {"calls": self.calls, "late_fraction": self.late / max(1, self.calls),
                "max_lag_ms": 1e3 * self.max_lag, "mean_lag_ms": 1e3 * self.sum_lag / max(1, self.calls)}


class CanBus:
    """The bus. ``attach(name, on_receive)`` gives a :class:`BusNode`;
    ``advance_to(t)`` runs the bus up to simulated time ``t``."""

    def __init__(self, bitrate: int = DEFAULT_BITRATE, mode: str = "lockstep", *,
                 seed: int = 0, load_window_s: float = 0.1, pacer: Pacer | None = None,
                 keep_log: bool = False):
        if not isinstance(bitrate, int) or not 10_000 <= bitrate <= 1_000_000:
            raise ValueError(f"classic CAN bit rate must be 10000..1000000 bit/s, got {bitrate!r}")
        if mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode must be 'lockstep' or 'realtime', not {mode!r}")
        self.bitrate, self.mode = bitrate, mode
        self.bit_time = 1.0 / bitrate
        self.now = 0.0            # simulated time reached
        self.free_at = 0.0        # end of the frame on the bus (bus idle after it)
        self.nodes: dict[str, BusNode] = {}
        self.inject = Injector(seed)
        self.pacer = pacer if pacer is not None else (Pacer() if mode == "realtime" else None)
        self._seq = itertools.count()
        self.load_window_s = load_window_s
        self.log: list[Delivery] | None = [] if keep_log else None
        self.taps: list[Callable[[Delivery], None]] = []      # called with every transmitted frame
        self.id_taps: list[tuple[Callable[[Delivery], None], frozenset]] = []   # tap(fn, ids)
        self._raw_errors: list[float] = []
        self._any_bus_off = False
        self.reset_stats()

    # -- nodes -------------------------------------------------------------
    def attach(self, name: str, on_receive=None, *, queue: str = "priority", max_queue: int = 64,
               accept=None) -> BusNode:
        if name in self.nodes:
            raise ValueError(f"node {name!r} already attached")
        node = BusNode(self, name, on_receive, queue, max_queue, accept)
        self.nodes[name] = node
        return node

    def tap(self, fn: Callable[[Delivery], None], ids=None):
        """Call ``fn(delivery)`` for every transmitted frame (lost ones too), or
        only for the standard IDs in ``ids``; after the plain ``taps``."""
        if ids is None:
            self.taps.append(fn)
        else:
            ids = frozenset(ids)
            if any(not isinstance(i, int) or not 0 <= i <= 0x7FF for i in ids):
                raise ValueError("tap ids are standard IDs 0..0x7FF")
            self.id_taps.append((fn, ids))

    def detach(self, name: str):
        self.nodes.pop(name, None)

    def force_bus_off(self, name: str, auto_recover: bool = True):
        """Put a node into bus-off now (its queue is dropped); with
        ``auto_recover`` it comes back after 128 x 11 recessive bits."""
        node = self.nodes[name]
        if not node.bus_off:
            node.bus_off_events += 1
        node.bus_off = True
        self._any_bus_off = True
        node.clear_queue()
        node._bus_off_until = (self.now + BUS_OFF_RECOVERY_BITS * self.bit_time) if auto_recover else None

    def recover(self, name: str):
        node = self.nodes[name]
        node.bus_off, node.tec, node._bus_off_until = False, 0, None

    def inject_error_frame(self, t: float | None = None):
        """An error frame on the bus at ``t`` (or as soon as the bus is idle)."""
        self._raw_errors.append(self.now if t is None else t)

    # -- statistics ----------------------------------------------------------
    def reset_stats(self):
        self.t_stats0 = self.now
        self.busy_s = 0.0
        self.frames = 0
        self.error_frames = 0
        self.lost_frames = 0
        self.per_id: dict[int, int] = {}
        self.queue_lat_sum = 0.0
        self.queue_lat_max = 0.0
        self.total_lat_sum = 0.0
        self.total_lat_max = 0.0
        self._win_start = self.now
        self._win_busy = 0.0
        self.max_window_load = 0.0
        self.last_window_load = 0.0

    def _account_busy(self, t0: float, t1: float):
        self.busy_s += t1 - t0
        # windowed load: split the busy interval over fixed windows
        while t1 > self._win_start + self.load_window_s:
            w_end = self._win_start + self.load_window_s
            if t0 < w_end:
                self._win_busy += w_end - t0
                t0 = w_end
            self.last_window_load = self._win_busy / self.load_window_s
            self.max_window_load = max(self.max_window_load, self.last_window_load)
            self._win_start, self._win_busy = w_end, 0.0
        self._win_busy += t1 - max(t0, self._win_start)

    def stats(self) -> dict:
        elapsed = max(self.now - self.t_stats0, 1e-12)
        n = max(self.frames, 1)
        return {
            "bitrate": self.bitrate,
            "elapsed_s": self.now - self.t_stats0,
            "frames": self.frames,
            "error_frames": self.error_frames,
            "lost_frames": self.lost_frames,
            "bus_load": self.busy_s / elapsed,
            "max_window_load": self.max_window_load,
            "load_window_s": self.load_window_s,
            "queue_latency_mean_us": 1e6 * self.queue_lat_sum / n,
            "queue_latency_max_us": 1e6 * self.queue_lat_max,
            "total_latency_mean_us": 1e6 * self.total_lat_sum / n,
            "total_latency_max_us": 1e6 * self.total_lat_max,
            "per_id": {f"0x{k:03X}": v for k, v in sorted(self.per_id.items())},
            "dropped": {name: nd.dropped for name, nd in self.nodes.items() if nd.dropped},
            "bus_off": [name for name, nd in self.nodes.items() if nd.bus_off],
        }

    # -- running -------------------------------------------------------------
    def _next_start(self):
        """Earliest time a transmission (or raw error frame) could start."""
        cands = [nd.t_min for nd in self.nodes.values() if nd.t_min is not None and not nd.bus_off]
        if self._raw_errors:
            cands.append(min(self._raw_errors))
        if not cands:
            return None
        return max(self.free_at, min(cands))

    def _recoveries(self, t: float):
        if not self._any_bus_off:
            return
        self._any_bus_off = any(nd.bus_off for nd in self.nodes.values())
        for nd in self.nodes.values():
            if nd.bus_off and nd._bus_off_until is not None and nd._bus_off_until <= t:
                nd.bus_off, nd.tec, nd._bus_off_until = False, 0, None

    def advance_to(self, t: float) -> None:
        """Transmit everything that starts before ``t`` (deliveries go to the
        receive callbacks, taps and the log). In real-time mode waits for the
        wall clock to reach ``t`` first."""
        if t < self.now:
            raise ValueError(f"time runs forward: {t} < {self.now}")
        if self.pacer is not None:
            self.pacer.wait_until(t)
        while True:
            self._recoveries(min(t, self.free_at))
            start = self._next_start()
            if start is None or start >= t:
                break
            self._recoveries(start)
            if self._raw_errors and min(self._raw_errors) <= start:
                self._raw_errors.remove(min(self._raw_errors))
                bits = _ERROR_FLAG_BITS + _ERROR_ECHO_BITS + _ERROR_DELIM_BITS + IFS_BITS
                end = start + bits * self.bit_time
                self._account_busy(start, end)
                self.error_frames += 1
                self.free_at = end
                continue
            # arbitration among the heads of all queues ready at `start`
            best = None
            for nd in self.nodes.values():
                if nd.bus_off:
                    continue
                p = nd._head(start)
                if p is not None:
                    k = (arbitration_key(p.frame), p.seq)
                    if best is None or k < best[0]:
                        best = (k, nd, p)
            if best is None:  # cannot happen: _next_start saw a ready frame
                break
            _, node, p = best
            frame = p.frame
            nbits, _ = frame_bits(frame)
            if self.inject._match(self.inject._corrupt, frame, node.name):
                # error detected at the end of the frame's CRC delimiter / ACK
                # (worst case for the bus), then error flag, delimiter, intermission
                bits = nbits - 10 + _ERROR_FLAG_BITS + _ERROR_ECHO_BITS + _ERROR_DELIM_BITS
                end = start + bits * self.bit_time
                self._account_busy(start, end)
                self.error_frames += 1
                self.free_at = end
                node.tec += 8
                if node.tec > 255:
                    self.force_bus_off(node.name)
                    node._bus_off_until = end + BUS_OFF_RECOVERY_BITS * self.bit_time
                continue
            node._remove(p)
            end = start + nbits * self.bit_time
            t_rx = end - IFS_BITS * self.bit_time  # valid after the last EOF bit
            self._account_busy(start, end)
            self.free_at = end
            self.frames += 1
            node.sent += 1
            node.tec = max(0, node.tec - 1)
            self.per_id[frame.can_id] = self.per_id.get(frame.can_id, 0) + 1
            ql, tl = start - p.t_queued, t_rx - p.t_queued
            self.queue_lat_sum += ql
            self.total_lat_sum += tl
            self.queue_lat_max = max(self.queue_lat_max, ql)
            self.total_lat_max = max(self.total_lat_max, tl)
            d = Delivery(frame, p.t_queued, start, t_rx, node.name)
            if self.log is not None:
                self.log.append(d)
            for tap in self.taps:
                tap(d)
            for tap, ids in self.id_taps:
                if not frame.extended and frame.can_id in ids:
                    tap(d)
            self.now = max(self.now, t_rx)
            if self.inject._match(self.inject._loss, frame, node.name):
                self.lost_frames += 1
            else:
                for other in list(self.nodes.values()):
                    # a bus-off controller is off the bus: it receives nothing either
                    if other is not node and other.on_receive is not None and not other.bus_off \
                            and other.accepts(frame):
                        other.received += 1
                        other.on_receive(frame, t_rx)
        self._recoveries(t)
        self.now = t
        if self.free_at < t:
            # idle time counts in the windowed load too
            self._account_busy(t, t)


ENGINES = ("fast", "reference")


def make_bus(bitrate: int = DEFAULT_BITRATE, mode: str = "lockstep", *, engine: str | None = None, **kw):
    """A bus: ``engine`` "fast" (:class:`stilldeck_emu.canbus_fast.FastCanBus`, the
    default) or "reference" (:class:`CanBus`); env STILLDECK_CAN_ENGINE sets the default."""
    import os
    engine = engine or os.environ.get("STILLDECK_CAN_ENGINE") or "fast"
    if engine not in ENGINES:
        raise ValueError(f"CAN engine must be one of {', '.join(ENGINES)}, not {engine!r}")
    if engine == "reference":
        return CanBus(bitrate, mode, **kw)
    from .canbus_fast import FastCanBus
    return FastCanBus(bitrate, mode, **kw)
