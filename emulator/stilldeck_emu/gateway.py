"""Bridge between the emulated bus (:mod:`stilldeck_emu.canbus`) and a
python-can bus, so other processes and tools (the ``stilldeck`` host tool,
python-canopen, candump through SocketCAN) see the emulated nodes.

Interfaces: ``virtual`` (in-process, python-can's virtual bus, the default),
``udp_multicast`` (between processes on one machine; channel is a multicast
group such as 239.74.163.2, ``port`` selects the UDP port) and ``socketcan``
(vcan0 or a real can0 on Linux with AF_CAN).

Direction emulated -> outside: every frame delivered on the emulated bus is
sent on the python-can bus (timestamped with the emulated delivery time plus
``time_base``). Direction outside -> emulated: :meth:`Gateway.poll` reads what
arrived and queues it on the gateway's node of the emulated bus, where it
arbitrates like any other frame. udp_multicast loops a sender's own datagrams
back to it: the gateway tags what it sends (python-can ``channel`` field,
which the interface carries) and drops its own echoes.

On udp_multicast the gateway talks to python-can's socket directly
(:class:`_UdpWire`, non-blocking): the same msgpack datagrams as ``can.Message`` through
``UdpMulticastBus.send``/``recv`` (tests/py/test_can_gateway.py checks both
ways against python-can), without building a ``can.Message`` per frame, and
its own echoes recognised in the raw datagram before any unpacking. That is
most of what the gateway cost serve per frame (a real-time loop at 1 kHz).
"""
from __future__ import annotations

import os
import select
import socket
import time
import itertools

import can

try:
    import msgpack
except ImportError:                      # python-can's udp_multicast needs it too
    msgpack = None

from .canbus import INTERFACES, CanBus, CanFrame

DEFAULT_CHANNELS = {"virtual": "stilldeck", "udp_multicast": "239.74.163.2", "socketcan": "vcan0"}
_tags = itertools.count()


def socketcan_available() -> tuple[bool, str]:
    """(usable, reason): whether this kernel can open an AF_CAN raw socket."""
    if not hasattr(socket, "AF_CAN"):
        return False, "this Python/OS has no AF_CAN (SocketCAN)"
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
        s.close()
    except OSError as e:
        return False, f"kernel has no SocketCAN support (AF_CAN socket: {e.strerror or e})"
    return True, "AF_CAN available"


def open_bus(interface: str, channel: str | None = None, **kwargs) -> can.BusABC:
    """Open a python-can bus with a clear error message (ValueError for a bad
    interface name, ConnectionError when the bus cannot be opened)."""
    if interface not in INTERFACES:
        raise ValueError(f"unknown interface {interface!r}; choose one of {', '.join(INTERFACES)}")
    channel = channel or DEFAULT_CHANNELS[interface]
    if interface == "socketcan":
        ok, why = socketcan_available()
        if not ok:
            raise ConnectionError(f"cannot open socketcan channel {channel}: {why}")
    try:
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except (can.CanError, OSError, ValueError, ImportError) as e:
        raise ConnectionError(f"cannot open {interface} channel {channel}: {e}") from e


def to_message(frame: CanFrame, timestamp: float = 0.0, channel=None) -> can.Message:
    return can.Message(timestamp=timestamp, arbitration_id=frame.can_id, is_extended_id=frame.extended,
                       is_remote_frame=frame.rtr, dlc=frame.dlc, data=b"" if frame.rtr else frame.data,
                       channel=channel)


def from_message(msg: can.Message) -> CanFrame:
    if msg.is_fd:
        raise ValueError("CAN FD frames are not carried on a classic CAN bus")
    if msg.is_remote_frame:
        return CanFrame(msg.arbitration_id, b"", rtr=True, extended=msg.is_extended_id, dlc=msg.dlc)
    return CanFrame(msg.arbitration_id, bytes(msg.data[:msg.dlc]), extended=msg.is_extended_id)


