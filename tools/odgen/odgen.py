#!/usr/bin/env python3
"""Object-dictionary generator for the StillDeck drive.

Reads the one source of truth, firmware/canopen/od/objects.od, and writes
  <out>/firmware/canopen/gen/co_od_gen.h, co_od_gen.c   C tables
  <out>/docs/canopen/stilldeck.eds                        CiA 306 EDS
  <out>/docs/canopen/stilldeck.dbc                        DBC (PDOs, EMCY, HB, SYNC, NMT, MRU)
  <out>/docs/canopen/objects.md                           object table

Usage: odgen.py [--src objects.od] [--out DIR] [--nodes 1-6]
Only the standard library is used; output is deterministic (no dates).
"""
import argparse
import os
import re
import shlex
import sys

TYPES = {  # name: (EDS DataType, size bytes, signed, C type)
    "i8": (0x0002, 1, True, "int8_t"),
    "i16": (0x0003, 2, True, "int16_t"),
    "i32": (0x0004, 4, True, "int32_t"),
    "u8": (0x0005, 1, False, "uint8_t"),
    "u16": (0x0006, 2, False, "uint16_t"),
    "u32": (0x0007, 4, False, "uint32_t"),
}
ACCESS = ("const", "ro", "wo", "rw", "rww", "rwr")
OBJTYPES = {"VAR": 0x7, "ARRAY": 0x8, "RECORD": 0x9}


class OdError(Exception):
    pass


class Entry:
    def __init__(self, obj, sub, name, typ, access, pdo, default, lo, hi, store, desc, line):
        self.obj, self.sub, self.name, self.typ = obj, sub, name, typ
        self.access, self.pdo, self.default, self.lo, self.hi = access, pdo, default, lo, hi
        self.store, self.desc, self.line = store, desc, line

    @property
    def cname(self):
        if self.obj.kind == "VAR":
            return self.obj.cname
        return f"{self.obj.cname}_{self.name}"

    @property
    def is_str(self):
        return self.typ.startswith("vs")

    @property
    def size(self):
        if self.is_str:
            return int(self.typ[2:])
        if self.typ == "dom":
            return 0
        return TYPES[self.typ][1]

    @property
    def eds_type(self):
        if self.is_str:
            return 0x0009
        if self.typ == "dom":
            return 0x000F
        return TYPES[self.typ][0]


class Obj:
    def __init__(self, index, kind, cname, title, line):
        self.index, self.kind, self.cname, self.title, self.line = index, kind, cname, title, line
        self.entries = []


def parse_int(tok, what, line):
    try:
        return int(tok, 0)
    except ValueError:
        raise OdError(f"line {line}: bad {what} {tok!r}")


