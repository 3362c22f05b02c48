"""The fault-injection campaign (issue 10): one HIL run over the emulated CAN
bus per fault, each with its expected reaction, measured and judged.

Every row is a lockstep run over CAN (:class:`stilldeck_emu.via_can.CanLoop`:
six firmware CANopen nodes, the MRU node, the host's CompensationMaster) on
the non-ideal plant (holding brakes, commissioning at the enable) by default,
the regular sea. The fault starts at ``t_event`` (default 2.5 s: after the
1 s ramp-in, with the compensation running) and the run goes on to
``duration`` so the reaction can be watched to its end. A master that stops
on a fault does not end the run (``CanLoop(raise_on_fault=False)``).

Figures per row (docs/reliability.md):

* excursion of the top platform from its commanded pose, during and after
  the event (``excursion_mm``: distance of the top centre, ``excursion_deg``:
  angle between the top's actual and commanded normals). The commanded pose
  is the one the master's leg targets describe (forward kinematics of the
  targets it sent, each taken at the time it is due: sent + the master's
  lead; after the master stops sending, its last targets). Both poses are
  relative to the same base, so the figures are those of the inertial frame
  as well. ``excursion_before_*``: the same before the event (the tracking);
* ``residual``: RMS of the top's inertial heave / roll / pitch from the event
  to the end (the compensation's residual), against the loss-free reference
  row's over the same window;
* ``leg_speed_max_mm_s``: the largest leg speed from the event on;
* ``still_braked_after_s``: time from the event until every leg's brake is
  closed and every leg is still (< 1 mm/s) for the rest of the run (None:
  not reached);
* ``end_stop``: the legs that touched a mechanical end stop (stroke beyond
  +-100 mm) with the time and the leg's speed at the contact;
* frames lost (injected losses), error frames, frames dropped (full queues,
  bus-off), and the master's and the drives' state at the end.

Pass bar of every row (issue 10): no leg touches an end stop faster than
10 mm/s, the top never tilts more than 2 deg from its commanded pose, the
platform stays inside the mechanism's valid states; then the row's expected
reaction: ``compensate`` (the master still running at the end, no drive fault,
residual within 2x of the loss-free run on each axis), ``stop`` (a
coordinated controlled stop: still and braked within T of the event, default
0.5 s), ``compensate-or-stop`` (either), ``saturate`` (a sea beyond the
envelope: keep compensating with no drive fault and no leg beyond the soft
limits; residual not judged).
"""
from __future__ import annotations

import dataclasses
import math
import sys
import time
from typing import Callable

import numpy as np

from . import stewart

T_EVENT_S = 2.5
PREROLL_S = 3.0              # CANopen set-up, the enable sequence (calibration, alignment, brakes: ~1.7 s), ramp-in
# The plant: the non-ideal one but with every leg at mid-stroke at power-up: the master
# does not home the legs over CAN (an incremental encoder reads 0 wherever the leg
# stood), so from a random power-up stroke it would compensate around the wrong zero.
PLANT_OVERRIDES = dict(powerup_stroke=False)
# --powerup random: the full non-ideal plant, every leg wherever it stood; the
# drives are commissioned (aligned, homed: method 5) over CAN in the pre-roll
# (CanLoop(commission=...), the code of `stilldeck commission`), then the
# master ramps in from the homed strokes (about -85 mm) over RANDOM_RAMP_S
POWERUPS = ("mid", "random")
COMMISSION = {"home_method": 5, "budget_s": 150.0}       # commissioning the six in turn: 116 s (seed 0)
COMMISSION_OVERRIDES = {"home_speed_fast_um_s": 30000}   # 0x6099:1: the switch search at 30 mm/s
RANDOM_RAMP_S = 3.0
DURATION_S = 6.0
STILL_WITHIN_S = 0.5
END_STOP_SPEED_MM_S = 10.0
TILT_MAX_DEG = 2.0
RESIDUAL_FACTOR = 2.0
STILL_MM_S = 1.0
SOFT_LIMIT_MM = 98.0          # the drives' default soft limits (K1b), inside the 100 mm end stops
END_STOP_MM = 100.0
SCENARIO = "regular"
# a sea beyond the envelope (beam sea): the legs that would cancel it leave the soft
# limits from 0.97 s on, 40 % of the time, up to 126 mm (sea_exceeds_stroke, tested)
BEYOND_SEA = dict(hs=7.0, tp=10.0, heading_deg=90.0)

