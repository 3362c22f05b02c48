"""stilldeck: the host tool for the StillDeck drives on a CAN bus.

    stilldeck [-i IFACE] [-c CHANNEL] [--config FILE] [--json] COMMAND ...

Bus options as in python-can's own tools (-i/--interface, -c/--channel,
-b/--bitrate, --bus-kwargs), before or after the command; what is not given
comes from stilldeck.ini [bus], then python-can's own configuration
(CAN_INTERFACE, CAN_CHANNEL, CAN_CONFIG, ~/.canrc). Exit status: 0 ok,
1 other error, 2 bad arguments or configuration, 3 no bus, 4 no node
answering, 5 node in fault, 6 SDO abort, 130 interrupted, 143 terminated.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import time

from . import argtypes, cia402, config as cfgmod
from .argtypes import ArgumentParser, node_list
from .busio import INTERFACES
from .cmd_bus import NMT_COMMANDS, cmd_nmt, cmd_scan, cmd_sdo, cmd_version
from .cmd_drive import cmd_mode, cmd_state, fault_detail, fault_names, fault_text, mode_arg, statusword
from .cmd_monitor import cmd_monitor
from .commission import ConnLink, check_homed, cmd_commission, cmd_home, home_offset_arg
from .params import cmd_params_load, cmd_params_save
from .cmd_motion import cmd_move, cmd_tune
from .cmd_record import LOG_SUFFIXES, channel_name, cmd_log, cmd_plot
from .connection import Connection
from .errors import EXIT_CODES, BadArgument, Interrupted, NodeFault, NoNode, SdoAbort, StillDeckError, Terminated
from .output import emit as _emit, report_error

# names the compensate command (and older callers) use
parse_nodes = node_list
_statusword, _fault_detail, _fault_text = statusword, fault_detail, fault_text


def positive(kind=float):
    """argparse type: a finite number > 0."""
    return argtypes.number(kind, 0, None, lo_open=True, what="must be positive")


# ---------------------------------------------------------------------------
# commands (the others live in cmd_*.py)

def cmd_faults(args, conn):
    out = []
    for n in args.nodes:
        sw = _statusword(conn, n)
        bits = conn.read_int(n, 0x2006, 1, "<I")
        info = {"node": n, "statusword": sw, "state": cia402.state_of(sw),
                "error_register": conn.read_int(n, 0x1001, 0, "<B"),
                "error_code": conn.read_int(n, 0x603F, 0, "<H"),
                "faults": bits, "fault_names": fault_names(bits),
                "trip_count": conn.read_int(n, 0x2006, 3, "<I"),
                "comm_fault": conn.read_int(n, 0x2006, 4, "<B"), "after_reset": None}
        count = conn.read_int(n, 0x1003, 0, "<B")
        info["history"] = [conn.read_int(n, 0x1003, k, "<I") for k in range(1, min(count, 8) + 1)]
        if args.reset:
            conn.write_int(n, 0x6040, 0, "<H", 0)
            conn.write_int(n, 0x6040, 0, "<H", cia402.CW_FAULT_RESET)
            time.sleep(0.05)
            sw = _statusword(conn, n)
            info["after_reset"] = cia402.state_of(sw)
            if sw & 0x08:
                raise NodeFault(f"node {n}: fault persists after reset ({_fault_detail(conn, n)})")
        out.append(info)
    lines = []
    for i in out:
        history = " ".join(f"0x{h:08X}" for h in i["history"])
        lines.append(f"node {i['node']}: {i['state']}, error register 0x{i['error_register']:02X}, "
                     f"error code 0x{i['error_code']:04X}, faults: {_fault_text(i['faults'])}, "
                     f"trips {i['trip_count']}, comm fault {i['comm_fault']}, history {history or '(empty)'}"
                     + (f" -> after reset {i['after_reset']}" if i["after_reset"] else ""))
    _emit(args, {"nodes": out}, "\n".join(lines))


class MasterBusy(StillDeckError):
    """Another master's SYNC or heartbeat is on the bus (compensate refuses to start)."""
    exit_code = 7


