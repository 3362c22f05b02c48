"""make bench's N-leg kernel run (hil_run_legs, stilldeck_emu/bench_legs.py): the
legs it ticks follow their targets without a fault; bad arguments are refused."""
import pytest

from emu_helpers import load_hil


@pytest.mark.timeout(300)
def test_one_and_two_leg_runs_track_without_faults():
    load_hil()
    from stilldeck_emu.bench_legs import legs_run
    for n in (1, 2):
        r = legs_run(n, 0.5)
        assert r["legs"] == n and len(r["faults"]) == n
        assert r["faults"] == [0] * n
        assert r["final_tracking_error_mm_max"] < 1.0
        assert r["kernel_wall_s"] > 0 and r["kernel_cpu_rtf"] > 0


def test_hil_run_legs_refuses_bad_arguments():
    load_hil()
    from stilldeck_emu import kernel
    from stilldeck_emu.scenarios import make_scenario
    from stilldeck_emu.sim import Simulation
    sim = Simulation(make_scenario("regular", seed=0), "pid", seed=0)
    hffi, hlib = sim.hil
    assert hlib.hil_run_legs(sim.params, sim.state, sim.drive_ptrs, 7, 4, 50.0) == -1     # legs 0..6
    assert hlib.hil_run_legs(sim.params, sim.state, sim.drive_ptrs, 1, 3, 50.0) == -1     # not a platform step
    assert hlib.hil_run_legs(sim.params, sim.state, sim.drive_ptrs, 1, 4, -1.0) == -1     # mass
    assert hlib.hil_run_legs(hffi.NULL, sim.state, sim.drive_ptrs, 1, 4, 50.0) == -1
    assert kernel.load() is sim.hil