EXPECTED_TEXT = {
    "compensate": "keep compensating, residual within %gx of the loss-free run" % RESIDUAL_FACTOR,
    "stop": "coordinated controlled stop: still and braked within T",
    "compensate-or-stop": "keep compensating (residual within %gx) or a coordinated controlled stop "
                          "(still and braked within T)" % RESIDUAL_FACTOR,
    "saturate": "keep compensating, saturated into the workspace: no drive fault, no leg beyond the soft limits",
    "reference": "the loss-free run the residuals are compared with",
}


@dataclasses.dataclass
class Ctx:
    """What a row's hooks act on."""
    loop: object                  # via_can.CanLoop
    sim: object = None            # sim.Simulation
    cfg: object = None            # sim.SimConfig (prepare: before the Simulation exists)
    t_event: float = T_EVENT_S
    seed: int = 0


@dataclasses.dataclass
class Row:
    name: str
    expected: str                              # a key of EXPECTED_TEXT
    fault: str                                 # the fault in words
    at_event: Callable[[Ctx], None] | None = None
    prepare: Callable[[Ctx], None] | None = None   # before the run (plant events, bus set-up)
    scenario: str = SCENARIO
    sea: dict = dataclasses.field(default_factory=dict)
    lead_extra_ms: float = 0.0                 # added to the master's lead (a known mean delay)
    within_s: float = STILL_WITHIN_S           # T of an expected stop
    t_event: float | None = None               # the fault's start if not the campaign's (a sea: from 0.5 s)


# ---- the faults ---------------------------------------------------------------------

LEG = 3          # the leg / drive that fails in the single-part rows


def _loss(p):
    def at(ctx):
        import random
        rng, bus, t0 = random.Random(ctx.seed * 1009 + int(p * 1e4)), ctx.loop.bus, ctx.t_event
        ctx.loop.bus.inject.lose(lambda fr, who: bus.now >= t0 and rng.random() < p)
    return at


def _burst(length_s):
    def at(ctx):
        bus, t0 = ctx.loop.bus, ctx.t_event
        bus.inject.lose(lambda fr, who: t0 <= bus.now < t0 + length_s)
    return at


def _plant_event(kind, leg=LEG, **args):
    def prep(ctx):
        from .sim import PlantEvent
        ctx.cfg.events.append(PlantEvent(ctx.t_event, kind, leg, dict(args)))
    return prep


def _dc_dip(ctx):
    """The supply dips to 60 % (186 V) for 100 ms (5 mains cycles); the bus has its
    capacitor (2 mF) behind 0.5 ohm and a diode front end."""
    from .sim import PlantEvent
    ctx.cfg.plant = dataclasses.replace(ctx.cfg.plant, bus_c_f=2e-3, bus_r_ohm=0.5, bus_rectifier=True)
    ctx.cfg.events += [PlantEvent(ctx.t_event, "supply", None, {"v": 186.0}),
                       PlantEvent(ctx.t_event + 0.1, "supply", None, {"v": 310.0})]


def _regen(ctx):
    """Regeneration with nowhere to go: from the event the DC link has lost its
    capacitor bank (2 uF left) behind a diode front end and there is no brake
    chopper, so the power the legs return while they lower the top charges it
    past the drives' 400 V limit (10 uF would stop at ~367 V in this sea)."""
    from .sim import PlantEvent
    ctx.cfg.events.append(PlantEvent(ctx.t_event, "supply", None, {"r_ohm": 0.5, "c_f": 2e-6}))


def _mru_silent(ctx):
    ctx.loop.mru.tamper = lambda t, h, r, p, cnt: None


def _mru_out_of_range(ctx):
    """From the event the MRU sends the ends of its frame's range (heave +327.67 mm,
    roll +18.8 deg, pitch -18.8 deg) flagged valid, for 0.5 s: a sensor fault a
    plausibility check has to catch (no deck moves 18 deg in 5 ms)."""
    from . import mru as mrumod
    t_end = ctx.t_event + 0.5
    ctx.loop.mru.tamper = lambda t, h, r, p, cnt: (mrumod.encode_raw(32767, 32767, -32768, cnt, 1) if t < t_end
                                                    else mrumod.encode(h, r, p, cnt))


