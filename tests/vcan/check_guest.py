"""Host-side checks of what the vcan guest left in build/vcan/out/.

Runs on the host after the guest has powered off (no 30x slowdown here):

    check_guest.py frames LOG SENT_JSON
        LOG must hold exactly the frames in SENT_JSON (guest_socketcan.py), in order.
    check_guest.py canopen LOG DBC [--nodes 1-6] [--mru 0x30] [--json OUT]
        Classifies every frame by CANopen function code and prints the counts;
        decodes every frame the DBC describes with cantools; fails unless the
        log shows boot-up, heartbeat, SYNC and PDO frames of the expected
        nodes and every DBC-described frame decodes.
    check_guest.py pytest JUNIT_XML
        The project's socketcan tests ran in the guest: at least one test,
        none failed, none skipped (a skip there means vcan0 did not work).

Exit status 0 = pass, 1 = the log does not show what it must, 2 = usage/IO.
"""
import argparse
import collections
import json
import sys

import can


def read_log(path):
    """Frames of a candump -l log, through python-can's own reader."""
    try:
        return list(can.LogReader(path))
    except (OSError, ValueError) as e:
        raise SystemExit(f"check_guest: error: cannot read {path}: {e}")


def cmd_frames(args):
    got = read_log(args.log)
    with open(args.sent) as f:
        sent = json.load(f)
    errors = []
    if len(got) != len(sent):
        errors.append(f"log has {len(got)} frames, {len(sent)} were sent")
    for i, (s, m) in enumerate(zip(sent, got)):
        ok = (m.arbitration_id == s["id"] and m.is_extended_id == s["ext"]
              and m.is_remote_frame == s["rtr"] and m.dlc == s["dlc"]
              and (s["rtr"] or bytes(m.data).hex() == s["data"]))
        if not ok:
            errors.append(f"frame {i}: sent {s}, log has {m}")
    for e in errors:
        print("check_guest: FAIL:", e)
    print(f"check_guest: {args.log}: {len(got)} frames, "
          + ("identical to the sent set" if not errors else f"{len(errors)} mismatches"))
    return 1 if errors else 0


def cmd_pytest(args):
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(args.junit).getroot()
    except (OSError, ET.ParseError) as e:
        print(f"check_guest: FAIL: no pytest result from the guest ({args.junit}: {e})")
        return 1
    cases = root.iter("testcase")
    ran, bad = 0, []
    for c in cases:
        ran += 1
        name = f"{c.get('classname')}::{c.get('name')}"
        for tag in ("failure", "error", "skipped"):
            el = c.find(tag)
            if el is not None:
                bad.append(f"{name} {tag}: {(el.get('message') or '').strip()[:200]}")
    if not ran:
        bad.append("no socketcan test ran in the guest")
    for b in bad:
        print("check_guest: FAIL:", b)
    print(f"check_guest: {ran} socketcan pytest(s) ran in the guest, {ran - len(bad)} passed")
    return 1 if bad else 0


def classify(m):
    """CANopen (CiA 301 predefined connection set) kind of a frame and its node."""
    if m.is_extended_id or m.is_error_frame:
        return "other", None
    cob = m.arbitration_id
    fc, node = cob & 0x780, cob & 0x7F
    if cob == 0x000:
        return "NMT", None
    if cob == 0x080:
        return "SYNC", None
    if cob == 0x100:
        return "TIME", None
    if fc == 0x080:
        return "EMCY", node
    if fc == 0x700:
        return ("boot-up" if len(m.data) == 1 and m.data[0] == 0 else "heartbeat"), node
    if cob in (0x7E4, 0x7E5):
        return "LSS", None
    if fc == 0x580:
        return "SDO tx", node
    if fc == 0x600:
        return "SDO rx", node
    for k, base in enumerate((0x180, 0x280, 0x380, 0x480)):
        if fc == base:
            return f"TPDO{k + 1}", node
        if fc == base + 0x80:
            return f"RPDO{k + 1}", node
    return "other", node


def parse_nodes(text):
    out = set()
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out.update(range(int(lo, 0), int(hi or lo, 0) + 1))
    return sorted(out)