def parse(path):
    objs = []
    with open(path, encoding="utf-8") as f:
        for n, raw in enumerate(f, 1):
            if not raw.strip() or raw.lstrip().startswith("#"):
                continue
            toks = shlex.split(raw, posix=True)
            if not raw[0].isspace():
                if len(toks) != 4 or toks[1] not in OBJTYPES:
                    raise OdError(f"line {n}: object line needs: index VAR|ARRAY|RECORD cname \"title\"")
                objs.append(Obj(parse_int(toks[0], "index", n), toks[1], toks[2], toks[3], n))
                continue
            if not objs:
                raise OdError(f"line {n}: entry before the first object")
            if len(toks) != 10:
                raise OdError(f"line {n}: entry needs 10 fields, got {len(toks)}")
            sub, name, typ, acc, pdo, dflt, lo, hi, store, desc = toks
            if typ not in TYPES and typ != "dom" and not re.fullmatch(r"vs\d+", typ):
                raise OdError(f"line {n}: unknown type {typ}")
            if acc not in ACCESS:
                raise OdError(f"line {n}: unknown access {acc}")
            if pdo not in ("t", "r", "-"):
                raise OdError(f"line {n}: pdo must be t, r or -")
            if not (store in ("ram", "ram!", "dom") or store.startswith("cfg:")):
                raise OdError(f"line {n}: unknown store {store}")
            o = objs[-1]
            e = Entry(o, parse_int(sub, "sub-index", n), name, typ, acc, pdo,
                      None if dflt == "-" else dflt,
                      None if lo == "-" else parse_int(lo, "min", n),
                      None if hi == "-" else parse_int(hi, "max", n), store, desc, n)
            if e.is_str and e.default is not None and len(e.default.encode("utf-8")) > e.size:
                raise OdError(f"line {n}: default {e.default!r} is {len(e.default.encode('utf-8'))} bytes, "
                              f"longer than {typ} ({e.size} bytes)")
            if (typ == "dom") != (store == "dom"):
                raise OdError(f"line {n}: domains and only domains use store dom")
            o.entries.append(e)
    seen = set()
    for o in objs:
        if o.index in seen:
            raise OdError(f"line {o.line}: duplicate index 0x{o.index:04X}")
        seen.add(o.index)
        if not o.entries:
            raise OdError(f"line {o.line}: object without entries")
        if o.kind == "VAR" and (len(o.entries) != 1 or o.entries[0].sub != 0):
            raise OdError(f"line {o.line}: a VAR has exactly sub-index 0")
        subs = [e.sub for e in o.entries]
        if len(set(subs)) != len(subs):
            raise OdError(f"line {o.line}: duplicate sub-index")
    objs.sort(key=lambda o: o.index)
    for o in objs:
        o.entries.sort(key=lambda e: e.sub)
    return objs


def default_value(e, node_id):
    """Numeric default for node_id (None when the default is not numeric)."""
    d = e.default
    if d is None or e.is_str:
        return None
    if d.startswith("$NODEID+"):
        return (parse_int(d[8:], "default", e.line) + node_id) & 0xFFFFFFFF
    return parse_int(d, "default", e.line)


def c_literal(v):
    """Table values are uint32_t bit patterns, interpreted by the entry's type."""
    return "0x%08Xu" % (v & 0xFFFFFFFF)


