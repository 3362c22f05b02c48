"""Commissioning of the leg drives over CANopen SDO (``stilldeck commission``):
per drive in turn, the enable sequence (current-sensor calibration, rotor
alignment, brake release: CiA 402 transitions to Operation Enabled), CiA 402
homing (0x6060 = 6, method 0x6098), the identified offsets and the homing
result, optionally the parameter store (0x1010:1 "save"); docs/commissioning.md.

The sequence is written against a small link (``read``, ``write``, ``sleep``,
``now``): :class:`ConnLink` is the host tool's python-canopen connection in
real time; the emulator's lockstep run (stilldeck_emu.via_can) gives it a link
on its emulated bus in simulated time, so the same code commissions both.

Safety: a drive is moved only while this code watches it (homing is bounded
by the drive itself: search distance, edge and index windows). On any
failure, Ctrl-C or SIGTERM the drive being commissioned gets a quick stop
(the drive's synchronised stop, then brake, then power off) and a disable
voltage; the result says whether its power stage was seen off and its brake
closed. The other drives are never enabled meanwhile: their brakes hold."""
from __future__ import annotations

import time

from . import cia402
from .cmd_drive import fault_text
from .errors import NodeFault, NoNode, SdoAbort, StillDeckError

SAVE_SIGNATURE = 0x65766173           # "save" (CiA 301 0x1010)
SWITCH_EDGE_UM = -90_000              # the leg's home cam: active below -90 mm of stroke
SWITCH_METHODS = (5, 6, 21, 22)       # methods homing on the switch edge
NO_MOTION_METHODS = (35, 37)

# sd_cm_err_t (firmware/core/drive_api.h, 0x2011:7)
CM_ERRORS = {0: "none", 1: "phase A current-sensor zero out of the window (0x2012:3)",
             2: "phase B current-sensor zero out of the window (0x2012:3)",
             3: "encoder counts backwards (direction wrong)",
             4: "encoder counts per electrical turn wrong (CPR or pole pairs)",
             5: "rotor did not move at the alignment (brake not released or blocked)",
             6: "holding current above 70 % of the alignment current (raise 0x2011:3)",
             7: "index came back at another count (encoder slipped or miscounts)",
             8: "home switch not found within the search distance",
             9: "no index pulse within 1.5 turns after the switch edge",
             10: "homing method 0x6098 not supported",
             11: "encoder implausible: the back-EMF disagrees with its speed (frozen or slipping counter)",
             12: "encoder implausible: the counts jumped (0x2017:3)",
             13: "index came back more turns away than index pulses were seen"}

class ConnLink:
    """The host tool's connection (python-canopen SDO) in real time."""

    def __init__(self, conn):
        self.conn = conn

    def read(self, node, index, sub, fmt):
        return self.conn.read_int(node, index, sub, fmt)

    def write(self, node, index, sub, fmt, value):
        self.conn.write_int(node, index, sub, fmt, value)

    @staticmethod
    def sleep(s):
        time.sleep(s)

    @staticmethod
    def now():
        return time.monotonic()


class StepFailed(StillDeckError):
    """A commissioning step failed on one drive (the message names it)."""

    def __init__(self, message, exit_code=1, kind="error"):
        super().__init__(message)
        self.exit_code, self.kind = exit_code, kind