ROWS = [
    Row("reference", "reference", "none (the loss-free run)"),
    Row("loss-0.1%", "compensate", "random frame loss 0.1 % (every frame, SYNC included)", _loss(0.001)),
    Row("loss-1%", "compensate", "random frame loss 1 %", _loss(0.01)),
    Row("loss-5%", "compensate", "random frame loss 5 %", _loss(0.05)),
    Row("loss-10%", "compensate-or-stop", "random frame loss 10 %", _loss(0.10)),
    Row("burst-200ms", "stop", "every frame lost for 200 ms (40 SYNC cycles)", _burst(0.2)),
    Row("bus-off", "stop", "drive %d goes bus-off (recovers after 128 x 11 bits)" % LEG,
        lambda ctx: ctx.loop.bus.force_bus_off("drive%d" % LEG)),
    Row("power-loss", "stop", "drive %d loses its power supply" % LEG, prepare=_plant_event("power", on=False)),
    Row("gate-fault", "stop", "gate-driver fault on drive %d (bridge off, break input)" % LEG,
        prepare=_plant_event("gate_fault", on=True)),
    Row("encoder-frozen", "stop", "the encoder of leg %d stops counting" % LEG,
        prepare=_plant_event("encoder", mode="frozen")),
    Row("mru-silent", "stop", "the MRU stops sending", _mru_silent),
    Row("mru-out-of-range", "stop", "MRU frames with out-of-range values (+327 mm, +-18.8 deg, flagged valid) "
        "for 0.5 s", _mru_out_of_range),
    Row("master-killed", "stop", "the master process is killed (no SYNC, heartbeat, targets)",
        lambda ctx: ctx.loop.kill_master()),
    Row("sync-jitter", "compensate", "the master's cycle (SYNC and targets) jitters by +-1 ms",
        lambda ctx: ctx.loop.sync_jitter(1e-3, seed=ctx.seed), lead_extra_ms=1.0),
    Row("babbling-node", "stop", "a babbling node floods the bus with CAN-ID 0x001 (100 % load)",
        lambda ctx: ctx.loop.babble(0x001)),
    Row("sea-beyond-envelope", "saturate", "irregular sea Hs %g m, Tp %g s, heading %g deg: waves beyond the stroke"
        % (BEYOND_SEA["hs"], BEYOND_SEA["tp"], BEYOND_SEA["heading_deg"]), scenario="irregular", sea=BEYOND_SEA,
        t_event=0.5),
    Row("dc-bus-dip", "compensate", "the supply dips to 60 % (186 V) for 100 ms (2 mF DC link)",
        prepare=_dc_dip),
    Row("regen-overvoltage", "stop", "the DC link loses its capacitors (2 uF left, no brake chopper): "
        "regeneration drives the bus over 400 V",
        prepare=_regen),
]
ROW_NAMES = [r.name for r in ROWS]
# the short form inside make test: rows that pass today, short runs
SHORT_ROWS = ("reference", "loss-1%", "gate-fault", "encoder-frozen", "mru-out-of-range", "master-killed")
SHORT_DURATION_S = 3.5


def sea_exceeds_stroke(scenario, duration_s, stroke_mm=SOFT_LIMIT_MM):
    """First time (s) at which the legs that would cancel the scenario's deck motion
    leave +-stroke_mm, or None (pure kinematics, no run)."""
    t = np.arange(0.0, duration_s, 0.005)
    d = scenario.deck_motion(t)
    legs = stewart.compensating_leg_lengths(d.heave_m, d.roll_rad, d.pitch_rad)
    over = np.flatnonzero(np.max(np.abs(legs - stewart.LEG_NEUTRAL_M), axis=-1) * 1e3 > stroke_mm)
    return float(t[over[0]]) if len(over) else None


FIGURES = ("excursion_mm", "excursion_deg", "excursion_before_mm", "excursion_before_deg", "leg_speed_max_mm_s",
           "still_braked_after_s", "reaction_after_s", "stroke_max_mm", "frames_lost", "error_frames", "frames_dropped",
           "bus_load_max_100ms", "master", "drive_states", "emcy_seen", "range_errors")


# ---- kinematics of the figures -------------------------------------------------------------

def _fk_batch(lengths_m, guess=None, iters=12):
    """Poses (N, 6) relative to neutral for leg lengths (N, 6), Newton on IK, all at
    once (from the neutral pose or guess); no stroke check (legs may touch a stop)."""
    n = len(lengths_m)
    pose = np.zeros((n, 6)) if guess is None else np.array(guess, float)
    for _ in range(iters):
        res = stewart.inverse_kinematics(pose) - lengths_m
        if np.max(np.abs(res)) < 1e-10:
            break
        j = stewart.jacobian(pose)
        e = np.stack([stewart.euler_rate_matrix(*pose[k, 3:]) for k in range(n)])
        j = np.concatenate([j[:, :, :3], np.einsum("nij,njk->nik", j[:, :, 3:], e)], axis=-1)
        pose = pose - np.linalg.solve(j, res[..., None])[..., 0]
    return pose


