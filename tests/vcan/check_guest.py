"""Host-side checks of what the vcan guest left in build/vcan/out/.

Runs on the host after the guest has powered off (no 30x slowdown here):

    check_guest.py frames LOG SENT_JSON
        LOG must hold exactly the frames in SENT_JSON (guest_socketcan.py), in order.
    check_guest.py canopen LOG DBC [--nodes 1-6] [--mru 0x30] [--json OUT]
        Classifies every frame by CANopen function code and prints the counts;
        decodes every frame the DBC describes with cantools; fails unless the
        log shows boot-up, heartbeat, SYNC and PDO frames of the expected
        nodes and every DBC-described frame decodes.
    check_guest.py hil OUTDIR [--nodes 1-6] [--move-node 1] [--move-mm 2]
        The host tool's answers recorded in the guest (scan.json, sdo.json,
        nmt/state/batch/move/position .json): six drives found with their
        identity, the SDO read agrees with the scan, the CiA 402 state
        machine reached Operation Enabled, the CSP move got there.
    check_guest.py selftest OUTDIR DBC
        The checks above can fail: each runs on copies of OUTDIR's results
        spoiled in one way (a frame dropped or changed, a node's heartbeats
        or the SYNCs removed, a leg short of its target) and must reject it.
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


def _loader(outdir):
    """get(name) -> (exit status, parsed stdout) of a host-tool command the
    guest ran: NAME.json/NAME.rc (own process) or a record of batch.json."""
    import os

    try:
        with open(os.path.join(outdir, "batch.json")) as f:
            batch = {r["name"]: r for r in json.load(f)}
    except (OSError, ValueError, KeyError, TypeError):
        batch = {}

    def get(name):
        if name in batch:
            return batch[name].get("rc"), batch[name].get("out")
        try:
            with open(os.path.join(outdir, name + ".rc")) as f:
                rc = int(f.read().strip() or 1)
            with open(os.path.join(outdir, name + ".json")) as f:
                text = f.read()
            return rc, (json.loads(text) if text.strip() else None)
        except (OSError, ValueError):
            return None, None
    return get


def cmd_hil(args):
    nodes = parse_nodes(args.nodes)
    n, target_um = args.move_node, int(round(args.move_mm * 1000))
    problems, facts = [], []
    _get = _loader(args.outdir)

    rc, scan = _get("scan")
    found = {d.get("node"): d for d in (scan or {}).get("nodes", [])} if isinstance(scan, dict) else {}
    if rc != 0 or not found:
        problems.append(f"stilldeck scan failed (exit {rc})")
    missing = [x for x in nodes if x not in found]
    if found and missing:
        problems.append(f"stilldeck scan did not find node(s) {missing}")
    drives = [found[x] for x in nodes if x in found]
    if drives:
        products = {d.get("product") for d in drives}
        serials = [d.get("serial") for d in drives]
        if len(products) != 1:
            problems.append(f"the drives report different product codes {products}")
        if len(set(serials)) != len(serials):
            problems.append(f"the drives' serial numbers are not distinct: {serials}")
        facts.append(f"scan: {len(found)} nodes {sorted(found)}; drives product {products.pop()}")

    rc, sdo = _get("sdo")
    if rc != 0 or not isinstance(sdo, dict) or sdo.get("index") != 0x1018 or sdo.get("subindex") != 4:
        problems.append(f"stilldeck sdo read 1 0x1018:4 failed (exit {rc}: {sdo})")
    elif 1 in found:
        want = int(str(found[1].get("serial")), 0)
        if sdo.get("value") != want:
            problems.append(f"SDO 0x1018:4 of node 1 = {sdo.get('value'):#x}, scan said {want:#x}")
        else:
            facts.append(f"sdo read 1 0x1018:4 = {want:#010x} (as the scan)")

    rc, nmt = _get("nmt")
    if rc != 0:
        problems.append(f"stilldeck nmt start failed (exit {rc})")

    rc, st = _get("state")
    if rc != 0 or not isinstance(st, dict) or st.get("to") != "OPERATION ENABLED":
        problems.append(f"stilldeck state {n} enabled did not reach OPERATION ENABLED (exit {rc}: {st})")
    else:
        facts.append(f"state: node {n} {st.get('from')} -> {st.get('to')} (statusword {st.get('statusword'):#06x})")

    for x in nodes:
        rc, out = _get(f"hb{x}")
        if rc != 0:
            problems.append(f"stilldeck sdo write {x} 0x1017:0 100 failed (exit {rc}: {out})")
        if x != n:
            rc, out = _get(f"enable{x}")
            if rc != 0 or not isinstance(out, dict) or out.get("to") != "OPERATION ENABLED":
                problems.append(f"stilldeck state {x} enabled failed (exit {rc}: {out})")

    rc, mv = _get("move")
    if rc != 0 or not isinstance(mv, dict):
        problems.append(f"stilldeck move {n} failed (exit {rc}: {mv})")
    else:
        facts.append(f"move: node {n} {mv.get('start_um')} -> {mv.get('actual_um')} um at the end of "
                     f"the command (target {mv.get('target_um')})")
        if mv.get("target_um") != target_um:
            problems.append(f"move target {mv.get('target_um')} um, wanted {target_um}")
        # No demand on actual_um here: the command reads it back right after
        # its last frame, which the emulator (slower than the wall clock in
        # the guest) may not have latched yet; the settled position below is
        # what must be right.

    for step, what in (("brakes", "MRU frames before the move"), ("caughtup", "MRU frames after the move"),
                       ("sync", "the SYNC after the move"), ("settle", "MRU frames after the SYNC"),
                       ("heartbeats", f"node {n}'s heartbeats once 0x1017 was set")):
        rc, out = _get(step)
        if rc != 0:
            problems.append(f"the wait for {what} timed out ({out})")

    rc, pos = _get("position")
    if rc != 0 or not isinstance(pos, dict) or pos.get("index") != 0x6064:
        problems.append(f"stilldeck sdo read {n} 0x6064:0 failed (exit {rc}: {pos})")
    else:
        err = pos.get("value", 0) - target_um
        facts.append(f"position actual after the move: {pos.get('value')} um (error {err:+d} um)")
        tol = max(50, abs(target_um) // 10)
        if abs(err) > tol:
            problems.append(f"leg {n} settled at {pos.get('value')} um, target {target_um} um (tolerance {tol} um)")

    for f_ in facts:
        print("  " + f_)
    for p in problems:
        print("check_guest: FAIL:", p)
    print(f"check_guest: host tool over vcan0: " + ("all checks passed" if not problems
                                                      else f"{len(problems)} problem(s)"))
    return 1 if problems else 0


def cmd_selftest(args):
    import contextlib
    import io
    import os
    import re
    import shutil
    import tempfile

    src = args.outdir
    with open(os.path.join(src, "stage1.log")) as f:
        s1 = f.read().splitlines(True)
    with open(os.path.join(src, "stage2.log")) as f:
        s2 = f.read().splitlines(True)
    cases = []
    with tempfile.TemporaryDirectory() as tmp:
        def write(name, lines):
            path = os.path.join(tmp, name)
            with open(path, "w") as f:
                f.writelines(lines)
            return path

        sent = os.path.join(src, "stage1_sent.json")
        cases.append(("stage 1 log missing a frame", ["frames", write("a.log", s1[:-1]), sent]))
        cases.append(("stage 1 log with a changed byte",
                      ["frames", write("b.log", [re.sub(r"#DEADBEEF", "#DEADBEEE", x) for x in s1]), sent]))
        cases.append(("stage 1 log with an extra frame",
                      ["frames", write("c.log", s1 + s1[-1:]), sent]))
        dbc = args.dbc
        no_hb3 = [x for x in s2 if " 703#" not in x]
        cases.append(("node 3's heartbeats and boot-up removed",
                      ["canopen", write("d.log", no_hb3), dbc]))
        cases.append(("SYNC frames removed", ["canopen", write("e.log", [x for x in s2 if " 080#" not in x]), dbc]))
        cases.append(("the MRU's TPDO1 removed", ["canopen", write("f.log", [x for x in s2 if " 1B0#" not in x]), dbc]))
        cases.append(("a DBC frame with a wrong length",
                      ["canopen", write("g.log", s2 + [re.sub(r" 1B0#\S+", " 1B0#0102", next(x for x in s2 if " 1B0#" in x))]),
                       dbc]))
        spoilt = os.path.join(tmp, "hil")
        shutil.copytree(src, spoilt)
        with open(os.path.join(spoilt, "batch.json")) as f:
            batch = json.load(f)
        for r in batch:
            if r.get("name") == "position" and isinstance(r.get("out"), dict):
                r["out"]["value"] = r["out"]["value"] - 1000
        with open(os.path.join(spoilt, "batch.json"), "w") as f:
            json.dump(batch, f)
        cases.append(("leg 1 settled 1 mm short", ["hil", spoilt]))
        spoilt2 = os.path.join(tmp, "hil2")
        shutil.copytree(src, spoilt2)
        with open(os.path.join(spoilt2, "scan.json")) as f:
            scan = json.load(f)
        scan["nodes"] = [d for d in scan["nodes"] if d.get("node") != 5]
        with open(os.path.join(spoilt2, "scan.json"), "w") as f:
            json.dump(scan, f)
        cases.append(("scan without node 5", ["hil", spoilt2]))

        bad = []
        for what, argv in cases:
            with contextlib.redirect_stdout(io.StringIO()):
                rc = main(argv)
            if rc != 1:
                bad.append(f"{what}: exit {rc}, not 1")
    for b in bad:
        print("check_guest: selftest FAIL:", b)
    print(f"check_guest: selftest: {len(cases) - len(bad)}/{len(cases)} spoilt results rejected")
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
    silent = 0
    for n, c in summary["by_node"].items():
        if set(c) <= {"SDO rx"}:   # requests to node-IDs nobody answers (a scan probes them all)
            silent += 1
            continue
        print(f"  node {n}: " + ", ".join(f"{k} {v}" for k, v in c.items()))
    if silent:
        print(f"  SDO requests to {silent} other node-IDs that sent nothing (scan probes)")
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
    h = sub.add_parser("hil", help="the host tool's answers over vcan0")
    h.add_argument("outdir")
    h.add_argument("--nodes", default="1-6")
    h.add_argument("--move-node", type=int, default=1)
    h.add_argument("--move-mm", type=float, default=2.0)
    t = sub.add_parser("selftest", help="the checks reject spoilt copies of the results")
    t.add_argument("outdir")
    t.add_argument("dbc")
    p = sub.add_parser("pytest", help="the in-guest socketcan pytests passed, none skipped")
    p.add_argument("junit")
    args = ap.parse_args(argv)
    try:
        return {"frames": cmd_frames, "canopen": cmd_canopen, "pytest": cmd_pytest, "hil": cmd_hil, "selftest": cmd_selftest}[args.cmd](args)
    except (OSError, ValueError, KeyError) as e:
        print(f"check_guest: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