class Commissioner:
    """Commission drives one after the other through ``link``.

    home_method: 0x6098 to write first (None: the drive's own); home_offset:
    "auto" (0x607C = switch edge + the learnt edge-to-index distance, so the
    position actual value is the stroke from mid-stroke; switch methods
    only), "keep", or a value in um; save: 0x1010 "save" after a drive passed."""

    POLL_S = 0.02

    def __init__(self, link, *, home_method=None, home_offset="auto", switch_edge_um=SWITCH_EDGE_UM, save=False,
                 enable_timeout_s=10.0, log=None):
        self.link = link
        self.home_method = home_method
        self.home_offset = home_offset
        self.switch_edge_um = switch_edge_um
        self.save = save
        self.enable_timeout_s = enable_timeout_s
        self.log = log or (lambda msg: None)

    # ---- small helpers --------------------------------------------------------
    def _sw(self, n):
        return self.link.read(n, 0x6041, 0, "<H")

    def _cw(self, n, cw):
        self.link.write(n, 0x6040, 0, "<H", cw)

    def _detail(self, n):
        """Fault bits, EMCY (0x603F) and cm_error of node n, as text (what can be read)."""
        parts = []
        for what, index, sub, fmt in (("faults", 0x2006, 1, "<I"), ("EMCY", 0x603F, 0, "<H"),
                                      ("cm_error", 0x2011, 7, "<B")):
            try:
                v = self.link.read(n, index, sub, fmt)
            except (SdoAbort, NoNode):
                continue
            if what == "faults":
                parts.append(f"faults {fault_text(v)} (0x{v:X})")
            elif what == "EMCY":
                parts.append(f"EMCY 0x{v:04X}")
            else:
                parts.append(f"cm_error {v} ({CM_ERRORS.get(v, 'unknown')})")
        return ", ".join(parts) or "no details readable"

    def _fault(self, n, step):
        return StepFailed(f"node {n}: {step} failed: {self._detail(n)}", NodeFault.exit_code, NodeFault.kind)

    def _wait(self, n, done, timeout_s, step):
        """Poll the statusword until done(sw) is true; FAULT or the timeout fail the step."""
        return self._wait_all([n], done, timeout_s, step)[n]

    def _wait_all(self, nodes, done, timeout_s, step, failed=None):
        """_wait for several drives moving together: every pass reads every
        drive still pending, so a fault (or failed(sw), e.g. a homing error) on
        any of them fails the step at once, not after the drives before it have
        finished. Returns {node: sw}."""
        deadline = self.link.now() + timeout_s
        pending, sws = list(nodes), {}
        while True:
            for n in list(pending):
                sw = sws[n] = self._sw(n)
                if cia402.state_of(sw) in ("FAULT", "FAULT REACTION ACTIVE") or (failed and failed(sw)):
                    raise self._fault(n, step)
                if done(sw):
                    pending.remove(n)
            if not pending:
                return sws
            if self.link.now() > deadline:
                n = pending[0]
                raise StepFailed(f"node {n}: {step} not finished within {timeout_s:g} s "
                                 f"(statusword 0x{sws[n]:04X}, {cia402.describe(sws[n])}; {self._detail(n)})")
            self.link.sleep(self.POLL_S)

    # ---- one drive --------------------------------------------------------------
    def commission(self, n) -> dict:
        """Commission node n; returns its result. Raises StillDeckError (the
        drive stopped, braked and off, nothing stored) when a step fails."""
        t0 = self.link.now()
        res = {"node": n, "ok": False, "error": None, "fault_reset": False, "elec_offset_counts": None,
               "iq_hold_ma": None, "current_zero_a_counts": None, "current_zero_b_counts": None,
               "enable_s": None, "home_method": None, "home_offset_um": None, "home_count": None,
               "home_dist_um": None, "home_index_dist_um": None, "homings": 0, "home_count_repeat": None,
               "position_um": None, "saved": False, "stopped_safe": None, "duration_s": None}
        moved = False
        try:
            sw = self._sw(n)
            state = cia402.state_of(sw)
            if state in ("OPERATION ENABLED", "QUICK STOP ACTIVE"):
                raise StepFailed(f"node {n} is {state}: another master may be running it; switch it off first "
                                 f"(`stilldeck state {n} ready`)")
            if state in ("FAULT", "FAULT REACTION ACTIVE"):
                self.log(f"node {n}: in FAULT ({self._detail(n)}): fault reset")
                self._cw(n, 0)
                self._cw(n, cia402.CW_FAULT_RESET)
                res["fault_reset"] = True
                self.link.sleep(0.05)
                if cia402.state_of(self._sw(n)) in ("FAULT", "FAULT REACTION ACTIVE"):
                    raise self._fault(n, "fault reset")
            mode_before = self.link.read(n, 0x6060, 0, "<b")
            self.link.write(n, 0x6060, 0, "<b", 6)
            if self.home_method is not None:
                self.link.write(n, 0x6098, 0, "<b", self.home_method)
            method = self.link.read(n, 0x6098, 0, "<b")
            res["home_method"] = method
            self.link.write(n, 0x2011, 6, "<B", 1)          # identify the rotor offset at this enable
            # enable: calibration, alignment, brake release (the drive reports
            # Operation Enabled once motion is allowed)
            moved = True
            t_en = self.link.now()
            for cw in cia402.plan(cia402.state_of(self._sw(n)), "OPERATION ENABLED"):
                self._cw(n, cw)
            self._wait(n, lambda s: cia402.state_of(s) == "OPERATION ENABLED", self.enable_timeout_s,
                       "enable (current-sensor calibration, rotor alignment, brake release)")
            res["enable_s"] = round(self.link.now() - t_en, 3)
            if not self.link.read(n, 0x2011, 5, "<B"):
                raise StepFailed(f"node {n}: enabled but the rotor offset is not known (0x2011:5 = 0)")
            res["elec_offset_counts"] = self.link.read(n, 0x2011, 1, "<i")
            res["iq_hold_ma"] = self.link.read(n, 0x2011, 8, "<i")
            res["current_zero_a_counts"] = self.link.read(n, 0x2012, 1, "<i") / 16.0
            res["current_zero_b_counts"] = self.link.read(n, 0x2012, 2, "<i") / 16.0
            self.log(f"node {n}: enabled in {res['enable_s']:.2f} s, rotor offset {res['elec_offset_counts']} counts, "
                     f"current zeros {res['current_zero_a_counts']:+.2f} / {res['current_zero_b_counts']:+.2f} counts")
            if self.link.read(n, 0x6061, 0, "<b") != 6:
                raise StepFailed(f"node {n}: mode of operation display 0x6061 is not homing (6)")
            first = self._home(n, method, res)
            want = self._wanted_offset(n, method)
            if want is not None and want != self.link.read(n, 0x607C, 0, "<i"):
                # 0x607C applies at the next homing: home again (also the repeatability check)
                self.link.write(n, 0x607C, 0, "<i", want)
                second = self._home(n, method, res)
                res["home_count_repeat"] = _count_diff(second, first)
            res["home_offset_um"] = self.link.read(n, 0x607C, 0, "<i")
            res["position_um"] = self.link.read(n, 0x6064, 0, "<i")
            # done: brake, power off (Shutdown: Ready to Switch On), mode as before
            self._cw(n, cia402.CW_SHUTDOWN)
            self._wait(n, lambda s: cia402.state_of(s) == "READY TO SWITCH ON", 2.0, "switch off")
            res["stopped_safe"] = self._wait_power_off(n, 1.0)
            moved = False
            self.link.write(n, 0x6060, 0, "<b", mode_before)
            if self.save:
                self.link.write(n, 0x1010, 1, "<I", SAVE_SIGNATURE)
                res["saved"] = True
            res["ok"] = True
            self.log(f"node {n}: homed (method {method}) at {res['position_um']} um, home index count "
                     f"{res['home_count']}" + (" , parameters stored" if res["saved"] else ""))
        except BaseException as e:
            if moved:
                res["stopped_safe"] = self._stop(n)
            if isinstance(e, StillDeckError):
                res["error"] = str(e) + ("; nothing stored, power stage off and brake closed" if res["stopped_safe"]
                                         else "; nothing stored" + ("" if not moved else
                                                                    ", power stage off NOT confirmed"))
                e.args = (res["error"],)
            raise
        finally:
            res["duration_s"] = round(self.link.now() - t0, 3)
            self.result = res
        return res

    def _home(self, n, method, res):
        """One homing (controlword bit 4 rising); returns the home index count."""
        self._cw(n, cia402.CW_ENABLE_OPERATION)
        self._cw(n, cia402.CW_ENABLE_OPERATION | 0x10)
        sw = self._sw(n)
        if method not in NO_MOTION_METHODS and (sw & 0x3400) != 0 and not sw & 0x2000:
            raise StepFailed(f"node {n}: homing did not start (statusword 0x{sw:04X})")
        v = max(1, min(self.link.read(n, 0x6099, 1, "<I"), self.link.read(n, 0x6099, 2, "<I")))
        # the drive bounds its own search: the travel + 20 mm at the switch
        # speed, 30 mm to the edge and 1.5 turns to the index at the zero speed
        fast = max(1, self.link.read(n, 0x6099, 1, "<I"))
        timeout = 2 * (220_000 / fast + 60_000 / v) + 5.0
        sw = self._wait(n, lambda s: bool(s & 0x2000) or (s & 0x1400) == 0x1400, timeout, f"homing (method {method})")
        if sw & 0x2000:
            raise self._fault(n, f"homing (method {method})")
        res["homings"] += 1
        res["home_count"] = self.link.read(n, 0x2014, 3, "<I")
        res["home_dist_um"] = self.link.read(n, 0x2014, 4, "<i")
        res["home_index_dist_um"] = self.link.read(n, 0x2014, 2, "<i")
        self._cw(n, cia402.CW_ENABLE_OPERATION)          # bit 4 low again
        return res["home_count"]

    def _wanted_offset(self, n, method):
        if self.home_offset == "keep":
            return None
        if self.home_offset != "auto":
            return int(self.home_offset)
        if method not in SWITCH_METHODS:
            return None
        dist = self.link.read(n, 0x2014, 2, "<i") if method in (5, 6) else 0
        return self.switch_edge_um + dist

    def _power_off_seen(self, n):
        """0x2013:4: coil off (bit 0) and power stage off (bit 1)."""
        try:
            return self.link.read(n, 0x2013, 4, "<B") & 0x03 == 0
        except (SdoAbort, NoNode):
            return False

    def _stop(self, n):
        """After a failure: quick stop (stop, brake, off), then disable voltage;
        True once the power stage is seen off with the brake closed."""
        try:
            state = cia402.state_of(self._sw(n))
            if state in ("OPERATION ENABLED", "SWITCHED ON", "READY TO SWITCH ON"):
                self._cw(n, cia402.CW_QUICK_STOP)
            deadline = self.link.now() + 2.0
            while self.link.now() < deadline:
                state = cia402.state_of(self._sw(n))
                if state not in ("OPERATION ENABLED", "QUICK STOP ACTIVE", "FAULT REACTION ACTIVE"):
                    break
                self.link.sleep(self.POLL_S)
            if state != "FAULT":
                self._cw(n, cia402.CW_DISABLE_VOLTAGE)
            return self._wait_power_off(n, 1.0)
        except (StillDeckError, OSError):
            return False

    def _wait_power_off(self, n, timeout_s):
        deadline = self.link.now() + timeout_s
        while not self._power_off_seen(n):
            if self.link.now() > deadline:
                return False
            self.link.sleep(self.POLL_S)
        return True


