"""Wave-to-motion transfer functions of the Table 2 vessel (stilldeck_emu.ship)."""
import math

import numpy as np
import pytest

from stilldeck_emu import sea, ship

BETA = math.radians(30.0)


def test_vessel_parameters_match_table2():
    v = ship.Vessel()
    assert (v.length_m, v.breadth_m, v.draught_m) == (82.8, 19.2, 6.0)
    # Cb = 0.65 reproduces Table 2's 6360 t.
    assert v.displacement_t == pytest.approx(6360.0, rel=0.002)


def test_long_waves_heave_follows_wave_and_pitch_follows_slope():
    w = np.array([0.02, 0.05, 0.1])
    for beta in (BETA, math.radians(150.0), math.pi):
        heave, pitch = ship.heave_pitch_rao(w, beta)
        assert np.allclose(np.abs(heave), 1.0, atol=0.01)
        assert np.all(np.abs(np.angle(heave)) < 0.02)
        slope = w**2 / sea.GRAVITY * abs(math.cos(beta))
        assert np.allclose(np.abs(pitch) / slope, 1.0, atol=0.01)


def test_short_waves_give_no_motion():
    w = np.array([3.0, 4.0, 6.0])
    heave, roll, pitch = ship.rao(w, BETA)
    assert np.all(np.abs(heave) < 0.01)
    assert np.all(np.abs(pitch) < math.radians(0.05))
    assert np.all(np.abs(roll) < math.radians(0.2))
    # and the response decreases towards them
    wide = np.linspace(0.2, 6.0, 400)
    h = np.abs(ship.heave_pitch_rao(wide, BETA)[0])
    assert h[-1] < 1e-3 * h[0]


def test_roll_resonance_at_stated_period():
    v = ship.Vessel()
    w4 = 2 * math.pi / v.roll_period_s
    # Relative to its exciting moment (phase -90 deg from the elevation), roll
    # lags by exactly 90 deg at the natural frequency...
    lag = np.angle(ship.roll_rao(np.array([w4]), BETA) * 1j)[0]
    assert lag == pytest.approx(-math.pi / 2, abs=1e-9)
    below = np.angle(ship.roll_rao(np.array([0.8 * w4]), BETA) * 1j)[0]
    above = np.angle(ship.roll_rao(np.array([1.2 * w4]), BETA) * 1j)[0]
    assert -math.pi / 2 < below < 0 and -math.pi < above < -math.pi / 2
    # ... and the response peaks near it (the Haskind moment ~ w^-1/2 pulls the peak down a bit).
    w = np.linspace(0.3, 3.0, 2000)
    peak = w[np.argmax(np.abs(ship.roll_rao(w, BETA)))]
    assert abs(peak / w4 - 1) < 0.1
    # A different stated period moves the resonance with it.
    v8 = ship.Vessel(roll_period_s=8.0)
    peak8 = w[np.argmax(np.abs(ship.roll_rao(w, BETA, vessel=v8)))]
    assert abs(peak8 / (2 * math.pi / 8.0) - 1) < 0.1


def test_roll_vanishes_in_head_and_following_seas_and_for_long_waves():
    w = np.linspace(0.3, 3.0, 50)
    assert np.all(ship.roll_rao(w, 0.0) == 0)
    assert np.all(np.abs(ship.roll_rao(w, math.pi)) < 1e-12)
    long = ship.roll_rao(np.array([0.02, 0.05]), math.radians(90))
    slope = np.array([0.02, 0.05]) ** 2 / sea.GRAVITY
    assert np.allclose(np.abs(long), slope, rtol=0.01)  # tends to the wave slope


def test_encounter_frequency():
    w = np.array([0.5, 1.0])
    assert np.allclose(ship.encounter_frequency(w, 0.0, BETA), w)
    head = ship.encounter_frequency(w, 5.0, math.pi)
    follow = ship.encounter_frequency(w, 5.0, 0.0)
    assert np.allclose(head, w + w**2 / sea.GRAVITY * 5.0)
    assert np.all(head > w) and np.all(follow < w)
    beam = ship.encounter_frequency(w, 5.0, math.pi / 2)
    assert np.allclose(beam, w)


def test_zero_speed_head_and_following_seas_same_magnitude():
    w = np.linspace(0.3, 2.0, 30)
    h1, r1, p1 = ship.rao(w, BETA)
    h2, r2, p2 = ship.rao(w, math.pi - BETA)
    assert np.allclose(np.abs(h1), np.abs(h2)) and np.allclose(np.abs(p1), np.abs(p2))
    assert np.allclose(np.abs(r1), np.abs(r2))
    assert np.allclose(p1, -p2)  # the slope along the ship changes sign
