"""The object-dictionary generator: deterministic output equal to the committed
files, and clear errors (with the line) for a broken table."""
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
ODGEN = ROOT / "tools" / "odgen" / "odgen.py"
SRC = ROOT / "firmware" / "canopen" / "od" / "objects.od"
OUTS = ("firmware/canopen/gen/co_od_gen.h", "firmware/canopen/gen/co_od_gen.c",
        "docs/canopen/stilldeck.eds", "docs/canopen/stilldeck.dbc", "docs/canopen/objects.md")


def run(src, out):
    return subprocess.run([sys.executable, str(ODGEN), "--src", str(src), "--out", str(out)],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.timeout(60)
def test_generation_matches_committed_files(tmp_path):
    r = run(SRC, tmp_path)
    assert r.returncode == 0, r.stderr
    for rel in OUTS:
        assert (tmp_path / rel).read_bytes() == (ROOT / rel).read_bytes(), rel


@pytest.mark.timeout(60)
@pytest.mark.parametrize("bad, msg", [
    ("0x1000 VAR x \"X\"\n  0 - u99 ro - 0 - - ram \"bad type\"\n", "unknown type u99"),
    ("0x1000 VAR x \"X\"\n  0 - u8 ro - 0 - - ram\n", "entry needs 10 fields"),
    ("0x1000 VAR x \"X\"\n  0 - u8 ro - 0 - - ram \"a\"\n0x1000 VAR y \"Y\"\n  0 - u8 ro - 0 - - ram \"b\"\n",
     "duplicate index 0x1000"),
    ("0x1000 VAR x \"X\"\n  1 - u8 ro - 0 - - ram \"a\"\n", "a VAR has exactly sub-index 0"),
    ("0x1000 VAR x \"X\"\n  0 - u8 xx - 0 - - ram \"a\"\n", "unknown access xx"),
    ("0x1000 VAR x \"X\"\n  0 - u8 ro - zz - - ram \"a\"\n", "bad default 'zz'"),
    ("0x1008 VAR x \"X\"\n  0 - vs8 const - \"longer than eight\" - - ram \"a\"\n",
     "longer than vs8 (8 bytes)"),
])
def test_broken_table_is_refused_with_the_line(tmp_path, bad, msg):
    src = tmp_path / "bad.od"
    src.write_text(bad)
    r = run(src, tmp_path / "out")
    assert r.returncode == 1
    assert msg in r.stderr and "line" in r.stderr
    assert not (tmp_path / "out").exists()       # nothing half-written
