"""Opening the CAN bus the way python-can's own tools do (-i/--interface,
-c/--channel, --bitrate), with an optional INI config file, and clear errors.

udp_multicast hands a sender its own datagrams back; python-canopen would then
read its own SDO requests as answers. :class:`OwnEchoFilter` tags what this
process sends (python-can's ``channel`` field, which the interface carries)
and drops those frames on receive."""
from __future__ import annotations

import configparser
import itertools
import os
from typing import Optional

import can

from .errors import BadArgument, NoBus

INTERFACES = ("virtual", "udp_multicast", "socketcan")
DEFAULT_CHANNELS = {"virtual": "stilldeck", "udp_multicast": "239.74.163.2", "socketcan": "can0"}
_tag = itertools.count()


class OwnEchoFilter(can.BusABC):
    """Wraps a python-can bus, dropping frames this wrapper itself sent."""

    def __init__(self, inner: can.BusABC):
        self.inner = inner
        self.tag = f"stilldeck:{os.getpid()}:{next(_tag)}"
        super().__init__(channel=getattr(inner, "channel_info", "?"))
        self.channel_info = inner.channel_info

    def send(self, msg: can.Message, timeout: Optional[float] = None) -> None:
        msg.channel = self.tag
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout):
        msg = self.inner.recv(timeout)
        if msg is not None and msg.channel == self.tag:
            return None, False
        return msg, False

    def fileno(self):
        return self.inner.fileno()

    def shutdown(self):
        super().shutdown()
        self.inner.shutdown()


def load_config(path: str | None) -> dict:
    """Read the optional INI file ([bus] interface/channel/bitrate/port,
    [compensate] cycle_ms/ramp_s/...): an explicit path must exist; without
    one $STILLDECK_CONFIG, then ./stilldeck.ini, then ~/.config/stilldeck.ini."""
    explicit = path is not None
    if path is None:
        for cand in (os.environ.get("STILLDECK_CONFIG"), "stilldeck.ini",
                     os.path.expanduser("~/.config/stilldeck.ini")):
            if cand and os.path.isfile(cand):
                path = cand
                break
    if path is None:
        return {}
    if explicit and not os.path.isfile(path):
        raise BadArgument(f"config file {path} not found")
    cp = configparser.ConfigParser()
    try:
        cp.read(path)
    except configparser.Error as e:
        raise BadArgument(f"config file {path}: {e}") from e
    return {s: dict(cp[s]) for s in cp.sections()}


def open_bus(interface: str, channel: str | None = None, bitrate: int | None = None,
             port: int | None = None) -> can.BusABC:
    if interface not in INTERFACES:
        raise BadArgument(f"unknown interface {interface!r}; choose one of {', '.join(INTERFACES)}")
    channel = channel or DEFAULT_CHANNELS[interface]
    kw = {}
    if bitrate and interface == "socketcan":
        pass  # the bit rate of a SocketCAN device is set with `ip link`, not per socket
    if port is not None and interface == "udp_multicast":
        kw["port"] = int(port)
    try:
        bus = can.Bus(interface=interface, channel=channel, **kw)
    except (can.CanError, OSError, ValueError, ImportError) as e:
        hint = ""
        if interface == "socketcan":
            hint = " (is the device up? `ip link set up %s`; this kernel needs SocketCAN support)" % channel
        raise NoBus(f"cannot open CAN bus {interface}:{channel}: {e}{hint}") from e
    if interface == "udp_multicast":
        return OwnEchoFilter(bus)
    return bus
