"""Float64 reference of the whole drive (firmware/core/drive.c): the same
scheduling (position, then speed, then current on their ticks), the same
conversions and limits, in SI floats. It reads the same sensor counts as the
firmware (so the only difference between the two is arithmetic precision).

Not mirrored: the power-stage sequence (seq.c: current-sensor calibration,
alignment, brake, fault reaction) and homing. The reference is enabled at
once, with the current zeros at 2048 counts; compare it with a firmware drive
that has finished its enable sequence on a sensor that reads 2048 at zero
current (reference/loop.py does), configured for a plant needing no
commissioning (fw.ideal_plant_config)."""
from __future__ import annotations

import math
from dataclasses import dataclass

from .control import BPPID, FF, FOC, PID, Speed, Traj, clamp

TWO_PI = 2.0 * math.pi
FAULT_OVERCURRENT, FAULT_OVERSPEED, FAULT_STROKE, FAULT_FOLLOWING = 1, 2, 4, 8
FAULT_VBUS_OVER, FAULT_VBUS_UNDER = 16, 32


@dataclass
class RefConfig:
    """SI mirror of sd_drive_config_t (defaults = sd_drive_default_config)."""
    current_loop_hz: int = 20000
    speed_div: int = 4
    pos_div: int = 20
    pole_pairs: int = 5
    encoder_cpr: int = 16384
    elec_offset_counts: int = 0
    i_fullscale: float = 20.0          # A
    vbus_fullscale: float = 450.0      # V
    screw_lead: float = 0.010          # m
    reduction: float = 1.5
    i_limit: float = 15.0
    iq_max: float = 10.0
    speed_limit: float = 250.0         # rad/s
    speed_max: float = 240.0
    stroke_min_um: float = -98000
    stroke_max_um: float = 98000
    following_window_um: float = 20000
    following_time: float = 0.1        # s
    vbus_min: float = 200.0
    vbus_max: float = 400.0
    cur_kp: float = 3603030 / 65536
    cur_ki: float = 749430195 / 65536
    spd_kp: float = 4688 / 65536
    spd_ki: float = 736384 / 65536
    posctrl: int = 0
    pid_kp: float = 225.0
    pid_ki: float = 37.5
    pid_kd: float = 7.5
    bp_eta: float = 6554 / 65536
    bp_alpha: float = 19661 / 65536
    bp_kp_scale: float = 337.5
    bp_ki_scale: float = 56.25
    bp_kd_scale: float = 7.5
    bp_seed: int = 1
    pid_d_filter: float = 0.020        # s
    bp_grad: int = 0                   # 0 consistent, 1 paper
    bp_sign: int = 0                   # 0 known +1, 1 paper sgn(dy du)
    ff_vel: float = 0.0                # fraction of the reference slope
    ff_acc: float = 0.0                # A per rad/s^2
    ff_filter: float = 0.005           # s

    @classmethod
    def from_fw(cls, c) -> "RefConfig":
        """From a cffi sd_drive_config_t (integer units) to SI floats."""
        q = 65536.0
        return cls(
            current_loop_hz=c.current_loop_hz, speed_div=c.speed_div, pos_div=c.pos_div,
            pole_pairs=c.pole_pairs, encoder_cpr=c.encoder_cpr, elec_offset_counts=c.elec_offset_counts,
            i_fullscale=c.i_fullscale_ma / 1e3, vbus_fullscale=c.vbus_fullscale_mv / 1e3,
            screw_lead=c.screw_lead_um / 1e6, reduction=c.reduction_x1000 / 1e3,
            i_limit=c.i_limit_ma / 1e3, iq_max=c.iq_max_ma / 1e3,
            speed_limit=c.speed_limit_mrad_s / 1e3, speed_max=c.speed_max_mrad_s / 1e3,
            stroke_min_um=c.stroke_min_um, stroke_max_um=c.stroke_max_um,
            following_window_um=c.following_window_um, following_time=c.following_time_us / 1e6,
            vbus_min=c.vbus_min_mv / 1e3, vbus_max=c.vbus_max_mv / 1e3,
            cur_kp=c.cur_kp_q16 / q, cur_ki=c.cur_ki_q16 / q, spd_kp=c.spd_kp_q16 / q, spd_ki=c.spd_ki_q16 / q,
            posctrl=c.posctrl, pid_kp=c.pid_kp_q16 / q, pid_ki=c.pid_ki_q16 / q, pid_kd=c.pid_kd_q16 / q,
            bp_eta=c.bp_eta_q16 / q, bp_alpha=c.bp_alpha_q16 / q, bp_kp_scale=c.bp_kp_scale_q16 / q,
            bp_ki_scale=c.bp_ki_scale_q16 / q, bp_kd_scale=c.bp_kd_scale_q16 / q, bp_seed=c.bp_seed,
            pid_d_filter=c.pid_d_filter_us / 1e6, bp_grad=c.bp_grad, bp_sign=c.bp_sign,
            ff_vel=c.ff_vel_q16 / q, ff_acc=c.ff_acc_q16 / q / 1e3, ff_filter=c.ff_filter_us / 1e6)


