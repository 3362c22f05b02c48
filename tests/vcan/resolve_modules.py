#!/usr/bin/env python3
"""Resolve kernel modules and their dependencies from an extracted modules tree.

Debian's linux-image package ships no modules.dep (depmod makes it at install
time) and this host has no kmod, so we read each module's own ``.modinfo``
ELF section (``depends=a,b``) and order the closure so every module comes
after the modules it depends on (the order ``insmod`` needs).

    resolve_modules.py MODDIR NAME...   -> one path per line, relative to MODDIR

Exits 1 with a clear message if a module (or one of its dependencies) is not
in the tree.
"""
import os
import struct
import sys


def modinfo(path):
    """Return the key=value pairs of a module's .modinfo section (ELF64 LE)."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise ValueError(f"{path}: not a 64-bit little-endian ELF module")
    e_shoff, = struct.unpack_from("<Q", data, 0x28)
    e_shentsize, e_shnum, e_shstrndx = struct.unpack_from("<HHH", data, 0x3A)

    def section(i):
        off = e_shoff + i * e_shentsize
        name, _type, _flags, _addr, offset, size = struct.unpack_from("<IIQQQQ", data, off)
        return name, offset, size

    _, str_off, str_size = section(e_shstrndx)
    strtab = data[str_off:str_off + str_size]
    for i in range(e_shnum):
        name, offset, size = section(i)
        end = strtab.index(b"\0", name)
        if strtab[name:end] == b".modinfo":
            info = {}
            for item in data[offset:offset + size].split(b"\0"):
                if b"=" in item:
                    k, v = item.decode("utf-8", "replace").split("=", 1)
                    info.setdefault(k, v)
            return info
    return {}


def index_tree(moddir):
    """Map module name (dashes and underscores equal) -> path relative to moddir."""
    idx = {}
    for dirpath, _dirs, files in os.walk(moddir):
        for fn in files:
            if fn.endswith(".ko"):
                key = fn[:-3].replace("-", "_")
                idx[key] = os.path.relpath(os.path.join(dirpath, fn), moddir)
    return idx


def resolve(moddir, names):
    idx = index_tree(moddir)
    order, state = [], {}

    def visit(name, chain):
        key = name.replace("-", "_")
        if state.get(key) == "done":
            return
        if state.get(key) == "busy":
            raise ValueError("dependency cycle: " + " -> ".join(chain + [name]))
        if key not in idx:
            via = f" (needed by {chain[-1]})" if chain else ""
            raise ValueError(f"module {name}{via} not found under {moddir}")
        state[key] = "busy"
        deps = modinfo(os.path.join(moddir, idx[key])).get("depends", "")
        for dep in filter(None, deps.split(",")):
            visit(dep, chain + [name])
        state[key] = "done"
        order.append(idx[key])

    for n in names:
        visit(n, [])
    return order


def main(argv):
    if len(argv) < 3:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    try:
        for p in resolve(argv[1], argv[2:]):
            print(p)
    except (OSError, ValueError) as e:
        print(f"resolve_modules: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