def gen_c(objs):
    hdr = ["/* GENERATED by tools/odgen/odgen.py from firmware/canopen/od/objects.od: do not edit. */",
           "#ifndef CO_OD_GEN_H", "#define CO_OD_GEN_H", "", "#include <stdint.h>", "",
           "/* Storage of every 'ram' entry (the node keeps one of these). */",
           "typedef struct co_od_ram {"]
    fields = []
    for o in objs:
        for e in o.entries:
            if e.store.startswith("ram"):
                fields.append(e)
    # Largest alignment first keeps the struct compact.
    for e in sorted(fields, key=lambda e: (0 if e.is_str else -e.size)):
        if e.is_str:
            hdr.append(f"    char {e.cname}[{e.size + 1}];   /* 0x{e.obj.index:04X}:{e.sub} */")
        else:
            hdr.append(f"    {TYPES[e.typ][3]} {e.cname};   /* 0x{e.obj.index:04X}:{e.sub} */")
    nent = sum(len(o.entries) for o in objs)
    hdr += ["} co_od_ram_t;", "", f"#define CO_OD_ENTRY_COUNT {nent}u", f"#define CO_OD_OBJECT_COUNT {len(objs)}u",
            "", "#endif", ""]
    src = ["/* GENERATED by tools/odgen/odgen.py from firmware/canopen/od/objects.od: do not edit. */",
           "#include <stddef.h>", '#include "od.h"', '#include "drive_api.h"', "",
           "/* Compile-time size checks of the drive-config fields the table points into. */"]
    for o in objs:
        for e in o.entries:
            if e.store.startswith("cfg:"):
                fld = e.store[4:]
                src.append(f"typedef char co_chk_{e.cname}[(sizeof(((sd_drive_config_t *)0)->{fld}) == {e.size}) ? 1 : -1];")
    src += ["", "static const co_od_entry_t co_od_table[CO_OD_ENTRY_COUNT] = {"]
    for o in objs:
        for e in o.entries:
            typ = ("CO_T_VSTR" if e.is_str else "CO_T_DOMAIN" if e.typ == "dom" else "CO_T_" + e.typ.upper())
            acc = {"const": "CO_A_R", "ro": "CO_A_R", "wo": "CO_A_W", "rw": "CO_A_RW",
                   "rww": "CO_A_RW", "rwr": "CO_A_RW"}[e.access]
            if e.pdo == "t":
                acc += " | CO_A_TPDO"
            elif e.pdo == "r":
                acc += " | CO_A_RPDO"
            flags = []
            if e.default and e.default.startswith("$NODEID+"):
                flags.append("CO_F_NODEID")
            if e.store == "ram!":
                flags.append("CO_F_HOOK")
            if e.lo is not None or e.hi is not None:
                flags.append("CO_F_RANGE")
            if o.index >= 0x2000:
                flags.append("CO_F_APP")
            flags = " | ".join(flags) or "0"
            if e.store.startswith("ram"):
                store, off = "CO_S_RAM", f"offsetof(co_od_ram_t, {e.cname})"
            elif e.store.startswith("cfg:"):
                store, off = "CO_S_CFG", f"offsetof(sd_drive_config_t, {e.store[4:]})"
                flags = "CO_F_HOOK" if flags == "0" else flags + " | CO_F_HOOK"
            else:
                store, off = "CO_S_DOMAIN", "0"
            if e.is_str or e.typ == "dom":
                dv, lo, hi = "0", "0", "0"
                ds = '"%s"' % e.default.replace('"', '\\"') if e.default else "0"
            else:
                d = default_value(e, 0)
                dv = c_literal(d) if d is not None else "0"
                signed = TYPES[e.typ][2]
                bits = 8 * e.size
                lo_v = e.lo if e.lo is not None else (-(1 << (bits - 1)) if signed else 0)
                hi_v = e.hi if e.hi is not None else (((1 << (bits - 1)) - 1) if signed else (1 << bits) - 1)
                lo, hi, ds = c_literal(lo_v), c_literal(hi_v), "0"
            src.append(f"    {{0x{o.index:04X}u, {e.sub}u, {typ}, {acc}, {store}, {flags}, {e.size}u, {off}, "
                       f"{dv}, {lo}, {hi}, {ds}}},")
    src += ["};", "",
            "const co_od_entry_t *co_od_gen_table(uint16_t *count)", "{",
            "    *count = (uint16_t)CO_OD_ENTRY_COUNT;", "    return co_od_table;", "}", ""]
    return "\n".join(hdr), "\n".join(src)


def eds_default(e):
    if e.default is None:
        return None
    if e.is_str:
        return e.default
    if e.default.startswith("$NODEID+"):
        return "$NODEID+0x%X" % parse_int(e.default[8:], "default", e.line)
    v = parse_int(e.default, "default", e.line)
    if TYPES[e.typ][2]:
        return str(v)
    return "0x%X" % v