def pose_difference(legs_a_m, legs_b_m):
    """(distance of the top centres mm, angle between the top normals deg), per row."""
    pa = _fk_batch(legs_a_m)
    pb = _fk_batch(legs_b_m, guess=pa)
    dist = np.linalg.norm(pa[:, :3] - pb[:, :3], axis=1) * 1e3
    za = stewart.rotation(pa[:, 3], pa[:, 4], pa[:, 5])[:, :, 2]
    zb = stewart.rotation(pb[:, 3], pb[:, 4], pb[:, 5])[:, :, 2]
    ang = np.degrees(2.0 * np.arcsin(np.clip(np.linalg.norm(za - zb, axis=1) / 2.0, 0.0, 1.0)))  # exact near 0
    return dist, ang


# ---- one row ---------------------------------------------------------------------------------

class _Source:
    """The CanLoop as the setpoint source, with the row's fault applied at t_event."""

    def __init__(self, ctx, row):
        self.ctx, self.row, self.fired = ctx, row, False
        self.preroll_s = ctx.loop.preroll_s

    def start(self, sim):
        self.ctx.sim = sim
        self.ctx.loop.start(sim)

    def step(self, sim, t):
        if not self.fired and t >= self.ctx.t_event - 1e-9:
            self.fired = True
            if self.row.at_event is not None:
                self.row.at_event(self.ctx)
        self.ctx.loop.step(sim, t)


class _Recorder:
    """Per chunk (1 ms): brakes, leg speeds; the master's targets as it sends them."""

    DS402 = ("NOT READY TO SWITCH ON", "SWITCH ON DISABLED", "READY TO SWITCH ON", "SWITCHED ON",
             "OPERATION ENABLED", "QUICK STOP ACTIVE", "FAULT REACTION ACTIVE", "FAULT")

    def __init__(self, loop):
        self.t, self.braked, self.v, self.all_enabled = [], [], [], []
        self._stats = loop.fw[0].new("sd_node_stats_t *")
        self.targets = {}           # node -> [(t_sent, target_um)]
        self.loop = loop
        send = loop.master.send

        def tap(can_id, data):
            if 0x301 <= can_id <= 0x306 and len(data) >= 4:
                tgt = int.from_bytes(bytes(data[:4]), "little", signed=True)
                self.targets.setdefault(can_id - 0x300, []).append((loop.bus.now, tgt))
            send(can_id, data)
        loop.master.send = tap

    def on_chunk(self, sim, t):
        st = sim.state
        self.t.append(t)
        self.braked.append(all(st.brake_closed[i] for i in range(6)))
        self.v.append([st.leg_v_mps[i] for i in range(6)])
        self.all_enabled.append(all(s == 4 for s in self.ds402().values()))

    def ds402(self):
        """node -> CiA 402 state number, read from the firmware nodes themselves."""
        lib, out = self.loop.fw[1], {}
        for n, node in self.loop.nodes.nodes.items():
            lib.sd_node_get_stats(node, self._stats)
            out[n] = int(self._stats.ds402_state)
        return out

    def commanded_legs_mm(self, t, lead_s):
        out = np.empty((len(t), 6))
        for i in range(6):
            rec = self.targets.get(i + 1)
            if not rec:
                out[:, i] = np.nan
                continue
            ts, tg = np.array(rec, float).T
            out[:, i] = stewart.LEG_NEUTRAL_M * 1e3 + np.interp(t, ts + lead_s, tg) * 1e-3
        return out