def cmd_compensate(args, conn):
    import signal
    from .master import CompensationMaster
    from .rt import run_master
    comp_cfg = conn.cfg.get("compensate", {})
    cycle_ms = args.cycle_ms or float(comp_cfg.get("cycle_ms", 5.0))
    verbose = not args.json

    def log(msg):
        if verbose:
            print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)
    try:
        master = CompensationMaster(
            None, nodes=args.nodes, cycle_s=cycle_ms * 1e-3,
            lead_s=None if args.lead_ms is None else args.lead_ms * 1e-3,
            ramp_s=args.ramp_s, settle_s=args.settle_s, duration_s=args.duration,
            sync_watchdog=args.sync_watchdog, sdo_timeout_s=conn.timeout, log=log,
            mru_timeout_s=args.mru_timeout_ms * 1e-3, envelope_policy=args.envelope_policy,
            listen_s=args.listen_ms * 1e-3)
    except ValueError as e:
        raise BadArgument(str(e)) from None
    check_homed(ConnLink(conn), args.nodes)        # never home legs unannounced: refuse (stilldeck home)
    conn.close()             # the SDO network's notifier would take the master's frames: a fresh bus for it
    stats = run_master(master, conn.bus(), max_s=args.max_s)
    env = stats.get("envelope") or {}
    if env.get("saturated_cycles"):
        log(f"envelope: saturated {100 * env['saturated_share']:.2f} % of the cycles "
            f"(policy {env['policy']}, heave given up at most {env['heave_given_up_max_mm']} mm)")
    if master.error is not None and master.error.kind != "interrupted":
        if args.json:                      # the figures of the run and the stop, then the error
            _emit(args, stats, "")
        kind = master.error.kind
        if kind == "sdo-abort":
            err = StillDeckError(str(master.error))
            err.exit_code = SdoAbort.exit_code
            raise err
        cls = {"no-node": NoNode, "fault": NodeFault, "busy": MasterBusy}.get(kind, StillDeckError)
        raise cls(str(master.error))
    _emit(args, stats, "compensation finished: " + ", ".join(
        f"{k} {v}" for k, v in stats.items() if v is not None and not isinstance(v, dict) and k != "error"))
    if stats.get("interrupted"):
        sig = getattr(signal, stats["interrupted"], signal.SIGINT)
        err = StillDeckError(f"interrupted ({stats['interrupted']}): drives handed back "
                             f"({'coordinated stop' if master.error else 'ramped out to neutral'})")
        err.exit_code = 128 + int(sig)
        raise err


# ---------------------------------------------------------------------------
# parser

def _bus_options(common):
    g = common.add_argument_group("bus (as python-can's tools; default: stilldeck.ini [bus], then python-can's "
                                  "config: CAN_INTERFACE, CAN_CHANNEL, CAN_CONFIG, ~/.canrc)")
    g.add_argument("-i", "--interface", choices=INTERFACES, metavar="IFACE", default=argparse.SUPPRESS,
                   help="any python-can interface: socketcan, slcan, pcan, kvaser, socketcand, gs_usb, "
                        "udp_multicast, virtual (this process only) ...")
    g.add_argument("-c", "--channel", default=argparse.SUPPRESS,
                   help="socketcan: can0/vcan0; slcan: /dev/ttyACM0[@baud] or socket://HOST:PORT; "
                        "udp_multicast: the group (default 239.74.163.2; benches apart need their own --port)")
    g.add_argument("-b", "--bitrate", type=argtypes.bitrate, default=argparse.SUPPRESS,
                   help="bit rate, where the interface sets it (socketcan: set with `ip link`)")
    g.add_argument("--fd", action="store_true", default=argparse.SUPPRESS, help="CAN FD (python-can's --fd)")
    g.add_argument("--data-bitrate", type=argtypes.data_bitrate, default=argparse.SUPPRESS,
                   help="CAN FD data-phase bit rate")
    g.add_argument("--port", type=argtypes.udp_port, default=argparse.SUPPRESS,
                   help="UDP port (udp_multicast: python-can binds the port, not the group, so it is what "
                        "keeps benches apart; default 43113)")
    g.add_argument("--bus-kwargs", nargs="+", action=argtypes.BusKwargs, metavar="KEY=VALUE",
                   default=argparse.SUPPRESS,
                   help="more keyword arguments for the interface's bus class, as python-can's tools take "
                        "them (e.g. tty_baudrate=460800 sleep_after_open=0); put it last")
    g = common.add_argument_group("tool")
    g.add_argument("--config", default=argparse.SUPPRESS,
                   help="INI file: [bus] and a section per command (default $STILLDECK_CONFIG, "
                        "./stilldeck.ini, ~/.config/stilldeck.ini)")
    g.add_argument("--eds", default=argparse.SUPPRESS, help="EDS for object names (default docs/canopen/stilldeck.eds)")
    g.add_argument("--timeout", type=argtypes.sdo_timeout_s, default=argparse.SUPPRESS,
                   help="SDO answer timeout in s (default 0.5)")
    g.add_argument("--json", action="store_true", default=argparse.SUPPRESS,
                   help="machine-readable output (schemas in docs/host-tool.md); errors as JSON too")


