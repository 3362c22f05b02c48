"""Closed loop: six firmware drives, plant, platform, compensation (emulator)."""
import math

import numpy as np
import pytest

from emu_helpers import Hold, LocalDeck, require_libs

pytestmark = pytest.mark.timeout(120)


@pytest.fixture(scope="module")
def libs():
    require_libs()


class _Sensor:
    rate_hz = 200.0

    def measure(self, t, true):
        return true


class _Estimator:
    """Last sample plus linear extrapolation (enough for a smooth sine)."""

    def __init__(self):
        self.hist = []

    def update(self, t, h, r, p):
        self.hist = (self.hist + [(t, h, r, p)])[-2:]

    def predict(self, t_ahead):
        if len(self.hist) < 2:
            t, *x = self.hist[-1]
            return (*x, 0.0, 0.0, 0.0)
        (t0, *a), (t1, *b) = self.hist
        v = [(bb - aa) / (t1 - t0) for aa, bb in zip(a, b)]
        return tuple(bb + vv * t_ahead for bb, vv in zip(b, v)) + tuple(v)


def _ideal():
    """The ideal plant, pinned where a test is about something else (no brakes, no homing pre-roll)."""
    from stilldeck_emu.plant import PlantConfig
    from stilldeck_emu.sim import SimConfig
    return SimConfig(plant=PlantConfig.preset("ideal"))


class LocalSine(LocalDeck):
    """The local deck motion (emu_helpers.LocalDeck) with an ideal sensor and a linear estimator."""

    def make_sensor(self, seed=0):
        return _Sensor()

    def make_estimator(self, kind="online", **kw):
        return _Estimator()


def test_compensation_cuts_the_deviation(libs):
    from stilldeck_emu.sim import Simulation
    res = Simulation(LocalSine(), "pid", seed=0).run(4.0, progress=False)      # the default (non-ideal) plant
    m = res.metrics()
    assert res.regime == "nonideal" and res.preroll["homing_s"] > 0 and not res.preroll.get("homing_error")
    assert res.faults == [0] * 6
    for key in ("heave_mm", "roll_deg", "pitch_deg"):
        assert m["rmse"][key] < m["uncompensated_rmse"][key] / 20, (key, m)
    assert m["uncompensated_rmse"]["heave_mm"] == pytest.approx(30 / math.sqrt(2), rel=0.1)
    # legs really moved: stroke spans several mm
    assert np.ptp(res.legs_mm[res.window()], axis=0).min() > 10


def test_reproducible_for_a_seed(libs):
    from stilldeck_emu.scenarios import make_scenario
    from stilldeck_emu.sim import Simulation

    def once(seed):
        r = Simulation(make_scenario("irregular-noise", seed=seed), "bppid", seed=seed,
                       config=_ideal()).run(1.5, progress=False)
        return r.to_json(), r.top

    a, ta = once(3)
    b, tb = once(3)
    c, tc = once(4)
    assert np.array_equal(ta, tb)
    for k in ("rmse", "max_abs", "uncompensated_rmse"):
        assert a[k] == b[k]
    assert not np.array_equal(ta, tc)


def test_extension_points(libs):
    from stilldeck_emu.sim import Simulation, default_drive_factory

    made, chunks = [], []

    sim_holder = {}

    def factory(leg, cfg):
        made.append((leg, cfg.posctrl))
        return default_drive_factory(sim_holder["sim"])(leg, cfg)

    # the factory needs the sim for allocation bookkeeping; build it lazily
    class _Sim(Simulation):
        def __init__(self, *a, **k):
            sim_holder["sim"] = self
            super().__init__(*a, **k)

    sim = _Sim(LocalSine(), "bppid", drive_factory=factory, setpoint_source=Hold(),
               on_chunk=lambda s, t: chunks.append(t), config=_ideal())      # legs at mid-stroke from power-up
    res = sim.run(1.0, progress=False)
    assert [m[0] for m in made] == [1, 2, 3, 4, 5, 6]
    assert len(chunks) == 200 and chunks[-1] == pytest.approx(1.0)
    m = res.metrics()
    assert m["rmse"]["heave_mm"] == pytest.approx(m["uncompensated_rmse"]["heave_mm"], rel=0.05)


def test_unpowered_platform_settles_on_the_end_stops(libs):
    """Drives never enabled: no torque, the top sinks under gravity (slowed by the
    reflected motor inertia) and comes to rest on the 326 mm end stops."""
    from stilldeck_emu.sim import Simulation

    class Off:
        def start(self, sim):
            pass

        def step(self, sim, t):
            pass

    class Still(LocalSine):
        def deck_motion(self, t):
            d = super().deck_motion(t)
            for k in vars(d):
                setattr(d, k, getattr(d, k) * 0.0)
            return d

    res = Simulation(Still(), "pid", setpoint_source=Off(), config=_ideal()).run(10.0, progress=False)   # no brakes
    # terminal sinking speed near neutral: shaft torque k f balances B omega -> l_dot = k^2 f / B
    from stilldeck_emu import stewart
    dyn = stewart.PlatformDynamics()
    _, _, jac, _, _ = dyn.legs(stewart.BaseState())
    f0 = np.linalg.solve(jac.T, [0, 0, dyn.p.mass_total * 9.81, 0, 0, 0])[0]
    i = np.searchsorted(res.t, [0.5, 1.0])
    v = np.diff(res.legs_mm[i, 0])[0] / 0.5 / 1e3
    assert -v == pytest.approx(dyn.k ** 2 * f0 / 0.0076, rel=0.05)
    legs = res.legs_mm[-1]
    assert np.all(legs < 326.0) and np.all(legs > 325.8), legs        # on the stops, small penetration
    assert np.ptp(res.legs_mm[-200:], axis=0).max() < 0.01            # at rest
    assert res.top[-1, 0] < -60.0                                      # the top sank