def run_row(row, *, duration_s=DURATION_S, t_event=T_EVENT_S, seed=0, plant="nonideal", fw=None,
            reference=None, on_progress=None, powerup="mid"):
    """Run one row; returns its dict (figures, expected, passed, why). reference: the
    reference row's dict (its residual), for the rows expected to compensate."""
    from . import fw as fwmod
    from . import via_can
    from .fw import fault_names
    from .plant import PlantConfig
    from .scenarios import make_scenario
    from .sim import PlantError, SimConfig, Simulation
    fw = fw or fwmod.load()
    if row.t_event is not None:
        t_event = row.t_event
    scen = make_scenario(row.scenario, seed=seed, **row.sea)
    if powerup not in POWERUPS:
        raise ValueError("powerup must be one of %s, got %r" % (", ".join(POWERUPS), powerup))
    random_up = powerup == "random" and plant == "nonideal"
    over = PLANT_OVERRIDES if plant == "nonideal" and not random_up else {}
    cfg = SimConfig(plant=PlantConfig.preset(plant, **over))
    cfg.chunk_s = via_can.DEFAULT_CHUNK_S
    extra = {}
    if random_up:
        cfg.ramp_s = RANDOM_RAMP_S
        cfg.config_overrides = dict(COMMISSION_OVERRIDES)
        extra = dict(commission=dict(COMMISSION))
    lead_ms = 2 * via_can.DEFAULT_CYCLE_MS + cfg.chunk_s * 1e3 + row.lead_extra_ms
    loop = via_can.CanLoop(scen, seed=seed, chunk_s=cfg.chunk_s, ramp_s=cfg.ramp_s, fw=fw, lead_ms=lead_ms,
                           raise_on_fault=False, preroll_s=PREROLL_S + (cfg.ramp_s - 1.0), mru_in_preroll=True,
                           **extra)
    ctx = Ctx(loop, cfg=cfg, t_event=t_event, seed=seed)
    if row.prepare is not None:
        row.prepare(ctx)
    rec = _Recorder(loop)
    nchunk = [0]

    def on_chunk(sim, t):
        rec.on_chunk(sim, t)
        nchunk[0] += 1
        if on_progress is not None and nchunk[0] % 100 == 0:
            on_progress(100 * cfg.chunk_s)

    sim = Simulation(scen, "pid", seed=seed, config=cfg, drive_factory=loop.nodes.drive_factory,
                     setpoint_source=_Source(ctx, row), on_chunk=on_chunk, fw=loop.fw)
    wall0 = time.perf_counter()
    plant_error = aborted = None
    try:
        res = sim.run(duration_s, progress=False)
    except PlantError as e:
        res, plant_error = e.result, str(e)
    except RuntimeError as e:          # e.g. the CANopen set-up failed in the pre-roll
        res, aborted = None, str(e)
    if on_progress is not None:
        on_progress(duration_s - nchunk[0] * cfg.chunk_s)
    out = {"name": row.name, "expected": row.expected, "expected_text": EXPECTED_TEXT[row.expected],
           "fault": row.fault, "scenario": scen.name, "sea": dict(row.sea) or None, "regime": sim.regime,
           "t_event_s": t_event, "duration_s": duration_s, "wall_s": round(time.perf_counter() - wall0, 2)}
    if row.expected in ("stop", "compensate-or-stop"):
        out["within_s"] = row.within_s
    if res is not None:
        out.update(_figures(res, rec, loop, sim, t_event, lead_ms * 1e-3))
    else:
        out.update({k: None for k in FIGURES})
        out.update(end_stop=[], residual={}, master_state=loop.master.state, aborted=aborted,
                   master_error=str(loop.master.error) if loop.master.error else None)
    out["plant_error"] = plant_error
    out["drive_faults"] = {str(i + 1): fault_names(f) for i, f in enumerate(res.faults) if f} if res else {}
    _judge(out, row, reference)
    return out


def _figures(res, rec, loop, sim, t_event, lead_s):
    t = res.t
    legs = res.legs_mm
    after = t >= t_event - 1e-9
    cmd = rec.commanded_legs_mm(t, lead_s)
    # excursion at 200 Hz (every 5th 1 kHz row), from t = 0 (the ramp-in ends in the pre-roll)
    k = np.arange(0, len(t), 5)
    ok = ~np.isnan(cmd[k]).any(axis=1)
    k = k[ok]
    dist, ang = pose_difference(legs[k] * 1e-3, cmd[k] * 1e-3) if len(k) else (np.zeros(0), np.zeros(0))
    aft = t[k] >= t_event - 1e-9

    def mx(a):
        return round(float(np.max(a)), 4) if len(a) else None

    tr = np.asarray(rec.t)
    v = np.abs(np.asarray(rec.v)) * 1e3                     # mm/s, (chunks, 6)
    braked = np.asarray(rec.braked, bool)
    still = braked & (v.max(axis=1) < STILL_MM_S) if len(v) else braked
    t_still = None
    if len(still) and still[-1]:
        bad = np.flatnonzero(~still)
        first = 0 if not len(bad) else bad[-1] + 1
        t_still = round(max(0.0, float(tr[first] - t_event)), 4) if tr[first] >= t_event - 1e-9 else 0.0
    ra = tr >= t_event - 1e-9
    stroke = legs - stewart.LEG_NEUTRAL_M * 1e3
    stops = []
    for i in range(6):
        hit = np.flatnonzero(np.abs(stroke[:, i]) >= END_STOP_MM)
        if len(hit):
            j = int(np.searchsorted(tr, t[hit[0]]))
            sp = float(v[min(j, len(v) - 1), i]) if len(v) else float("nan")
            stops.append({"leg": i + 1, "t_s": round(float(t[hit[0]]), 4), "speed_mm_s": round(sp, 2)})
    w = t >= t_event - 1e-9
    resid = {key: round(float(np.sqrt(np.mean(res.top[w, n] ** 2))), 5) if w.any() else None
             for n, key in enumerate(("heave_mm", "roll_deg", "pitch_deg"))}
    s = loop.bus.stats()
    m = loop.master
    states = {str(n): rec.DS402[v] if v < len(rec.DS402) else str(v) for n, v in rec.ds402().items()}
    if loop.nodes.silent:
        states.update({str(n): "unpowered" for n in loop.nodes.silent})
    en = np.asarray(rec.all_enabled, bool)
    react = np.flatnonzero(~en & (tr >= t_event - 1e-9))
    emcy = sorted({"0x%04X" % e[0] for st in m.nodes.values() for e in st.emcy if e[0]})
    return {
        "excursion_mm": mx(dist[aft]), "excursion_deg": mx(ang[aft]),
        "excursion_before_mm": mx(dist[~aft]), "excursion_before_deg": mx(ang[~aft]),
        "residual": resid,
        "leg_speed_max_mm_s": round(float(v[ra].max()), 1) if ra.any() else None,
        "still_braked_after_s": t_still,
        "reaction_after_s": round(float(tr[react[0]] - t_event), 4) if len(react) else None,
        "end_stop": stops,
        "stroke_max_mm": round(float(np.max(np.abs(stroke[w]))), 2) if w.any() else None,
        "frames_lost": int(s["lost_frames"]), "error_frames": int(s["error_frames"]),
        "frames_dropped": int(sum(s["dropped"].values())) + int(loop.nodes.rx_dropped),
        "bus_load_max_100ms": round(s["max_window_load"], 3),
        "master_state": "killed" if loop.master_dead else m.state,
        "master_error": str(m.error) if m.error else None,
        "master": {k: v for k, v in m.stats().items() if k not in ("state", "error")},
        "drive_states": states, "emcy_seen": emcy,
        "range_errors": int(res.range_errors),
    }