def _count_diff(a, b):
    """Signed difference of two 32-bit encoder counts."""
    d = (a - b) & 0xFFFFFFFF
    return d - (1 << 32) if d >= 1 << 31 else d


RETURN_SPEED_UM_S = 20_000            # home_all: mean speed of the move to mid-stroke (the slowest leg's)


def home_all(link, nodes, *, switch_edge_um=SWITCH_EDGE_UM, return_speed_um_s=RETURN_SPEED_UM_S,
             enable_timeout_s=10.0, log=None) -> dict:
    """Home the drives ``nodes`` together, as a platform homes (every leg at
    once, slowly, retracting onto its home switch; one drive at a time is what
    ``commission`` does, for the offsets): CiA 402 homing (0x6060 = 6) with each
    drive's method 0x6098; for the switch methods the home offset 0x607C =
    switch edge + the learnt edge-to-index distance (0x2014:2), applied by a
    second homing (which also checks the index comes back at its count); then
    every leg to mid-stroke in profile position (0x6060 = 1, 0x6081 per leg so
    they all arrive together); then Shutdown (brakes closed, power off) and
    CSP (0x6060 = 8) selected. A drive that faults or does not finish: quick
    stop on every node, StepFailed naming it. Returns a dict (per node: method,
    home offset, home count repeat, position; the duration)."""
    log = log or (lambda msg: None)
    c = Commissioner(link, home_offset="auto", switch_edge_um=switch_edge_um, enable_timeout_s=enable_timeout_s)
    t0 = link.now()
    out = {n: {"node": n, "home_method": None, "home_offset_um": None, "home_count": None,
               "home_count_repeat": None, "position_um": None} for n in nodes}
    moved = []

    def wait_all(done, timeout_s, step):
        c._wait_all(nodes, done, timeout_s - (link.now() - t_step), step)

    def home(step):
        for n in nodes:
            c._cw(n, cia402.CW_ENABLE_OPERATION)
        for n in nodes:
            c._cw(n, cia402.CW_ENABLE_OPERATION | 0x10)
        fast = min(max(1, link.read(n, 0x6099, 1, "<I")) for n in nodes)
        slow = min(max(1, link.read(n, 0x6099, 2, "<I")) for n in nodes)
        timeout = 2 * (220_000 / fast + 60_000 / slow) + 5.0
        c._wait_all(nodes, lambda s: (s & 0x1400) == 0x1400, timeout - (link.now() - t_h), step,
                    failed=lambda s: bool(s & 0x2000))
        counts = {n: link.read(n, 0x2014, 3, "<I") for n in nodes}
        for n in nodes:
            c._cw(n, cia402.CW_ENABLE_OPERATION)
        return counts

    try:
        for n in nodes:
            state = cia402.state_of(c._sw(n))
            if state not in ("SWITCH ON DISABLED", "READY TO SWITCH ON", "SWITCHED ON"):
                raise StepFailed(f"node {n} is {state}: switch it off (or reset its fault) before homing "
                                 f"(`stilldeck state {n} ready`, `stilldeck faults -n {n} --reset`)")
        for n in nodes:
            link.write(n, 0x6060, 0, "<b", 6)
            out[n]["home_method"] = link.read(n, 0x6098, 0, "<b")
        moved = list(nodes)
        for n in nodes:
            for cw in cia402.plan(cia402.state_of(c._sw(n)), "OPERATION ENABLED"):
                c._cw(n, cw)
        t_step = link.now()
        wait_all(lambda s: cia402.state_of(s) == "OPERATION ENABLED", enable_timeout_s,
                 "enable (current-sensor calibration, rotor alignment, brake release)")
        log(f"nodes {list(nodes)} enabled; homing together")
        t_h = link.now()
        first = home("homing")
        again = False
        for n in nodes:
            want = c._wanted_offset(n, out[n]["home_method"])
            if want is not None and want != link.read(n, 0x607C, 0, "<i"):
                link.write(n, 0x607C, 0, "<i", want)
                again = True
        if again:
            t_h = link.now()
            second = home("homing with the home offset")
            for n in nodes:
                out[n]["home_count_repeat"] = _count_diff(second[n], first[n])
            first = second
        pos = {}
        for n in nodes:
            out[n]["home_count"] = first[n]
            out[n]["home_offset_um"] = link.read(n, 0x607C, 0, "<i")
            pos[n] = link.read(n, 0x6064, 0, "<i")
        # every leg to mid-stroke, all arriving together (profile position, straight lines)
        span = max(abs(p) for p in pos.values())
        if span > 0:
            dur = span / return_speed_um_s
            for n in nodes:
                link.write(n, 0x6060, 0, "<b", 1)
                link.write(n, 0x6081, 0, "<I", max(1, int(round(abs(pos[n]) / dur))))
                link.write(n, 0x607A, 0, "<i", 0)
            for n in nodes:
                c._cw(n, cia402.CW_ENABLE_OPERATION | 0x10)
            t_step = link.now()
            wait_all(lambda s: bool(s & 0x0400) and not s & 0x2000, dur + 5.0, "move to mid-stroke")
            for n in nodes:
                c._cw(n, cia402.CW_ENABLE_OPERATION)
        for n in nodes:
            out[n]["position_um"] = link.read(n, 0x6064, 0, "<i")
            c._cw(n, cia402.CW_SHUTDOWN)
        t_step = link.now()
        wait_all(lambda s: cia402.state_of(s) == "READY TO SWITCH ON", 2.0, "switch off")
        for n in nodes:
            c._wait_power_off(n, 1.0)
            link.write(n, 0x6060, 0, "<b", 8)
        moved = []
        log(f"nodes {list(nodes)} homed and at mid-stroke, brakes closed")
    except BaseException:
        for n in moved:
            c._stop(n)
        raise
    return {"nodes": list(out.values()), "duration_s": round(link.now() - t0, 3)}


