"""Helpers for the core float-reference comparisons (tests/py/test_core_*.py)."""
import numpy as np

from stilldeck_emu import fw

Q16 = 65536.0


def lib():
    return fw.load()


def module(name: str):
    """Caller-owned memory for sd_host_<name>_* (8-byte aligned)."""
    ffi, lb = fw.load()
    size = getattr(lb, f"sd_host_{name}_size")()
    return ffi.new("uint64_t[]", (size + 7) // 8)


def arr(ffi, ctype, values):
    a = np.ascontiguousarray(values, dtype={"int32_t": np.int32, "uint16_t": np.uint16,
                                            "uint32_t": np.uint32}[ctype])
    return a, ffi.cast(f"{ctype} *", ffi.from_buffer(a))


def out(ffi, ctype, n):
    a = np.zeros(n, dtype={"int32_t": np.int32, "uint16_t": np.uint16}[ctype])
    return a, ffi.cast(f"{ctype} *", ffi.from_buffer(a))