class _UdpWire:
    """python-can udp_multicast datagrams straight from/to the bus's socket.
    None from :meth:`open` when the bus is not one it knows."""

    @classmethod
    def open(cls, pcan, tag):
        mc = getattr(pcan, "_multicast", None)
        sock = getattr(mc, "_socket", None)
        if (msgpack is None or sock is None
                or type(pcan).__name__ != "UdpMulticastBus" or getattr(pcan, "_can_protocol", None) is None):
            return None
        return cls(pcan, mc, sock, tag)

    def __init__(self, pcan, mc, sock, tag):
        self.pcan, self.mc, self.sock, self.tag = pcan, mc, sock, tag
        self.fd_ok = pcan._can_protocol is can.CanProtocol.CAN_FD
        self.dest = mc._send_destination
        self.max_buffer = mc.max_buffer
        # our own datagrams carry "channel": tag (msgpack: key and value each with its length)
        self.echo = msgpack.packb("channel") + msgpack.packb(tag)
        self._packb = msgpack.Packer(use_bin_type=True).pack
        # non-blocking: recv returns at once (a Python socket timeout would poll first);
        # send waits for room itself, as python-can's send with a timeout does
        sock.settimeout(0.0)
        mc._last_send_timeout = 0.0

    def _pack(self, frame: CanFrame, timestamp: float) -> bytes:
        """pack_message(to_message(frame, timestamp, tag)): the same fields."""
        rtr = frame.rtr
        return self._packb({"timestamp": timestamp, "arbitration_id": frame.can_id,
                            "is_extended_id": frame.extended, "is_remote_frame": rtr, "is_error_frame": False,
                            "channel": self.tag, "dlc": frame.dlc, "data": b"" if rtr else frame.data,
                            "is_fd": False, "bitrate_switch": False, "error_state_indicator": False})

    def send(self, frame: CanFrame, timestamp: float, timeout: float):
        """As pcan.send(to_message(frame, timestamp, tag), timeout)."""
        data = self._pack(frame, timestamp)
        sock = self.sock
        try:
            try:
                n = sock.sendto(data, self.dest)
            except BlockingIOError:
                if not select.select((), (sock,), (), timeout)[1]:
                    raise can.CanTimeoutError() from None
                n = sock.sendto(data, self.dest)
        except BlockingIOError:
            raise can.CanTimeoutError() from None
        except OSError as e:
            raise can.CanOperationError("failed to send via socket") from e
        if n < len(data):
            raise can.CanTimeoutError()

    def recv(self):
        """The next datagram not our own, as a can.Message (None: nothing waiting)."""
        sock = self.sock
        if sock.gettimeout() != 0.0:         # someone used pcan.send with a timeout
            sock.settimeout(0.0)
            self.mc._last_send_timeout = 0.0
        recv, echo = sock.recv, self.echo
        while True:
            try:
                raw = recv(self.max_buffer)
            except (BlockingIOError, InterruptedError):
                return None
            except OSError as e:
                raise can.CanOperationError("failed to receive via socket") from e
            if echo in raw:
                continue
            try:
                d = msgpack.unpackb(raw, raw=False)
                d["timestamp"] = time.time()
                msg = can.Message(check=True, **d)
            except Exception as e:
                raise can.CanOperationError("could not unpack received message") from e
            if msg.is_fd and not self.fd_ok:
                continue
            return msg


class Gateway:
    """One python-can bus joined to the emulated bus as the node ``name``."""

    def __init__(self, bus: CanBus, interface: str = "virtual", channel: str | None = None, *,
                 name: str = "gateway", time_base: float | None = None, pcan_bus: can.BusABC | None = None,
                 **bus_kwargs):
        self.bus = bus
        self.interface = interface
        self.channel = channel or DEFAULT_CHANNELS.get(interface)
        self.pcan = pcan_bus if pcan_bus is not None else open_bus(interface, self.channel, **bus_kwargs)
        self.tag = f"stilldeck-emu:{os.getpid()}:{next(_tags)}"
        if time_base is None:
            time_base = time.time() if bus.mode == "realtime" else 0.0
        self.time_base = time_base
        self._wire = _UdpWire.open(self.pcan, self.tag) if interface == "udp_multicast" else None
        self.node = bus.attach(name, self._on_emulated, max_queue=1024)
        self.to_outside = 0
        self.from_outside = 0
        self.rejected = 0        # malformed or FD frames from outside
        self.send_errors = 0
        self._closed = False

    def _on_emulated(self, frame: CanFrame, t: float):
        try:
            if self._wire is not None:
                self._wire.send(frame, self.time_base + t, 0.05)
            else:
                self.pcan.send(to_message(frame, self.time_base + t, self.tag), timeout=0.05)
            self.to_outside += 1
        except (can.CanError, OSError):
            self.send_errors += 1

    def poll(self, max_frames: int = 10000) -> int:
        """Move every frame waiting on the python-can side onto the emulated bus
        (queued at the bus's present time). Returns the number moved."""
        n = 0
        recv = self._wire.recv if self._wire is not None else (lambda: self.pcan.recv(timeout=0.0))
        while n < max_frames:
            try:
                msg = recv()
            except (can.CanError, OSError):
                self.rejected += 1
                break
            if msg is None:
                break
            if msg.channel == self.tag:
                continue  # our own frame looped back by udp_multicast
            if msg.is_error_frame:
                self.bus.inject_error_frame()
                continue
            try:
                frame = from_message(msg)
            except ValueError:
                self.rejected += 1
                continue
            if self.node.send(frame):
                n += 1
        self.from_outside += n
        return n

    def stats(self) -> dict:
        return {"interface": self.interface, "channel": self.channel, "to_outside": self.to_outside,
                "from_outside": self.from_outside, "rejected": self.rejected, "send_errors": self.send_errors}

    def close(self):
        if not self._closed:
            self._closed = True
            self.bus.detach(self.node.name)
            self.pcan.shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
