"""The CAN parts of ``stilldeck-emu`` (imported by stilldeck_emu.cli):

    register(subparsers)          adds ``serve``
    add_via_can_option(parser)    adds ``--via-can`` (and the bus options) to run / compare
    run_via_can(args) -> dict     the run's JSON dict plus bus_load and latency_ms
    SignedParser                  the argparse parser class of stilldeck-emu (signed values)
"""
from __future__ import annotations

import argparse
import re

from .canbus import INTERFACES


class SignedParser(argparse.ArgumentParser):
    """argparse, but a value that starts with a minus sign and a digit, "."
    or inf/nan is a value: ``--pose -8,12,-35,0,0,0`` (argparse's own pattern,
    ^-\\d+$|^-\\d*\\.\\d+$, takes a signed list for an option). No option of
    stilldeck-emu looks like a number. Sub-parsers inherit the class."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)


def _nodes(spec):
    out = []
    try:
        for part in spec.split(","):
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                out.extend(range(a, b + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad node list {spec!r} (e.g. 1-6 or 1,3)") from None
    if not out or any(not 1 <= n <= 6 for n in out):
        raise argparse.ArgumentTypeError(f"drive nodes are legs 1..6, got {spec!r}")
    return tuple(sorted(set(out)))


def _number(kind, ok, what):
    """argparse type: a number of `kind` for which ok(v) holds, else 'what, got ...'."""
    def conv(text):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"not {'an integer' if kind is int else 'a number'}: {text!r}") from None
        if not ok(v):
            raise argparse.ArgumentTypeError(f"{what}, got {text!r}")
        return v
    return conv


_bitrate = _number(int, lambda v: 10_000 <= v <= 1_000_000, "classic CAN bit rate 10000..1000000")
_cycle = _number(float, lambda v: 1.0 <= v <= 100.0, "SYNC cycle 1..100 ms")
_prob = _number(float, lambda v: 0.0 <= v < 1.0, "probability 0..1")
_duration = _number(float, lambda v: v > 0, "must be positive")


def _firmware(text):
    import pathlib
    from stilldeck import fwimage
    p = pathlib.Path(text)
    try:
        fwimage.load(p.read_bytes())
    except (OSError, fwimage.ImageError) as e:
        raise argparse.ArgumentTypeError(f"{text}: {e}")
    return p


def _cut(text):
    try:
        n, b = (int(x, 0) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NODE:BYTES, e.g. 3:20480")
    if not 1 <= n <= 127 or b < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: node 1..127, bytes >= 0")
    return n, b


def cmd_serve(args):
    from .serve import main_serve
    return main_serve(args)


def register(subparsers):
    from .cli import _scenario_names
    p = subparsers.add_parser(
        "serve", help="run drives, platform, ship and MRU in real time on a CAN bus",
        description="Run the six drives (firmware CANopen nodes 1-6), the platform, the ship and the "
        "motion reference unit (node 0x30) in real time behind a python-can bus until Ctrl-C. "
        "Prints a status line per second to stderr and a JSON summary to stdout at the end.")
    p.add_argument("-i", "--interface", choices=INTERFACES, default="virtual",
                   help="python-can interface (default virtual)")
    p.add_argument("-c", "--channel", default=None,
                   help="channel (virtual: a name; udp_multicast: group, default 239.74.163.2; socketcan: vcan0)")
    p.add_argument("--port", type=int, default=None, help="UDP port (udp_multicast)")
    p.add_argument("--nodes", type=_nodes, default=(1, 2, 3, 4, 5, 6),
                   help="legs served as CANopen nodes (default 1-6; the others hold mid-stroke)")
    p.add_argument("--scenario", default="regular", choices=_scenario_names(), help="deck motion (default regular)")
    p.add_argument("--bitrate", type=_bitrate, default=1_000_000, help="emulated bus bit rate (default 1000000)")
    p.add_argument("--duration", type=_duration, default=None, help="stop after S seconds (default: Ctrl-C)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sensor", choices=("ideal", "mru"), default="ideal")
    p.add_argument("--quiet", action="store_true", help="no status lines")
    p.add_argument("--firmware", type=_firmware, default=None, metavar="IMAGE",
                   help="image or update bundle put into every node's emulated flash (default: a placeholder "
                   "image, version 0.0.0-emu); downloads over 0x1F50 go into the other slot")
    p.add_argument("--cut-power", type=_cut, action="append", metavar="NODE:BYTES",
                   help="cut that node's power at byte BYTES of a program download (back after 1 s)")
    p.add_argument("--param-store", type=_store_dir, default="ram", metavar="DIR|ram|none",
                   help="each node's parameter store (0x1010 save / 0x1011 load): ram (default: kept while serve "
                   "runs, across a node's power cycle), a directory (DIR/node<N>.nvm: kept across serve runs) or "
                   "none (0x1010 aborts 0x08000020, as a drive without one)")
    from .vessel_cli import add_vessel_options
    add_vessel_options(p, default_note="table2-bem, the most faithful")
    p.set_defaults(func=cmd_serve)
    return p


def _store_dir(text):
    import os
    if text in ("ram", "none"):
        return None if text == "none" else "ram"
    if not os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"not a directory: {text!r} (or ram, none)")
    return text


def add_via_can_option(parser):
    g = parser.add_argument_group("over CAN")
    g.add_argument("--via-can", action="store_true",
                   help="run the compensation master (the host tool's) over the emulated CAN bus, in lockstep")
    g.add_argument("--bitrate", type=_bitrate, default=1_000_000, help="bus bit rate with --via-can (default 1000000)")
    g.add_argument("--cycle-ms", type=_cycle, default=5.0, help="SYNC/CSP cycle with --via-can (default 5 ms)")
    g.add_argument("--can-loss", type=_prob, default=0.0, metavar="P",
                   help="with --via-can: probability that a frame is lost (seeded)")
    g.add_argument("--can-errors", type=_prob, default=0.0, metavar="P",
                   help="with --via-can: probability that a frame is corrupted (error frame, retransmitted)")


def run_via_can(args) -> dict:
    from . import via_can
    from .cli import _make_scenario, _sim_config
    scen = _make_scenario(args)
    # --setpoints plain: the master sends the compensating pose of the newest
    # sample as it is (no prediction over the pipeline latency, no velocity offset)
    plain = getattr(args, "setpoints", "predictive") == "plain"
    lead_ms = 0.0 if plain else None
    res, summary = via_can.run(scen, args.controller, seed=args.seed, duration_s=args.duration,
                               sim_config=_sim_config(args), cycle_ms=getattr(args, "cycle_ms", 5.0),
                               bitrate=getattr(args, "bitrate", 1_000_000), lead_ms=lead_ms,
                               loss=getattr(args, "can_loss", 0.0), errors=getattr(args, "can_errors", 0.0),
                               feedforward=not plain, envelope_policy=getattr(args, "envelope_policy", "saturate"))
    d = res.to_json()
    d["via_can"] = True
    d.update(summary)
    d["envelope"] = summary["can"]["master"].get("envelope")
    return d