def cmd_canopen(args):
    import cantools  # only this check needs it

    frames = read_log(args.log)
    try:
        db = cantools.database.load_file(args.dbc, strict=False)
    except Exception as e:  # cantools raises several parser error types
        raise SystemExit(f"check_guest: error: cannot load DBC {args.dbc}: {e}")
    by_id = {msg.frame_id: msg for msg in db.messages}
    nodes = parse_nodes(args.nodes)
    mru = int(args.mru, 0)

    kinds = collections.Counter()
    per_node = collections.defaultdict(collections.Counter)
    decoded = collections.Counter()
    decode_errors = []
    for m in frames:
        kind, node = classify(m)
        kinds[kind] += 1
        if node is not None:
            per_node[node][kind] += 1
        msg = by_id.get(m.arbitration_id)
        if msg is not None and not m.is_remote_frame:
            try:
                msg.decode(bytes(m.data), decode_choices=False)
                decoded[msg.name] += 1
            except Exception as e:  # cantools decode errors vary by version
                if len(decode_errors) < 10:
                    decode_errors.append(f"0x{m.arbitration_id:03X} {bytes(m.data).hex()}: {e}")

    pdo = sum(v for k, v in kinds.items() if "PDO" in k)
    problems = []
    if not frames:
        problems.append("the log is empty")
    for n in nodes + [mru]:
        c = per_node.get(n, {})
        if not c.get("boot-up"):
            problems.append(f"no boot-up frame from node {n:#x}")
        if not c.get("heartbeat"):
            problems.append(f"no heartbeat from node {n:#x}")
    if not kinds.get("SYNC"):
        problems.append("no SYNC frame")
    if not pdo:
        problems.append("no PDO frame")
    if not per_node.get(mru, {}).get("TPDO1"):
        problems.append(f"no TPDO1 from the motion reference unit {mru:#x}")
    if not sum(decoded.values()):
        problems.append(f"no frame decoded with {args.dbc}")
    problems += [f"DBC decode failed: {e}" for e in decode_errors]

    summary = {"log": args.log, "frames": len(frames),
               "span_s": round(frames[-1].timestamp - frames[0].timestamp, 3) if frames else 0.0,
               "by_type": dict(sorted(kinds.items())),
               "by_node": {f"{n:#04x}": dict(sorted(c.items())) for n, c in sorted(per_node.items())},
               "dbc_decoded": dict(sorted(decoded.items())),
               "dbc_decoded_total": sum(decoded.values()),
               "problems": problems}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(summary, f, indent=1)
    print(f"check_guest: {args.log}: {len(frames)} frames over {summary['span_s']} s")
    print("  by type: " + ", ".join(f"{k} {v}" for k, v in summary["by_type"].items()))
    for n, c in summary["by_node"].items():
        print(f"  node {n}: " + ", ".join(f"{k} {v}" for k, v in c.items()))
    print(f"  decoded with the DBC: {summary['dbc_decoded_total']} frames ("
          + ", ".join(f"{k} {v}" for k, v in summary["dbc_decoded"].items()) + ")")
    for p in problems:
        print("check_guest: FAIL:", p)
    return 1 if problems else 0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("frames", help="log equals the sent set")
    f.add_argument("log")
    f.add_argument("sent")
    c = sub.add_parser("canopen", help="CANopen traffic, decoded with the DBC")
    c.add_argument("log")
    c.add_argument("dbc")
    c.add_argument("--nodes", default="1-6", help="drive node-IDs that must boot and beat (default 1-6)")
    c.add_argument("--mru", default="0x30", help="motion reference unit node-ID (default 0x30)")
    c.add_argument("--json", help="write the counts as JSON here")
    p = sub.add_parser("pytest", help="the in-guest socketcan pytests passed, none skipped")
    p.add_argument("junit")
    args = ap.parse_args(argv)
    try:
        return {"frames": cmd_frames, "canopen": cmd_canopen, "pytest": cmd_pytest}[args.cmd](args)
    except (OSError, ValueError, KeyError) as e:
        print(f"check_guest: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
