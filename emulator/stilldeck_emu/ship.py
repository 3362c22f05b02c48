"""Wave-to-motion transfer functions of the Table 2 vessel (heave, roll, pitch).

Heave and pitch: closed-form expressions for a homogeneously loaded box-shaped
hull by Jensen, Mansour and Olsen (2004), "Estimation of ship motions using
closed-form expressions", Ocean Engineering 31:61-85 -- the method of Fossen's
MSS toolbox. The box has the ship's length L and draught T and the breadth
Cb*B, so that it displaces what the ship does. For a wave of frequency w, wave
number k = w^2/g, encounter angle beta and speed U:

    alpha = w_e / w,  w_e = w - k U cos(beta)          (encounter frequency)
    k_e   = |k cos(beta)|,  sigma = k_e L / 2,  kappa = exp(-k_e T)
    A     = 2 sin(k B alpha^2 / 2) exp(-k T alpha^2)    (sectional damping)
    f     = sqrt((1 - k T)^2 + (A^2 / (k B alpha^3))^2)
    F     = kappa f sin(sigma) / sigma                   (heave excitation)
    G     = kappa f (6/L) (sin(sigma)/sigma - cos(sigma)) / sigma   (pitch)
    w_n   = sqrt(g / (2 T)),   zeta = A^2 / (B alpha^3) sqrt(1 / (8 k^3 T))

and the response is excitation times a second-order system,
D(w_e) = w_n^2 / (w_n^2 - w_e^2 + 2 j zeta w_n w_e). Per unit wave amplitude:
heave = F D, pitch = G D (rad/m). Long waves: F -> 1, G -> k_e, D -> 1, i.e.
the hull rides the surface (heave = wave, pitch = wave slope).

Roll: a one-degree-of-freedom oscillator with natural period T4 and relative
damping zeta4 (the simplified roll model of MSS): C44 = rho g nabla GM,
M44 = C44 / w4^2, B44 = 2 zeta4 w4 M44, and a wave moment from the Haskind
relation, |M| = |sin(beta)| sqrt(rho g^2 B44 / w_e) per metre of wave
amplitude, blended with the quasi-static wave-slope moment S = C44 k |sin(beta)|
as M = (H^-2 + S^-2)^-1/2 (a smooth minimum of the two): with a constant B44
the Haskind estimate H grows as w_e^-1/2 for long waves, where the hull in fact
just follows the (vanishing) wave slope. The slope takes over below about
0.55 rad/s for this vessel, where JONSWAP holds almost no energy; at the roll
resonance the blend is 2.4 % below H. roll = M / C44 * D4(w_e), D4 = w4^2 / (w4^2 - w_e^2 + 2 j zeta4 w4 w_e).

Signs and phases (x forward, y to port, z up; roll positive port side up,
pitch positive bow down, as in eq. 1 of the reference paper): the wave at the
ship's origin is Re(a exp(j(w_e t + phi))) and travels in the direction beta
from the bow towards port (beta = 180 deg head seas, 0 following seas). The
heave excitation is in phase with the elevation; the pitch excitation follows
minus the along-ship slope, the roll moment the athwart-ship slope.

Surge, sway and yaw are not modelled: the reference paper leaves them to the
ship's dynamic positioning (its section 4).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .sea import GRAVITY

RHO_SEA = 1025.0  # kg/m^3
MIN_ENCOUNTER = 0.05  # rad/s: floor for w_e in the response formulas (w_e -> 0 is singular)
MIN_ALPHA = 0.05      # floor for |alpha| = |w_e / w|


@dataclass(frozen=True)
class Vessel:
    """Ship particulars. Defaults: Table 2 of the reference paper.

    Cb = 0.65 makes the displacement rho Cb L B T = 6356 t, the 6360 t of
    Table 2. GM_T = 1 m, T4 = 6 s and zeta4 = 0.2 are the example values of
    the MSS closed-form wave-response function for this very hull
    (82.8 x 19.2 x 6 m), which is where the paper's ship data come from.
    """

    length_m: float = 82.8
    breadth_m: float = 19.2
    draught_m: float = 6.0
    block_coefficient: float = 0.65
    gm_t_m: float = 1.0
    roll_period_s: float = 6.0
    roll_damping: float = 0.2

    @property
    def volume_m3(self) -> float:
        return self.block_coefficient * self.length_m * self.breadth_m * self.draught_m

    @property
    def displacement_t(self) -> float:
        return RHO_SEA * self.volume_m3 / 1000.0

    @property
    def heave_natural_frequency(self) -> float:
        """w_n = sqrt(g / (2 T)) [rad/s] (Jensen et al. 2004)."""
        return float(np.sqrt(GRAVITY / (2.0 * self.draught_m)))

    @property
    def roll_natural_frequency(self) -> float:
        return 2.0 * np.pi / self.roll_period_s


def encounter_frequency(omega, speed_mps: float, beta_rad: float):
    """w_e = w - k U cos(beta), deep water (k = w^2/g). May be negative."""
    w = np.asarray(omega, dtype=float)
    return w - w**2 / GRAVITY * speed_mps * np.cos(beta_rad)


def _second_order(wn, we, zeta):
    return wn**2 / (wn**2 - we**2 + 2j * zeta * wn * we)


def heave_pitch_rao(omega, beta_rad: float, speed_mps: float = 0.0,
                    vessel: Vessel = Vessel()):
    """Complex heave [m/m] and pitch [rad/m] per unit wave amplitude.

    Relative to the wave elevation at the origin; evaluated with |w_e|.
    """
    w = np.asarray(omega, dtype=float)
    k = w**2 / GRAVITY
    we = np.maximum(np.abs(encounter_frequency(w, speed_mps, beta_rad)), MIN_ENCOUNTER)
    alpha = np.maximum(we / w, MIN_ALPHA)
    L, T = vessel.length_m, vessel.draught_m
    B = vessel.block_coefficient * vessel.breadth_m  # box of equal displacement
    ke = np.abs(k * np.cos(beta_rad))
    sigma = np.maximum(ke * L / 2.0, 1e-9)
    kappa = np.exp(-ke * T)
    A = 2.0 * np.sin(k * B * alpha**2 / 2.0) * np.exp(-k * T * alpha**2)
    f = np.sqrt((1.0 - k * T) ** 2 + (A**2 / (k * B * alpha**3)) ** 2)
    F = kappa * f * np.sinc(sigma / np.pi)  # np.sinc(x) = sin(pi x)/(pi x)
    # (sin s/s - cos s)/s -> s/3 for small s; use the series there (cancellation).
    small = sigma < 1e-3
    s = np.where(small, 1.0, sigma)
    bracket = np.where(small, sigma / 3.0, (np.sin(s) / s - np.cos(s)) / s)
    G = kappa * f * (6.0 / L) * bracket
    wn = vessel.heave_natural_frequency
    zeta = A**2 / (B * alpha**3) * np.sqrt(1.0 / (8.0 * k**3 * T))
    D = _second_order(wn, we, zeta)
    heave = F * D
    # Pitch: minus the along-ship slope (positive pitch = bow down). The slope
    # of Re(a e^{j(wt - k x cos b)}) at x = 0 is Re(-j k cos b a e^{jwt}).
    pitch = 1j * np.sign(np.cos(beta_rad)) * G * D
    return heave, pitch


def roll_rao(omega, beta_rad: float, speed_mps: float = 0.0,
             vessel: Vessel = Vessel()):
    """Complex roll [rad/m] per unit wave amplitude (1-DOF oscillator)."""
    w = np.asarray(omega, dtype=float)
    we = np.maximum(np.abs(encounter_frequency(w, speed_mps, beta_rad)), MIN_ENCOUNTER)
    w4 = vessel.roll_natural_frequency
    c44 = RHO_SEA * GRAVITY * vessel.volume_m3 * vessel.gm_t_m
    m44 = c44 / w4**2
    b44 = 2.0 * vessel.roll_damping * w4 * m44
    haskind = np.sqrt(b44 * RHO_SEA * GRAVITY**2 / we)
    slope = c44 * w**2 / GRAVITY
    with np.errstate(divide="ignore"):
        moment = np.abs(np.sin(beta_rad)) / np.sqrt(haskind**-2.0 + slope**-2.0)
    # Moment in phase with the athwart-ship slope (positive roll = port up):
    # slope of the wave along y at y = 0 is Re(-j k sin b a e^{jwt}).
    phase = -1j * np.sign(np.sin(beta_rad))
    return phase * moment / c44 * _second_order(w4, we, vessel.roll_damping)


def rao(omega, beta_rad: float, speed_mps: float = 0.0, vessel: Vessel = Vessel()):
    """(heave, roll, pitch) complex transfer functions per metre of wave amplitude."""
    heave, pitch = heave_pitch_rao(omega, beta_rad, speed_mps, vessel)
    return heave, roll_rao(omega, beta_rad, speed_mps, vessel), pitch