def _judge(out, row, reference):
    why = []
    if out.get("aborted"):
        out["passed"], out["why"] = False, ["run aborted: " + out["aborted"]]
        return
    if out["plant_error"]:
        why.append("the platform left its valid states: " + out["plant_error"])
    if out["excursion_deg"] is not None and out["excursion_deg"] > TILT_MAX_DEG:
        why.append("top tilted %.2f deg from its commanded pose (bar %g)" % (out["excursion_deg"], TILT_MAX_DEG))
    for s in out["end_stop"]:
        if not s["speed_mm_s"] <= END_STOP_SPEED_MM_S:
            why.append("leg %d hit its end stop at %.1f mm/s (bar %g)" % (s["leg"], s["speed_mm_s"],
                                                                       END_STOP_SPEED_MM_S))
    comp_why = []
    running = out["master_state"] in ("run", "ramp-in") and not out["drive_faults"]
    if not running:
        comp_why.append("compensation did not go on (master %s%s%s)" % (
            out["master_state"], ": " + out["master_error"] if out["master_error"] else "",
            "; drive faults %s" % out["drive_faults"] if out["drive_faults"] else ""))
    if row.expected in ("compensate", "compensate-or-stop") and reference is not None:
        for k, v in out["residual"].items():
            ref = reference["residual"][k]
            if v is None or ref is None or v > RESIDUAL_FACTOR * ref:
                comp_why.append("residual %s %s > %gx the loss-free %s" % (k, v, RESIDUAL_FACTOR, ref))
    stop_why = []
    if out["still_braked_after_s"] is None:
        stop_why.append("not still and braked at the end")
    elif out["still_braked_after_s"] > row.within_s:
        stop_why.append("still and braked only %.3f s after the event (T = %g s)" % (out["still_braked_after_s"],
                                                                                    row.within_s))
    if row.expected == "compensate" or row.expected == "reference":
        why += comp_why
    elif row.expected == "stop":
        why += stop_why
    elif row.expected == "compensate-or-stop":
        if comp_why and stop_why:
            why += ["neither: " + "; ".join(comp_why + stop_why)]
        out["reaction"] = "compensate" if not comp_why else ("stop" if not stop_why else None)
    elif row.expected == "saturate":
        why += [w for w in comp_why if w.startswith("compensation")]
        if out["stroke_max_mm"] is not None and out["stroke_max_mm"] > SOFT_LIMIT_MM:
            why.append("a leg reached %.2f mm, beyond the soft limits (%g mm)" % (out["stroke_max_mm"],
                                                                                 SOFT_LIMIT_MM))
        if out["range_errors"]:
            why.append("%d setpoints rejected" % out["range_errors"])
    out["passed"] = not why
    out["why"] = why


# ---- the campaign ----------------------------------------------------------------------------

