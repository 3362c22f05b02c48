"""Shared pytest fixtures: repository paths."""
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def repo_root():
    return ROOT


def pytest_sessionstart(session):
    """Under `make test` (STILLDECK_REQUIRE_LIBS=1) the firmware and kernel
    libraries have just been built: if they do not load, fail the run here
    instead of letting the tests that need them skip quietly."""
    import os
    if os.environ.get("STILLDECK_REQUIRE_LIBS") != "1":
        return
    from stilldeck_emu import fw, kernel
    _, lib = fw.load()
    kernel.load()
    if not hasattr(lib, "sd_node_init"):
        raise pytest.UsageError("libstilldeck_fw.so has no CANopen node API (sd_node_init)")