def gen_eds(objs):
    out = ["[FileInfo]", "FileName=stilldeck.eds", "FileVersion=1", "FileRevision=0", "EDSVersion=4.0",
           "Description=StillDeck leg drive (CiA 402 servo drive), generated from firmware/canopen/od/objects.od",
           "CreatedBy=tools/odgen/odgen.py", "", "[DeviceInfo]", "VendorName=StillDeck", "VendorNumber=0x0",
           "ProductName=StillDeck leg drive", "ProductNumber=0x53440402", "RevisionNumber=0x10000",
           "OrderCode=SD-LEG", "BaudRate_10=0", "BaudRate_20=0", "BaudRate_50=0", "BaudRate_125=0",
           "BaudRate_250=0", "BaudRate_500=1", "BaudRate_800=0", "BaudRate_1000=1", "SimpleBootUpMaster=0",
           "SimpleBootUpSlave=1", "Granularity=8", "DynamicChannelsSupported=0", "GroupMessaging=0",
           "NrOfRXPDO=4", "NrOfTXPDO=4", "LSS_Supported=0", "", "[DummyUsage]"]
    out += [f"Dummy000{i}=0" for i in range(1, 8)]
    out.append("")
    mand = [o for o in objs if o.index in (0x1000, 0x1001, 0x1018)]
    opt = [o for o in objs if o not in mand and (0x1000 <= o.index < 0x2000 or o.index >= 0x6000)]
    man = [o for o in objs if 0x2000 <= o.index < 0x6000]
    for title, group in (("MandatoryObjects", mand), ("OptionalObjects", opt), ("ManufacturerObjects", man)):
        out.append(f"[{title}]")
        out.append(f"SupportedObjects={len(group)}")
        out += [f"{i}=0x{o.index:04X}" for i, o in enumerate(group, 1)]
        out.append("")

    def entry_lines(e, name):
        # Description is not CiA 306 but python-canopen reads it (var.description).
        lines = [f"ParameterName={name}", "ObjectType=0x7", f"DataType=0x{e.eds_type:04X}",
                 f"AccessType={e.access}", f"Description={e.desc}"]
        d = eds_default(e)
        if d is not None:
            lines.append(f"DefaultValue={d}")
        if e.lo is not None:
            lines.append(f"LowLimit={e.lo}" if TYPES[e.typ][2] else f"LowLimit=0x{e.lo:X}")
        if e.hi is not None:
            lines.append(f"HighLimit={e.hi}" if TYPES[e.typ][2] else f"HighLimit=0x{e.hi:X}")
        lines.append(f"PDOMapping={1 if e.pdo != '-' else 0}")
        return lines

    for o in objs:
        out.append(f"[{o.index:04X}]")
        if o.kind == "VAR":
            out += entry_lines(o.entries[0], o.title)
        else:
            out += [f"ParameterName={o.title}", f"ObjectType=0x{OBJTYPES[o.kind]:X}",
                    f"SubNumber={len(o.entries)}"]
        out.append("")
        if o.kind != "VAR":
            for e in o.entries:
                out.append(f"[{o.index:04X}sub{e.sub:X}]")
                out += entry_lines(e, e.name)   # short names: "Position PID gains.kp_q16"
                out.append("")
    return "\r\n".join(out)


# CiA 402 state values of the heartbeat byte.
HB_STATES = {0: "Boot-up", 4: "Stopped", 5: "Operational", 127: "Pre-operational"}


def find_entry(objs, index, sub):
    for o in objs:
        if o.index == index:
            for e in o.entries:
                if e.sub == sub:
                    return e
    return None


def pdo_signals(objs, map_index):
    """(name, start_bit, length, signed) for the default mapping of a PDO."""
    o = next(o for o in objs if o.index == map_index)
    count = default_value(o.entries[0], 0)
    sigs, bit = [], 0
    for e in o.entries[1:count + 1]:
        m = default_value(e, 0)
        idx, sub, length = m >> 16, (m >> 8) & 0xFF, m & 0xFF
        tgt = find_entry(objs, idx, sub)
        if tgt is None:
            raise OdError(f"mapping 0x{map_index:04X} points to missing 0x{idx:04X}:{sub}")
        name = tgt.obj.cname if tgt.obj.kind == "VAR" else tgt.cname
        sigs.append((name, bit, length, TYPES[tgt.typ][2], tgt.desc))
        bit += length
    return sigs, bit // 8