def build_parser() -> argparse.ArgumentParser:
    common = ArgumentParser(add_help=False)
    _bus_options(common)
    positive_s = argtypes.positive_s

    p = ArgumentParser(prog="stilldeck", description=__doc__.split("\n\n")[0],
                       parents=[common], formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="exit status: " + ", ".join(f"{k} {v}" for k, v in EXIT_CODES.items()))
    p.add_argument("--version", action="store_true",
                   help="host versions, and each drive's 0x100A where a bus is configured (nodes 1-6)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    s = sub.add_parser("scan", parents=[common], help="find nodes by heartbeat and identity")
    s.add_argument("--time", type=positive_s, default=1.0, help="listening time in s (default 1)")
    s.set_defaults(func=cmd_scan)

    s = sub.add_parser("nmt", parents=[common], help="NMT command to one, several or all nodes")
    s.add_argument("command_name", choices=list(NMT_COMMANDS), metavar="CMD",
                   help="one of " + ", ".join(NMT_COMMANDS))
    s.add_argument("-n", "--nodes", type=node_list, default=None, help="node-IDs (default: all, node 0)")
    s.set_defaults(func=cmd_nmt)

    s = sub.add_parser("sdo", parents=[common], help="SDO read/write by index:sub or EDS name")
    ssub = s.add_subparsers(dest="action", metavar="ACTION")
    ssub.required = True
    types = ", ".join(["u8", "u16", "u32", "i8", "i16", "i32", "str", "hex"])
    r = ssub.add_parser("read", parents=[common], help="read an object")
    r.add_argument("node", type=argtypes.node_id)
    r.add_argument("object", help="index:sub in hex (0x6041:0) or an EDS name ('Statusword')")
    r.add_argument("--type", choices=types.split(", "), metavar="TYPE", help=f"{types} (default from the EDS)")
    r.set_defaults(func=cmd_sdo)
    w = ssub.add_parser("write", parents=[common], help="write an object")
    w.add_argument("node", type=argtypes.node_id)
    w.add_argument("object", help="index:sub in hex (0x6060:0) or an EDS name ('Modes of operation')")
    w.add_argument("value", help="integer (0x.., -5 ok), string (--type str) or hex bytes (--type hex)")
    w.add_argument("--type", choices=types.split(", "), metavar="TYPE", help=f"{types} (default from the EDS)")
    w.set_defaults(func=cmd_sdo)

    s = sub.add_parser("state", parents=[common], help="show or change the CiA 402 state")
    s.add_argument("node", type=argtypes.node_id)
    s.add_argument("target", nargs="?", choices=list(cia402.TARGETS) + ["fault-reset"],
                   help="wanted state (omit to show); quick-stop ends where the drive's 0x605A says")
    s.set_defaults(func=cmd_state)

    s = sub.add_parser("mode", parents=[common], help="show or set the mode of operation")
    s.add_argument("node", type=argtypes.node_id)
    s.add_argument("mode", nargs="?", type=mode_arg, help="csp (8), csv (9) or a number")
    s.set_defaults(func=cmd_mode)

    s = sub.add_parser("move", parents=[common], help="move one leg (CSP, node must be enabled)")
    s.add_argument("node", type=argtypes.node_id)
    s.add_argument("position_mm", type=argtypes.mm(), metavar="MM",
                   help="stroke from mid-stroke in mm; checked against the drive's 0x607D first")
    s.add_argument("--speed", type=argtypes.number(float, 0, 1000, lo_open=True, what="must be in (0..1000] mm/s"),
                   default=20.0, help="mean speed in mm/s (default 20)")
    s.add_argument("--cycle-ms", type=argtypes.cycle_ms, default=5.0, help="SYNC cycle in ms, 1..100 (default 5)")
    s.add_argument("--tolerance", type=argtypes.number(float, 0, 100, lo_open=True, what="must be in (0..100] mm"),
                   default=0.1, help="position error in mm accepted at the end (default 0.1)")
    s.add_argument("--settle", type=positive_s, default=2.0,
                   help="seconds to wait for the leg to reach the target after the ramp (default 2)")
    s.set_defaults(func=cmd_move)

    s = sub.add_parser("tune", parents=[common], help="step response of one leg: rise time, overshoot, settling",
                       description="A step of the CSP position target on one enabled leg (mode csp); the "
                       "response is the drive's own TPDO1 (position actual at each SYNC). Prints rise time "
                       "(10-90 %%), overshoot, settling time and steady-state error and writes a PNG; then "
                       "returns to the start along a smooth ramp. The drive rate-limits a CSP step to its "
                       "top speed: the figures are those of the leg as the drive runs it.")
    s.add_argument("node", type=argtypes.node_id)
    s.add_argument("--step", type=argtypes.number(float, -50, 50, nonzero=True, what="must be -50..50 mm, not 0"), default=2.0,
                   help="step in mm (default 2; below the following-error window 0x6065)")
    s.add_argument("--hold", type=argtypes.number(float, 0.05, 30, what="must be 0.05..30 s"), default=1.0,
                   help="seconds recorded after the step (default 1)")
    s.add_argument("--pre", type=argtypes.number(float, 0.01, 10, what="must be 0.01..10 s"), default=0.2,
                   help="seconds held before the step (default 0.2)")
    s.add_argument("--cycle-ms", type=argtypes.cycle_ms, default=5.0, help="SYNC cycle in ms, 1..100 (default 5)")
    s.add_argument("--band", type=argtypes.number(float, 0, 50, lo_open=True, what="must be in (0..50] %"),
                   default=2.0, help="settling band in %% of the final value (default 2)")
    s.add_argument("--speed", type=argtypes.number(float, 0, 1000, lo_open=True, what="must be in (0..1000] mm/s"),
                   default=20.0, help="mean speed of the return to the start, mm/s (default 20)")
    s.add_argument("--no-return", action="store_true", help="stay at the stepped position")
    s.add_argument("-o", "--out", default=None, help="PNG to write (default stilldeck-tune-nodeN.png)")
    s.set_defaults(func=cmd_tune)

    s = sub.add_parser("monitor", parents=[common], help="live table of the legs")
    s.add_argument("-n", "--nodes", type=node_list, default=list(range(1, 7)), help="node-IDs (default 1-6)")
    s.add_argument("--period", type=positive_s, default=0.5, help="refresh period in s (default 0.5)")
    s.add_argument("--count", type=argtypes.count, default=None, help="stop after N refreshes")
    s.add_argument("--passive", action="store_true",
                   help="read the PDOs on the bus instead of polling by SDO (while a master runs SYNC)")
    s.set_defaults(func=cmd_monitor)

    s = sub.add_parser("log", parents=[common], help="record the bus to " + ", ".join(LOG_SUFFIXES))
    s.add_argument("file", help="the format follows the suffix: " + ", ".join(LOG_SUFFIXES) +
                   " (python-can's writers; .log is can-utils' candump -l format)")
    s.add_argument("--duration", type=positive_s, default=None, help="seconds (default: until Ctrl-C)")
    s.add_argument("--count", type=argtypes.count, default=None, help="stop after N frames")
    s.add_argument("--channel-name", type=channel_name, default=None,
                   help="interface name written for every frame (default: the SocketCAN device, else can0)")
    s.set_defaults(func=cmd_log)

    s = sub.add_parser("plot", parents=[common],
                       help="plot leg positions and deck motion (live or from a log), or any objects live")
    src = s.add_mutually_exclusive_group()
    src.add_argument("--log", help="log file (" + ", ".join(LOG_SUFFIXES) + ")")
    src.add_argument("--live", type=argtypes.object_list, metavar="OBJECTS",
                     help="poll these objects by SDO and plot them, e.g. 6064,606C or 'Position actual value'")
    s.add_argument("--duration", type=positive_s, default=5.0, help="live recording time in s (default 5)")
    s.add_argument("--period", type=positive_s, default=0.05, help="--live: sampling period in s (default 0.05)")
    s.add_argument("-n", "--nodes", type=node_list, default=list(range(1, 7)), help="legs (default 1-6)")
    s.add_argument("-o", "--out", default="stilldeck-plot.png", help="PNG to write")
    s.add_argument("--refresh", type=positive_s, default=None,
                   help="live: rewrite the PNG every S seconds while recording")
    s.add_argument("--window", type=positive_s, default=10.0, help="live refresh: seconds shown (default 10)")
    s.set_defaults(func=cmd_plot)

    s = sub.add_parser("version", parents=[common], help="host versions and each drive's 0x100A")
    s.add_argument("-n", "--nodes", type=node_list, default=list(range(1, 7)), help="drives (default 1-6)")
    s.set_defaults(func=cmd_version)

    s = sub.add_parser("faults", parents=[common], help="read (and reset) drive faults")
    s.add_argument("nodes", type=parse_nodes, help="node-IDs or all")
    s.add_argument("--reset", action="store_true", help="fault reset (controlword bit 7 rising edge)")
    s.set_defaults(func=cmd_faults)

    s = sub.add_parser("commission", parents=[common],
                       help="per drive: calibration, rotor alignment, homing; report the offsets; --save stores",
                       description="For each drive in turn, by SDO: the enable sequence (current-sensor "
                       "calibration, rotor alignment, brake release), CiA 402 homing (0x6060 = 6, method 0x6098), "
                       "the identified offsets (0x2011, 0x2012) and the homing result (0x2014); then the drive is "
                       "switched off (brake, power off) and with --save its parameters are stored (0x1010). A "
                       "drive that fails a step is stopped, braked and switched off, nothing is stored for it, "
                       "and the exit status is not 0 (docs/commissioning.md).")
    s.add_argument("-n", "--nodes", type=parse_nodes, default=list(range(1, 7)), help="drives (default 1-6)")
    s.add_argument("--save", action="store_true", help="store each commissioned drive's parameters (0x1010 'save')")
    s.add_argument("--home-method", type=argtypes.number(int, -128, 127, what="a homing method -128..127"),
                   default=None, help="0x6098 to use: 5 (switch + index, the drive's default), 6, 21, 22, 33, 34, "
                   "35/37 (present position, no motion); default: the drive's")
    s.add_argument("--home-offset", type=home_offset_arg, default="auto",
                   help="0x607C: auto (switch edge + learnt index distance: position = stroke from mid-stroke; "
                   "switch methods), keep, or um (default auto)")
    s.add_argument("--switch-edge-mm", type=argtypes.mm(-100, 100), default=-90.0,
                   help="stroke of the home switch's edge for --home-offset auto (default -90)")
    s.add_argument("--enable-timeout", type=positive(), default=10.0,
                   help="seconds for the enable sequence incl. the alignment (default 10)")
    s.set_defaults(func=cmd_commission)

    s = sub.add_parser("home", parents=[common], help="home every drive together, then to mid-stroke",
                       description="All drives at once, by SDO, as a platform homes: enable, CiA 402 homing "
                       "(0x6060 = 6, each drive's 0x6098; switch methods: home offset 0x607C = switch edge + the "
                       "learnt index distance, applied by a second homing), every leg to mid-stroke in profile "
                       "position (all arriving together), then switched off (brakes closed). The legs retract onto "
                       "their home switches (90 mm below mid-stroke). A drive that fails is stopped and braked, "
                       "every other one too (docs/commissioning.md).")
    s.add_argument("-n", "--nodes", type=parse_nodes, default=list(range(1, 7)), help="drives (default 1-6)")
    s.add_argument("--switch-edge-mm", type=argtypes.mm(-100, 100), default=-90.0,
                   help="stroke of the home switch's edge (default -90)")
    s.add_argument("--return-speed-mm-s", type=positive(), default=20.0,
                   help="mean speed of the move to mid-stroke, mm/s (default 20)")
    s.add_argument("--enable-timeout", type=positive(), default=10.0,
                   help="seconds for the enable sequence incl. the alignment (default 10)")
    s.set_defaults(func=cmd_home)

    s = sub.add_parser("params", parents=[common], help="save / load the drives' configurable objects (DCF or JSON)")
    psub = s.add_subparsers(dest="action", metavar="ACTION")
    psub.required = True
    for name, func, what in (("save", cmd_params_save, "read the configurable objects into FILE"),
                             ("load", cmd_params_load, "check FILE against the drive, then write what differs")):
        r = psub.add_parser(name, parents=[common], help=what)
        r.add_argument("file", metavar="FILE", help=".dcf (CiA 306, one node per file: {node} in the name for "
                       "several) or .json (all nodes)")
        r.add_argument("-n", "--nodes", type=parse_nodes, default=[1], help="drives (default 1)")
        if name == "load":
            r.add_argument("--save", action="store_true", help="then store them in the drive (0x1010 'save')")
        r.set_defaults(func=func)

    s = sub.add_parser("compensate", parents=[common], help="run the motion-compensation master",
                       description="Run the motion-compensation master (docs/host-tool.md): set-up, ramp in, "
                       "compensate, ramp out on --duration or Ctrl-C (a second Ctrl-C stops all legs at once), "
                       "hand the drives back switched off, braked and unsupervised.",
                       epilog="exit status as for every command; also 7 another master is on the bus (its SYNC "
                       "or heartbeat was heard; nothing was sent), 130 interrupted by Ctrl-C (143 SIGTERM) "
                       "after the drives were handed back")
    s.add_argument("-n", "--nodes", type=parse_nodes, default=list(range(1, 7)), help="drives (default 1-6)")
    s.add_argument("--cycle-ms", type=positive(), default=None, help="SYNC/CSP cycle in ms (default 5)")
    s.add_argument("--duration", type=positive(), default=None,
                   help="seconds of compensation after the ramp-in (default: until Ctrl-C)")
    s.add_argument("--ramp-s", type=positive(), default=1.0, help="ramp in/out time (default 1 s)")
    s.add_argument("--settle-s", type=positive(), default=0.5, help="hold at neutral before switching off")
    s.add_argument("--lead-ms", type=float, default=None,
                   help="prediction lead (default 2 cycles: target latched at the next SYNC, reached one later)")
    s.add_argument("--envelope-policy", choices=("saturate", "neutral"), default="saturate",
                   help="a sea beyond the workspace: saturate (default: the pose is limited, roll and pitch "
                   "kept, heave given up first) or neutral (ramp to mid-stroke and hold: the reduced mode)")
    s.add_argument("--sync-watchdog", action="store_true",
                   help="set 0x1006 so the drives quick-stop on SYNC loss (1.5 cycles; needs a real-time host)")
    s.add_argument("--mru-timeout-ms", type=positive(), default=500.0,
                   help="MRU silence that stops all legs (default 500; meanwhile the prediction is held)")
    s.add_argument("--listen-ms", type=positive(), default=300.0,
                   help="listen for another master's SYNC / heartbeat before starting (default 300)")
    s.add_argument("--max-s", type=positive(), default=None, help="hard limit on the whole run")
    s.set_defaults(func=cmd_compensate)

    from .cmd_flash import register as register_flash
    register_flash(sub, common, node_list)
    return p


_PARSER = None
_BUS_DESTS = ("interface", "channel", "bitrate", "fd", "data_bitrate", "port", "bus_kwargs", "config", "eds",
              "timeout")


def _parse(argv):
    """Parse, then read stilldeck.ini; a command's own section gives its
    option defaults (converted and checked like the options)."""
    global _PARSER
    if _PARSER is None:
        _PARSER = build_parser()            # built once: main() may run many times in one process
    args = _PARSER.parse_args(argv)
    for name in _BUS_DESTS:
        if not hasattr(args, name):
            setattr(args, name, None)
    args.json = getattr(args, "json", False)
    args._emitted = False
    sub = _subparsers(_PARSER)
    ini = cfgmod.load(args.config, {name: _leaves(p) for name, p in sub.choices.items()})
    every = {name: cfgmod.command_defaults(ini, name, _leaves(sub.choices[name]))    # all checked, one used
             for name in ini.sections if name != "bus"}
    if args.command is None:
        if not args.version:
            _PARSER.error("a command is required (or --version)")
        args.command, args.func, args.nodes, args.lenient_bus = "version", cmd_version, list(range(1, 7)), True
        return args, ini
    defaults = every.get(args.command)
    if defaults:                            # a fresh parser, so the cached one keeps its defaults
        fresh = build_parser()
        for leaf in _leaves(_subparsers(fresh).choices[args.command]):
            leaf.set_defaults(**{k: v for k, v in defaults.items() if any(a.dest == k for a in leaf._actions)})
        args2 = fresh.parse_args(argv)
        for k, v in vars(args).items():
            if not hasattr(args2, k):
                setattr(args2, k, v)
        args = args2
    return args, ini


def _subparsers(parser):
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))


