#!/usr/bin/env python3
"""Instructions per call of the core functions, counted by callgrind.

    bench_core.py HARNESS [--calls N]

Runs HARNESS (tools/bench/bench_core.c built -O2 for the host) once per
function under `valgrind --tool=callgrind --collect-atstart=no
--toggle-collect=bench_<name>`, reads the collected Ir total, subtracts the
same loop around nothing (bench_empty), divides by the number of calls and
prints one JSON line per function. Deterministic: fixed inputs, no timing."""
import argparse
import json
import os
import re
import subprocess
import sys
import tempfile

FUNCS = ("foc_tick", "speed_step", "pid_step", "bppid_step", "drive_tick_mean", "drive_tick_worst")


def collected_ir(harness: str, name: str, calls: int) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        outf = os.path.join(tmp, "cg.out")
        sym = "bench_empty" if name == "empty" else ("bench_drive_tick" if name.startswith("drive_tick") else f"bench_{name}")
        cmd = ["valgrind", "--tool=callgrind", "--collect-atstart=no", f"--toggle-collect={sym}",
               f"--callgrind-out-file={outf}", harness, name, str(calls)]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if r.returncode != 0:
            sys.exit(f"bench_core: {' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
        text = open(outf).read()
    m = re.search(r"^(?:summary|totals):\s+(\d+)", text, re.M)
    if not m:
        sys.exit(f"bench_core: no totals in callgrind output for {name}")
    return int(m.group(1))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("harness")
    ap.add_argument("--calls", type=int, default=20000)
    a = ap.parse_args()
    base = collected_ir(a.harness, "empty", a.calls) / a.calls
    for name in FUNCS:
        ir = collected_ir(a.harness, name, a.calls)
        per = ir / a.calls - base
        print(json.dumps({"bench": "core", "function": name, "instructions_per_call": round(per, 1),
                          "calls": a.calls, "loop_overhead_subtracted": round(base, 1),
                          "counter": "valgrind --tool=callgrind Ir", "build": "host gcc -O2"}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