def commission_all(link, nodes, **kw):
    """Commission ``nodes`` in turn; returns (results, first error or None).
    A failed drive does not stop the others (each is commissioned alone, the
    others' brakes hold); Ctrl-C / SIGTERM stops at once."""
    c = Commissioner(link, **kw)
    results, first = [], None
    for n in nodes:
        try:
            results.append(c.commission(n))
        except StillDeckError as e:
            results.append(c.result)
            first = first or e
    return results, first


def check_homed(link, nodes):
    """Refuse to compensate with a drive whose position is not referenced
    (0x2014:1 = 0: an incremental encoder after power-up, not homed yet): the
    compensation command never moves legs onto their home switches unannounced.
    Drives that do not answer are left to the master (it reports them)."""
    bad = []
    for n in nodes:
        try:
            if not link.read(n, 0x2014, 1, "<B"):
                bad.append(n)
        except SdoAbort:
            continue
        except NoNode:            # the master names the missing drives (one SDO timeout, not one per node)
            break
    if bad:
        ns = ",".join(map(str, bad))
        raise StepFailed(f"node(s) {ns} not homed (0x2014:1 = 0: the position is not referenced since power-up); "
                         f"home first: `stilldeck home -n {ns}` (every leg together onto its home switch, 90 mm "
                         f"retracted, then to mid-stroke) or `stilldeck commission -n {ns}`",
                         NodeFault.exit_code, NodeFault.kind)