def gen_dbc(objs, nodes):
    msgs = []  # (id, name, dlc, sender, [(sig, start, len, signed, scale, unit, comment)], comment)
    msgs.append((0x000, "NMT", 2, "Master", [("nmt_command", 0, 8, False, 1, "", "1 start, 2 stop, 128 pre-op, 129 reset node, 130 reset comm"),
                                             ("nmt_node_id", 8, 8, False, 1, "", "0 = all nodes")], "NMT module control"))
    msgs.append((0x080, "SYNC", 0, "Master", [], "SYNC (no counter)"))
    units = {"position_actual": "um", "target_position": "um", "velocity_offset": "um/s",
             "velocity_actual": "um/s", "torque_actual": "permille", "target_velocity": "um/s",
             "following_error": "um", "position_demand": "um"}
    pdos = [("TPDO1", 0x180, 0x1A00, True), ("TPDO2", 0x280, 0x1A01, True),
            ("TPDO3", 0x380, 0x1A02, True), ("TPDO4", 0x480, 0x1A03, True),
            ("RPDO1", 0x200, 0x1600, False), ("RPDO2", 0x300, 0x1601, False),
            ("RPDO3", 0x400, 0x1602, False), ("RPDO4", 0x500, 0x1603, False)]
    comm = {o.index: o for o in objs}
    for n in nodes:
        for name, base, mapi, tx in pdos:
            sigs, dlc = pdo_signals(objs, mapi)
            s = [(f"{sname}_{n}", start, length, signed, 1, units.get(sname, ""), desc)
                 for sname, start, length, signed, desc in sigs]
            cob = default_value(comm[mapi - 0x200].entries[1], n)
            state = "disabled by default (COB-ID bit 31)" if cob & 0x80000000 else "enabled by default"
            msgs.append((base + n, f"{name}_node{n}", dlc, f"Drive{n}" if tx else "Master", s,
                         f"{name} of drive {n}, default mapping, {state}"))
        msgs.append((0x80 + n, f"EMCY_node{n}", 8, f"Drive{n}", [
            (f"emcy_code_{n}", 0, 16, False, 1, "", "CiA 301/402 error code, 0 = error reset"),
            (f"emcy_error_register_{n}", 16, 8, False, 1, "", "0x1001"),
            (f"emcy_fault_bits_{n}", 24, 32, False, 1, "", "latched drive fault bits (sd_fault_t)"),
            (f"emcy_source_{n}", 56, 8, False, 1, "", "0 drive, 1 heartbeat, 2 SYNC, 3 PDO length, 4 CAN overrun, 5 NMT, "
             "6 EMCY of another drive, 7 bus-off, 8 PDO value, 9 SYNC length, 10 error passive, 11 reset")],
            f"Emergency of drive {n}"))
        msgs.append((0x700 + n, f"HEARTBEAT_node{n}", 1, f"Drive{n}", [
            (f"nmt_state_{n}", 0, 7, False, 1, "", "NMT state")], f"Heartbeat / boot-up of drive {n}"))
    msgs.append((0x1B0, "MRU_TPDO1", 8, "MRU", [
        ("mru_heave", 0, 16, True, 10, "um", "Deck heave, up positive"),
        ("mru_roll", 16, 16, True, 10, "urad", "Deck roll"),
        ("mru_pitch", 32, 16, True, 10, "urad", "Deck pitch"),
        ("mru_counter", 48, 8, False, 1, "", "Increments per frame"),
        ("mru_status", 56, 8, False, 1, "", "bit0 = valid")], "Motion reference unit (node 0x30), 200 Hz"))
    msgs.append((0x730, "MRU_HEARTBEAT", 1, "MRU", [("mru_nmt_state", 0, 7, False, 1, "", "NMT state")],
                 "Heartbeat of the motion reference unit"))
    msgs.append((0x700, "MASTER_HEARTBEAT", 1, "Master", [("master_nmt_state", 0, 7, False, 1, "", "NMT state")],
                 "Heartbeat of the CANopen master (node-ID 0x7F uses 0x77F; set 0x1016 accordingly)"))
    nodes_list = sorted({m[3] for m in msgs})
    out = ['VERSION "stilldeck (generated by tools/odgen/odgen.py)"', "", "NS_ :", "", "BS_:", "",
           "BU_: " + " ".join(nodes_list), ""]
    for mid, name, dlc, sender, sigs, _ in msgs:
        out.append(f"BO_ {mid} {name}: {dlc} {sender}")
        for sname, start, length, signed, scale, unit, _c in sigs:
            if signed:
                lo, hi = -(1 << (length - 1)) * scale, ((1 << (length - 1)) - 1) * scale
            else:
                lo, hi = 0, ((1 << length) - 1) * scale
            out.append(f' SG_ {sname} : {start}|{length}@1{"-" if signed else "+"} ({scale},0) [{lo}|{hi}] "{unit}" Vector__XXX')
        out.append("")
    for mid, name, dlc, sender, sigs, comment in msgs:
        out.append(f'CM_ BO_ {mid} "{comment}";')
        for sname, *_rest, c in sigs:
            out.append(f'CM_ SG_ {mid} {sname} "{c}";')
    for mid, name, dlc, sender, sigs, _ in msgs:
        for sname, *_ in sigs:
            if sname.startswith(("nmt_state", "mru_nmt_state", "master_nmt_state")):
                vals = " ".join(f'{k} "{v}"' for k, v in sorted(HB_STATES.items()))
                out.append(f"VAL_ {mid} {sname} {vals} ;")
    out.append("")
    return "\n".join(out)