def run_campaign(names=None, *, duration_s=DURATION_S, t_event=T_EVENT_S, seed=0, plant="nonideal",
                 progress=None, log=None, powerup="mid"):
    """Run the rows (all by default); returns the JSON-ready dict."""
    from . import fw as fwmod
    names = list(names or ROW_NAMES)
    unknown = [n for n in names if n not in ROW_NAMES]
    if unknown:
        raise ValueError("unknown row(s) %s; rows: %s" % (", ".join(unknown), ", ".join(ROW_NAMES)))
    if not t_event < duration_s:
        raise ValueError("the run (%g s) must last beyond the event at %g s" % (duration_s, t_event))
    rows = [r for r in ROWS if r.name in names]
    need_ref = any(r.expected in ("compensate", "compensate-or-stop") for r in rows)
    if need_ref and rows[0].name != "reference":
        rows.insert(0, ROWS[0])
    fw = fwmod.load()
    bar = None
    if progress is None:
        progress = sys.stderr.isatty()
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=round(duration_s * len(rows), 3), unit="sim s", file=sys.stderr, leave=False)
    out, ref = [], None
    try:
        for r in rows:
            if bar is not None:
                bar.set_description(r.name)
            d = run_row(r, duration_s=duration_s, t_event=t_event, seed=seed, plant=plant, fw=fw, reference=ref,
                        on_progress=bar.update if bar is not None else None, powerup=powerup)
            if r.name == "reference":
                ref = d
            out.append(d)
            if log is not None:
                log("%-20s %s (%.0f s wall)" % (r.name, "pass" if d["passed"] else "FAIL", d["wall_s"]))
    finally:
        if bar is not None:
            bar.close()
    regime = out[0]["regime"] if out else plant
    return {"regime": regime, "powerup": powerup, "scenario": SCENARIO, "seed": seed, "duration_s": duration_s,
            "t_event_s": t_event,
            "bars": {"tilt_max_deg": TILT_MAX_DEG, "end_stop_speed_max_mm_s": END_STOP_SPEED_MM_S,
                     "residual_factor": RESIDUAL_FACTOR, "still_within_s": STILL_WITHIN_S},
            "rows": out, "passed": all(d["passed"] for d in out)}


def _f(v, fmt):
    return "-" if v is None else fmt % v


def format_table(result) -> str:
    head = ("%-20s %-19s %8s %8s %8s %9s %9s %10s %6s %s" % (
        "row", "expected", "exc mm", "exc deg", "v max", "still s", "end stop", "lost/err", "pass", "reaction"))
    lines = ["fault campaign over CAN (lockstep), plant %s, sea %s (other sea where named), seed %d, %g s runs, "
             "fault at %g s" % (result["regime"], result["scenario"], result["seed"], result["duration_s"],
                                result["t_event_s"]), head]
    for d in result["rows"]:
        es = ",".join("%d@%.0f" % (s["leg"], s["speed_mm_s"]) for s in d["end_stop"]) or "no"
        react = d["master_state"] + (" " + d["master_error"][:60] if d["master_error"] else "")
        lines.append("%-20s %-19s %8s %8s %8s %9s %9s %10s %6s %s" % (
            d["name"], d["expected"], _f(d["excursion_mm"], "%.2f"), _f(d["excursion_deg"], "%.3f"),
            _f(d["leg_speed_max_mm_s"], "%.0f"), _f(d["still_braked_after_s"], "%.3f"), es,
            "%d/%d" % (d["frames_lost"], d["error_frames"]), "pass" if d["passed"] else "FAIL", react))
    for d in result["rows"]:
        if not d["passed"]:
            lines.append("FAIL %s: %s" % (d["name"], "; ".join(d["why"])))
    return "\n".join(lines)


# ---- command line (stilldeck-emu campaign) ----------------------------------------------------

def register(subparsers, positive_float, seed_type):
    p = subparsers.add_parser(
        "campaign", help="fault-injection campaign over CAN (issue 10)",
        description="Inject one fault per row into a lockstep HIL run over the emulated CAN bus and judge the "
        "reaction: the top's excursion from its commanded pose, leg speeds, time to still and braked, end-stop "
        "contacts, frames lost. Exit status 1 if any row fails. Rows: " + ", ".join(ROW_NAMES) + ".")
    p.add_argument("--rows", type=_row_list, default=None, metavar="NAME,...",
                   help="rows to run (default all; the reference row runs first whenever a row is judged "
                   "against it)")
    p.add_argument("--duration", type=positive_float, default=None, metavar="S",
                   help="simulated time per row, s (default %g; --short: %g); the fault starts at %g s"
                   % (DURATION_S, SHORT_DURATION_S, T_EVENT_S))
    p.add_argument("--seed", type=seed_type, default=0, help="random seed (sea, plant, injected losses); default 0")
    p.add_argument("--plant", choices=("nonideal", "ideal"), default="nonideal",
                   help="plant regime (default nonideal: brakes, commissioning; legs at mid-stroke at power-up; "
                   "ideal has no brakes, so no stop can end braked there)")
    p.add_argument("--powerup", choices=POWERUPS, default="mid",
                   help="mid (default): every leg at mid-stroke at power-up (the drives are not homed); random: "
                   "the full non-ideal plant, the legs wherever they stood, commissioned and homed over CAN in "
                   "the pre-roll (about two minutes of simulated time per row)")
    p.add_argument("--short", action="store_true",
                   help=("the short form of make test: rows %s, %g s each" % (",".join(SHORT_ROWS), SHORT_DURATION_S)
                         ).replace("%", "%%"))
    p.add_argument("--json", action="store_true", help='print {"rows": [{"name", "expected", "passed", ...}]}')
    p.set_defaults(func=cmd_campaign)
    return p