def cmd_home(args, conn):
    import sys

    from .output import emit

    def log(msg):
        if not args.json:
            print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)

    out = home_all(ConnLink(conn), args.nodes, switch_edge_um=int(round(args.switch_edge_mm * 1000)),
                   return_speed_um_s=int(round(args.return_speed_mm_s * 1000)),
                   enable_timeout_s=args.enable_timeout, log=log)
    emit(args, out, "\n".join(
        f"node {r['node']}: homed (method {r['home_method']}, offset {r['home_offset_um']} um"
        + (f", index repeat {r['home_count_repeat']:+d}" if r["home_count_repeat"] is not None else "")
        + f"), at {r['position_um']} um, brake closed" for r in out["nodes"]))


# ---- the command -------------------------------------------------------------------

def home_offset_arg(text):
    """argparse type of --home-offset: auto, keep or um (-10000000..10000000)."""
    from .argtypes import number
    if text in ("auto", "keep"):
        return text
    return number(int, -10_000_000, 10_000_000, what="auto, keep or um -10000000..10000000")(text)


home_offset_arg.__name__ = "home offset"


def cmd_commission(args, conn):
    import sys

    from .output import emit

    def log(msg):
        if not args.json:
            print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)

    t0 = time.monotonic()
    results, err = commission_all(ConnLink(conn), args.nodes, home_method=args.home_method,
                                  home_offset=args.home_offset, switch_edge_um=int(round(args.switch_edge_mm * 1000)),
                                  save=args.save, enable_timeout_s=args.enable_timeout, log=log)
    out = {"nodes": results, "ok": err is None, "saved": all(r["saved"] for r in results),
           "duration_s": round(time.monotonic() - t0, 3)}
    lines = []
    for r in results:
        if r["ok"]:
            lines.append(f"node {r['node']}: ok in {r['duration_s']:.1f} s: rotor offset {r['elec_offset_counts']} "
                         f"counts (holding {r['iq_hold_ma']} mA), current zeros {r['current_zero_a_counts']:+.2f} / "
                         f"{r['current_zero_b_counts']:+.2f} counts, homed (method {r['home_method']}, "
                         f"{r['homings']} homing(s)) at {r['position_um']} um, home index count {r['home_count']}"
                         + (f" (repeat {r['home_count_repeat']:+d})" if r["home_count_repeat"] is not None else "")
                         + ("; stored" if r["saved"] else ""))
        else:
            lines.append(f"node {r['node']}: FAILED: {r['error']}")
    emit(args, out, "\n".join(lines))
    if err is not None:
        failed = [r["node"] for r in results if not r["ok"]]
        msg = str(err) if len(failed) == 1 else f"{len(failed)} drives failed (nodes {failed}); first: {err}"
        e = StepFailed(msg, err.exit_code, err.kind)
        raise e
