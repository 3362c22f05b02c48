"""Setpoint regimes and position controllers of ``stilldeck-emu run`` and ``compare``.

Regimes (``--setpoints``):

    paper       the paper's idealisation (Li et al. 2024, sections 3-4): the TRUE deck
                pose, sampled at the position-loop rate (1 kHz), inverse kinematics, leg
                targets stepped into the drives (sim.PaperSetpoints). No estimator, no
                prediction, no velocity feed-forward from the master, no CSP hold. The
                true pose is an oracle input by construction: no real system has it.
                The paper's gains in the paper's loop units (PAPER_LOOP_SCALE below) and
                an ideal voltage source (PAPER_VBUS_V below).
    plain       the compensation master's path without prediction or feed-forward: the
                deck estimator's latest estimate, IK, CSP targets every 5 ms.
    predictive  the master's path as shipped: the estimate predicted one CSP cycle ahead,
                CSP targets plus the master's velocity feed-forward (0x60B1).

Controllers (``--controller``):

    pid      the PID 225 / 37.5 / 7.5 of the firmware (section 4.1's gains)
    bppid    the BP-PID of the firmware (3-5-3, eta 0.1, momentum 0.3)
    pid-ff   the industrial baseline: the same PID plus the velocity and acceleration
             feed-forward that servo drives compute from their own position reference
             (firmware/core/ff.h, objects 0x2020): speed feed-forward = the reference's
             slope, iq feed-forward = (J_motor + the leg's share of the platform mass
             through the screw) / Kt x its acceleration. The master sends no velocity
             offset to it (the drive derives the speed itself; both would count it twice).

The paper's loop units. Its PID gains (Kp 225, Ki 37.5, Kd 7.5, "on the motor
angle") are numbers without units. On a loop whose error is in radians and whose
output is a speed in rad/s (the firmware's reading) they give a tracking lag of
about 5 ms and a regular-heave RMSE of 0.68 mm, 6x below the paper's 4.009 mm.
The paper's own figures imply a lag near 30 ms: its PID residuals are in the ratio
of the deck motions (heave / roll error 4.009 mm / 0.1415 deg = 28 mm/deg, the
regular motion 60 mm / 2 deg = 30 mm/deg), which is what a pure tracking lag
gives, and 4.009 mm RMS of a 60 mm, 2.1 s sine is a lag of 4.009 sqrt 2 / (60 * 2 pi / 2.1)
= 32 ms. Reading the gains as acting on an error in REVOLUTIONS with the output in
rad/s (a Simulink model fed the angle in revolutions, a common encoder unit)
divides all three by 2 pi: Kp 35.8 1/s, a lag of ~28 ms. That is the one unit
reading that lands near the paper's regular case (tested in
tests/py/test_emu_paper.py and docs/emulator.md, "Paper regime": radians 0.68 mm,
revolutions 3.6 mm, rpm 5.4 mm, paper 4.009 mm). It is a unit interpretation
applied to all gains and all cases alike, not a fit: the BP-PID's output scales
are read in the same units (1.5, 1.5, 1 x the PID's, as the firmware's defaults).

The ideal voltage source. The paper's motor model (eq. 25) has no inverter limit.
Here the bus is raised to 380 V (PAPER_VBUS_V, below the drive's 400 V
over-voltage trip and its 450 V ADC full scale) so that no leg reaches the
voltage limit: PaperSetpoints measures the peak use of the voltage circle, 0.92
in the regular case (0.17 irregular), reported with each run. (The noise cases
touch 1.00 at moments at any bus voltage: the current loop answering the noisy
targets, not the supply; docs/emulator.md.)
"""
from __future__ import annotations

import math

REGIMES = ("paper", "plain", "predictive")
CONTROLLERS = ("pid", "bppid", "pid-ff")
CONTROLLER_LABELS = {"pid": "PID", "bppid": "BP-PID", "pid-ff": "PID+FF"}

PAPER_LOOP_SCALE = 1.0 / (2.0 * math.pi)   # the gains act on revolutions, output rad/s
PAPER_VBUS_V = 380.0
PAPER_RATE_HZ = 1000.0                     # = the drives' position-loop rate

# the gain fields of sd_drive_config_t the loop-unit reading scales
PAPER_GAIN_FIELDS = ("pid_kp_q16", "pid_ki_q16", "pid_kd_q16",
                     "bp_kp_scale_q16", "bp_ki_scale_q16", "bp_kd_scale_q16")


def paper_gain_overrides(default_cfg, scale: float = PAPER_LOOP_SCALE) -> dict:
    """sd_drive_config_t overrides: the firmware's default gains (a cffi config or
    anything with the PAPER_GAIN_FIELDS attributes) times ``scale``."""
    return {f: int(round(getattr(default_cfg, f) * scale)) for f in PAPER_GAIN_FIELDS}


def ff_acc_ma_per_rad_s2(cfg) -> float:
    """The acceleration feed-forward gain of the pid-ff baseline, mA per rad/s^2 of
    motor acceleration: (J_motor + m_leg k^2) / Kt, m_leg = the moving mass / 6,
    k = lead / (2 pi ratio) (eq. 19). cfg: a sim.SimConfig."""
    k = cfg.screw.lead_m / (2.0 * math.pi * cfg.screw.ratio)
    j = cfg.motor.j_kgm2 + cfg.platform.mass_total / 6.0 * k * k
    return 1e3 * j / cfg.motor.kt_nm_per_a


def ff_overrides(cfg) -> dict:
    """sd_drive_config_t fields of the pid-ff baseline."""
    return {"ff_vel_q16": 65536, "ff_acc_q16": int(round(ff_acc_ma_per_rad_s2(cfg) * 65536))}


def configure(regime: str, cfg, fw=None, *, keep_vbus: bool = False):
    """Adjust a sim.SimConfig for the regime; returns the setpoint source to pass to
    Simulation (None: its default, DirectSetpoints). The paper regime sets the bus
    to PAPER_VBUS_V unless keep_vbus (an explicit --vbus). Raises ValueError on an
    unknown regime."""
    from .sim import PaperSetpoints
    if regime not in REGIMES:
        raise ValueError("unknown setpoint regime %r; valid: %s" % (regime, ", ".join(REGIMES)))
    if regime == "plain":
        cfg.feedforward = False
        cfg.lookahead_s = 0.0
        return None
    if regime == "predictive":
        return None
    if fw is None:
        from . import fw as fwmod
        fw = fwmod.load()
    ffi, lib = fw
    dflt = ffi.new("sd_drive_config_t *")
    lib.sd_drive_default_config(dflt)
    cfg.chunk_s = 1.0 / PAPER_RATE_HZ
    cfg.feedforward = False
    if not keep_vbus:
        cfg.vbus_v = PAPER_VBUS_V
    overrides = paper_gain_overrides(dflt)
    overrides.update(cfg.config_overrides)          # explicit overrides win
    cfg.config_overrides = overrides
    return PaperSetpoints(rate_hz=PAPER_RATE_HZ, ramp_s=cfg.ramp_s)