def _leaves(parser):
    """The parser itself, or its own sub-commands' parsers (sdo read / write)."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return list(subs[0].choices.values()) if subs else [parser]


class _SigTerm(KeyboardInterrupt):
    """SIGTERM, delivered like Ctrl-C so commands close their files; exit 143."""


def _on_sigterm(signum, frame):
    raise _SigTerm()


def main(argv=None):
    """The console entry point: returns the exit status (never raises)."""
    import logging
    # python-canopen and python-can log timeouts as warnings; the errors we raise say it better
    for name in ("canopen", "can"):
        logging.getLogger(name).setLevel(logging.CRITICAL)
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    as_json = "--json" in argv[:argv.index("--")] if "--" in argv else "--json" in argv
    args = conn = None
    old_term = None
    if _main_thread():
        old_term = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        try:
            args, ini = _parse(argv)
            as_json = args.json
            conn = Connection(args, ini)
            rc = args.func(args, conn)
            return rc or 0
        finally:
            if conn is not None:
                try:
                    conn.close()
                except Exception:  # noqa: BLE001 - the command's own result or error counts, not this
                    pass
    except SystemExit as e:                 # --help
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    except StillDeckError as e:
        report_error(e, as_json, getattr(args, "_emitted", False))
        return e.exit_code
    except _SigTerm:
        report_error(Terminated("terminated"), as_json, getattr(args, "_emitted", False))
        return Terminated.exit_code
    except KeyboardInterrupt:
        report_error(Interrupted("interrupted"), as_json, getattr(args, "_emitted", False))
        return Interrupted.exit_code
    except BrokenPipeError:                 # `stilldeck monitor | head`: the reader left
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 1
    except Exception as e:  # noqa: BLE001 - a bug: still one line, the traceback on request
        if os.environ.get("STILLDECK_DEBUG"):
            raise
        report_error(StillDeckError(f"internal error: {type(e).__name__}: {e} "
                                    f"(STILLDECK_DEBUG=1 shows the traceback)"), as_json)
        return 1
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)


def _main_thread():
    import threading
    return threading.current_thread() is threading.main_thread()


if __name__ == "__main__":
    sys.exit(main())