def _row_list(text):
    import argparse
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in ROW_NAMES]
    if not names or bad:
        raise argparse.ArgumentTypeError("unknown row(s) %s; rows: %s" % (", ".join(bad) or repr(text),
                                                                          ", ".join(ROW_NAMES)))
    return names


def cmd_campaign(args):
    import json
    names = args.rows or (list(SHORT_ROWS) if args.short else None)
    duration = args.duration or (SHORT_DURATION_S if args.short else DURATION_S)
    if not duration > T_EVENT_S:
        print("stilldeck-emu: error: --duration must exceed the fault's start at %g s, got %g" % (T_EVENT_S, duration),
              file=sys.stderr)
        return 2
    log = None if sys.stderr.isatty() else (lambda m: print(m, file=sys.stderr, flush=True))
    result = run_campaign(names, duration_s=duration, seed=args.seed, plant=args.plant, log=log,
                          powerup=args.powerup)
    result["command"] = "stilldeck-emu campaign" + (" --short" if args.short else "") + (
        " --rows " + ",".join(args.rows) if args.rows else "") + (
        " --duration %g" % args.duration if args.duration else "") + (" --seed %d" % args.seed if args.seed else "") + (
        " --powerup %s" % args.powerup if args.powerup != "mid" else "")
    if args.json:
        print(json.dumps(result))
    else:
        print(format_table(result))
    return 0 if result["passed"] else 1


def format_markdown(result) -> str:
    """The tables of docs/reliability.md (python -m stilldeck_emu.campaign FILE.json):
    the figures, then the reaction each row saw."""
    lines = ["| row | expected | excursion mm / deg (before the event) | residual heave mm / roll / pitch deg "
             "| leg speed max mm/s | reaction after s | still + braked after s | end stop | lost / error frames "
             "| pass |", "|---|---|---|---|---|---|---|---|---|---|"]
    for d in result["rows"]:
        es = ", ".join("leg %d at %.1f mm/s" % (s["leg"], s["speed_mm_s"]) for s in d["end_stop"]) or "no"
        exp = d["expected"] + (" (T %g s)" % d["within_s"] if "within_s" in d else "")
        exc = "-" if d["excursion_mm"] is None else "%.2f / %.3f (%.2f / %.3f)" % (
            d["excursion_mm"], d["excursion_deg"], d["excursion_before_mm"] or 0, d["excursion_before_deg"] or 0)
        r = d.get("residual") or {}
        res = "-" if not r else "%.3g / %.3g / %.3g" % (r["heave_mm"], r["roll_deg"], r["pitch_deg"])
        lines.append("| %s | %s | %s | %s | %s | %s | %s | %s | %s / %s | %s |" % (
            d["name"], exp, exc, res, _f(d["leg_speed_max_mm_s"], "%.0f"), _f(d.get("reaction_after_s"), "%.3f"),
            _f(d["still_braked_after_s"], "%.3f"), es, d["frames_lost"], d["error_frames"],
            "pass" if d["passed"] else "**FAIL**"))
    lines += ["", "| row | fault | master at the end | drives at the end | EMCY seen by the master |", "|---|---|---|---|---|"]
    for d in result["rows"]:
        react = d["master_state"] or "-"
        if d.get("master_error"):
            react += ": " + d["master_error"]
        states = sorted(set((d.get("drive_states") or {}).values()))
        drv = ", ".join("%s: %s" % (st, ",".join(n for n, v in sorted(d["drive_states"].items()) if v == st))
                        for st in states)
        if d.get("drive_faults"):
            drv += "; faults " + ", ".join("%s %s" % (k, "+".join(v)) for k, v in d["drive_faults"].items())
        lines.append("| %s | %s | %s | %s | %s |" % (d["name"], d["fault"], react, drv,
                                                     " ".join(d.get("emcy_seen") or []) or "-"))
    return "\n".join(lines)


if __name__ == "__main__":
    import json as _json
    with open(sys.argv[1]) as _f_in:
        print(format_markdown(_json.load(_f_in)))