class DriveRef:
    def __init__(self, cfg: RefConfig | None = None):
        self.c = c = cfg or RefConfig()
        hz = c.current_loop_hz
        self.dt = round(1e6 / hz) / 1e6
        self.speed_dt = round(c.speed_div * 1e6 / hz) / 1e6
        self.pos_dt = round(c.pos_div * 1e6 / hz) / 1e6
        self.m_per_rad = c.screw_lead / (TWO_PI * c.reduction)
        self.foc = FOC(c.cur_kp, c.cur_ki, self.dt)
        self.spd = Speed(c.spd_kp, c.spd_ki, self.speed_dt)
        self.pid = PID(c.pid_kp, c.pid_ki, c.pid_kd, self.pos_dt, c.pid_d_filter)
        self.bp = BPPID((c.bp_kp_scale, c.bp_ki_scale, c.bp_kd_scale), c.bp_eta, c.bp_alpha,
                        c.bp_seed, self.pos_dt, c.pid_d_filter, grad=c.bp_grad, sign=c.bp_sign)
        self.ff = FF(c.ff_vel, c.ff_acc, self.pos_dt, c.ff_filter)
        self.traj = Traj(self.pos_dt)
        self.posctrl = c.posctrl
        self.velocity_mode = False
        self.enabled = False
        self.faults = 0
        self.speed_cnt = self.pos_cnt = 0
        self.pos_counts = 0
        self.pos_at_speed = 0
        self.speed_act = self.speed_ref = self.iq_ref = 0.0
        self.ia = self.ib = self.vbus = 0.0
        self.pos_act_um = self.pos_ref_um = 0.0
        self.theta_e = 0.0
        self.follow_t = 0.0
        self.ticks = 0

    # --- conversions ----------------------------------------------------------
    def counts_to_um(self, counts):
        return counts * TWO_PI / self.c.encoder_cpr * self.m_per_rad * 1e6

    def um_to_rad(self, um):
        return um * 1e-6 / self.m_per_rad

    # --- API mirror -----------------------------------------------------------
    def enable(self, on=True):
        if not on:
            self.enabled = False
            self.traj.qs = False
            return True
        if self.faults:
            return False
        if not self.enabled:
            self.foc.reset(); self.spd.reset(); self.pid.reset(); self.bp.restart(0.0); self.ff.reset()
            self.follow_t = 0.0
            self.speed_ref = self.iq_ref = 0.0
            self.pos_act_um = self.counts_to_um(self.pos_counts)
            self.traj.hold(self.pos_act_um)
            self.pos_ref_um = self.pos_act_um
            self.enabled = True
        return True

    def set_position_um(self, target_um, ff_um_s=0, interp_us=0):
        if not (self.c.stroke_min_um <= target_um <= self.c.stroke_max_um):
            raise ValueError("setpoint outside the soft limits")
        self.traj.set_position(target_um, ff_um_s, interp_us)

    def _latch(self, bits):
        if bits:
            self.faults |= bits
            self.enabled = False

    # --- one current-loop tick -------------------------------------------------
    def tick(self, adc_ia, adc_ib, adc_vbus, enc):
        c = self.c
        self.ticks += 1
        raw = enc & 0xFFFFFFFF
        self.pos_counts = raw - (1 << 32) if raw >= (1 << 31) else raw
        mech = (self.pos_counts - c.elec_offset_counts) % c.encoder_cpr
        self.theta_e = (c.pole_pairs * mech / c.encoder_cpr % 1.0) * TWO_PI
        self.ia = (adc_ia - 2048) * c.i_fullscale / 2048
        self.ib = (adc_ib - 2048) * c.i_fullscale / 2048
        ic = -self.ia - self.ib
        self.vbus = adc_vbus * c.vbus_fullscale / 4096
        if self.enabled:
            if max(abs(self.ia), abs(self.ib), abs(ic)) > c.i_limit:
                self._latch(FAULT_OVERCURRENT)
            if self.vbus < c.vbus_min:
                self._latch(FAULT_VBUS_UNDER)
            elif self.vbus > c.vbus_max:
                self._latch(FAULT_VBUS_OVER)
        self.pos_cnt += 1
        if self.pos_cnt >= c.pos_div:
            self.pos_cnt = 0
            self._position_tick()
        self.speed_cnt += 1
        if self.speed_cnt >= c.speed_div:
            self.speed_cnt = 0
            self._speed_tick()
        if self.enabled:
            duty = self.foc.step(self.ia, self.ib, self.theta_e, self.vbus, 0.0, self.iq_ref)
            return duty, True
        return (0.0, 0.0, 0.0), False

    def _position_tick(self):
        c = self.c
        self.pos_act_um = self.counts_to_um(self.pos_counts)
        if not self.enabled:
            self.traj.hold(self.pos_act_um)
            self.pos_ref_um = self.pos_act_um
            return
        if not (c.stroke_min_um <= self.pos_act_um <= c.stroke_max_um):
            self._latch(FAULT_STROKE)
        self.traj.step()
        self.pos_ref_um = self.traj.ref
        r = self.um_to_rad(self.traj.ref)
        y = self.pos_counts * TWO_PI / c.encoder_cpr
        if self.posctrl == 1:
            u = self.bp.step(r, y, c.speed_max)
        else:
            u = self.pid.step(r - y, c.speed_max)
        ff = self.um_to_rad(self.traj.vel(False)) + self.ff.step(r)
        self.speed_ref = clamp(u + ff, -c.speed_max, c.speed_max)
        err = abs(self.pos_ref_um - self.pos_act_um)
        if c.following_window_um > 0 and err > c.following_window_um:
            self.follow_t += self.pos_dt
            if self.follow_t > c.following_time:
                self._latch(FAULT_FOLLOWING)
        else:
            self.follow_t = 0.0

    def _speed_tick(self):
        c = self.c
        dc = self.pos_counts - self.pos_at_speed
        self.pos_at_speed = self.pos_counts
        self.speed_act = dc * TWO_PI / c.encoder_cpr / self.speed_dt
        if not self.enabled:
            return
        if abs(self.speed_act) > c.speed_limit:
            self._latch(FAULT_OVERSPEED)
            return
        iq = self.spd.step(self.speed_ref, self.speed_act, c.iq_max)
        self.iq_ref = clamp(iq + self.ff.iq_ff, -c.iq_max, c.iq_max)

    @property
    def gains(self):
        if self.posctrl == 1:
            return tuple(self.bp.k)
        return (self.pid.kp, self.pid.ki, self.pid.kd)