def gen_md(objs):
    out = ["# StillDeck object dictionary", "",
           "Generated by `tools/odgen/odgen.py` from `firmware/canopen/od/objects.od`; do not edit.",
           "Access: const/ro/wo/rw; PDO: T = TPDO-mappable, R = RPDO-mappable. "
           "Storage `cfg:x` = field x of `sd_drive_config_t` (written through `sd_drive_configure`, only while disabled).",
           "", "| Index | Sub | Name | Type | Access | PDO | Default | Range | Storage | Description |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for o in objs:
        for e in o.entries:
            d = e.default if e.default is not None else ""
            if e.is_str:
                d = f'"{d}"'
            rng = "" if e.lo is None and e.hi is None else f"{'' if e.lo is None else e.lo}..{'' if e.hi is None else e.hi}"
            name = o.title if o.kind == "VAR" else f"{o.title}: {e.name}"
            desc = e.desc.replace("|", "\\|")
            out.append(f"| 0x{o.index:04X} | {e.sub} | {name} | {e.typ} | {e.access} | "
                       f"{ {'t': 'T', 'r': 'R', '-': ''}[e.pdo]} | {d} | {rng} | {e.store} | {desc} |")
    out.append("")
    return "\n".join(out)


def main(argv=None):
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.abspath(os.path.join(here, "..", ".."))
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--src", default=os.path.join(root, "firmware/canopen/od/objects.od"))
    ap.add_argument("--out", default=root, help="root directory the outputs are written under")
    ap.add_argument("--nodes", default="1-6", help="node-ID range described in the DBC")
    a = ap.parse_args(argv)
    try:
        objs = parse(a.src)
        lo, _, hi = a.nodes.partition("-")
        nodes = range(int(lo), int(hi or lo) + 1)
        h, c = gen_c(objs)
        files = {
            "firmware/canopen/gen/co_od_gen.h": h,
            "firmware/canopen/gen/co_od_gen.c": c,
            "docs/canopen/stilldeck.eds": gen_eds(objs),
            "docs/canopen/stilldeck.dbc": gen_dbc(objs, nodes),
            "docs/canopen/objects.md": gen_md(objs),
        }
    except (OdError, ValueError) as exc:
        print(f"odgen: {a.src}: {exc}", file=sys.stderr)
        return 1
    for rel, text in files.items():
        p = os.path.join(a.out, rel)
        os.makedirs(os.path.dirname(p), exist_ok=True)
        with open(p, "w", encoding="utf-8", newline="") as f:
            f.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
