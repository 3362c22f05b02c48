"""Run several `stilldeck` commands in one interpreter (inside the vcan guest).

Every Python start costs seconds in the guest (~30x slower than the host),
so the auxiliary set-up steps of the HIL check (heartbeat times, enabling the
legs the test does not move) go through the host tool's own CLI entry point
``stilldeck.cli.main`` in one process instead of one `stilldeck` per step.

    python guest_batch.py OUT_JSON BUS_ARGS... -- CMD... [:: CMD...]...

BUS_ARGS (e.g. ``-i socketcan -c vcan0 --timeout 5 --json``) are put in front
of every command. A command may start with ``@NAME`` to name its record.
OUT_JSON gets one record per command: name, argv, exit status, stdout
(parsed as JSON when it is), seconds taken. Every command runs even if an
earlier one failed; exit status: the highest of the commands'.

Two steps are not stilldeck commands: ``!wait-frames CAN_ID COUNT [TIMEOUT_S]``
waits until COUNT frames with that identifier have passed on the bus;
waiting for heartbeats or MRU frames waits for *simulated* time, which is
what matters when the emulator runs slower than the wall clock.
``!send CAN_ID [HEXDATA]`` sends one frame (like can-utils' cansend).
"""
import contextlib
import io
import json
import sys
import time


def main(argv):
    if len(argv) < 3 or "--" not in argv:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    out_json = argv[0]
    cut = argv.index("--")
    bus, rest = argv[1:cut], argv[cut + 1:]
    cmds, cur = [], []
    for a in rest:
        if a == "::":
            cmds.append(cur)
            cur = []
        else:
            cur.append(a)
    cmds.append(cur)
    cmds = [c for c in cmds if c]

    from stilldeck.cli import main as stilldeck_main

    def bus_opt(name, default=None):
        return bus[bus.index(name) + 1] if name in bus and bus.index(name) + 1 < len(bus) else default

    def wait_frames(can_id, count, timeout_s=60.0):
        import can
        can_id, count, timeout_s = int(can_id, 0), int(count), float(timeout_s)
        seen = 0
        deadline = time.monotonic() + timeout_s
        with can.Bus(interface=bus_opt("-i", "socketcan"), channel=bus_opt("-c", "vcan0"),
                     can_filters=[{"can_id": can_id, "can_mask": 0x7FF, "extended": False}]) as b:
            while seen < count and time.monotonic() < deadline:
                if b.recv(timeout=max(0.0, deadline - time.monotonic())) is not None:
                    seen += 1
        print(json.dumps({"can_id": can_id, "wanted": count, "seen": seen}))
        return 0 if seen >= count else 1

    def send_frame(can_id, hexdata=""):
        import can
        msg = can.Message(arbitration_id=int(can_id, 0), data=bytes.fromhex(hexdata), is_extended_id=False)
        with can.Bus(interface=bus_opt("-i", "socketcan"), channel=bus_opt("-c", "vcan0")) as b:
            b.send(msg, timeout=1.0)
        print(json.dumps({"sent": f"{msg.arbitration_id:03X}#{hexdata.upper()}"}))
        return 0

    records, worst = [], 0
    for i, cmd in enumerate(cmds):
        name = cmd[0][1:] if cmd[0].startswith("@") else f"cmd{i}"
        cmd = cmd[1:] if cmd[0].startswith("@") else cmd
        buf = io.StringIO()
        t0 = time.monotonic()
        with contextlib.redirect_stdout(buf):
            try:
                if cmd[0] == "!wait-frames":
                    rc = wait_frames(*cmd[1:])
                elif cmd[0] == "!send":
                    rc = send_frame(*cmd[1:])
                else:
                    rc = stilldeck_main(bus + cmd)
            except SystemExit as e:  # argparse errors exit
                rc = e.code if isinstance(e.code, int) else 1
        rc = rc or 0
        text = buf.getvalue()
        try:
            parsed = json.loads(text)
        except ValueError:
            parsed = text
        records.append({"name": name, "argv": cmd if cmd[0].startswith("!") else ["stilldeck"] + bus + cmd, "rc": rc, "out": parsed,
                        "seconds": round(time.monotonic() - t0, 2)})
        label = " ".join(cmd) if cmd[0].startswith("!") else "stilldeck " + " ".join(cmd)
        print(f"guest_batch: {label}: exit {rc} ({records[-1]['seconds']} s) "
              f"{text.strip()[:160]}", flush=True)
        worst = max(worst, rc)
    with open(out_json, "w") as f:
        json.dump(records, f, indent=1)
    return worst


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
