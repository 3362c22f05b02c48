"""Speed loop, PID and BP-PID (fixed point, cffi) against the float64 reference:
random sequences, steps, and the closed loop on the motor model over 10 s."""
import numpy as np
import pytest

from core_helpers import Q16, arr, lib, module, out
from stilldeck_emu.reference import control as ref
from stilldeck_emu.reference import loop

# documented bounds (docs/fixed-point.md, "Reference comparisons")
SPEED_IQ_BOUND_MA = 3
PID_U_BOUND = 0.005                # rad/s
BP_GAIN_BOUND = (0.1, 0.01, 0.005) # Kp, Ki, Kd absolute, open-loop 20 s random sequence
BP_U_BOUND = 0.1                   # rad/s, BP-PID output in the same run
CL_POS_BOUND_UM = (5.0, 5.0)       # closed loop 10 s, |act_C - act_float|: PID, BP-PID
CL_GAIN_BOUND = (0.3, 0.02, 0.02)  # closed loop 10 s, BP-PID gain trajectories


def speed_c(refs, acts, iq_max=10000):
    ffi, lb = lib()
    s = module("speed")
    lb.sd_host_speed_init(s, 4688, 736384, 200)
    (r, rp), (a, ap) = arr(ffi, "int32_t", refs), arr(ffi, "int32_t", acts)
    o, op = out(ffi, "int32_t", len(refs))
    lb.sd_host_speed_run(s, len(refs), rp, ap, iq_max, op)
    return o


@pytest.mark.timeout(30)
def test_speed_random_and_saturating_sequence():
    rng = np.random.default_rng(3)
    n = 20000
    refs = np.repeat(rng.integers(-150000, 150000, n // 500), 500)
    acts = (refs + rng.normal(0, 3000, n)).astype(np.int32)      # tracking with noise
    acts[5000:6000] = 0                                          # stalled: the limit is hit
    c = speed_c(refs, acts)
    f = ref.Speed(4688 / Q16, 736384 / Q16, 200e-6)
    want = np.array([f.step(r / 1e3, a / 1e3, 10.0) * 1e3 for r, a in zip(refs, acts)])
    assert np.max(np.abs(c)) <= 10000
    assert np.max(np.abs(c - want)) <= SPEED_IQ_BOUND_MA


def pid_c(e_rad, kp=225, ki=37.5, kd=7.5, tf_us=20000, umax=150.0):
    ffi, lb = lib()
    p = module("pid")
    lb.sd_host_pid_init(p, int(kp * Q16), int(ki * Q16), int(kd * Q16), 1000, tf_us)
    (e, ep) = arr(ffi, "int32_t", np.round(np.asarray(e_rad) * Q16))
    o, op = out(ffi, "int32_t", len(e))
    lb.sd_host_pid_run(p, len(e), ep, int(umax * Q16), op)
    return o / Q16, e / Q16


@pytest.mark.timeout(30)
def test_pid_steps_and_random_sequence():
    rng = np.random.default_rng(4)
    e = np.concatenate([np.full(500, 0.05), np.full(500, -0.05),            # steps
                        np.cumsum(rng.normal(0, 0.002, 8000)),              # random walk
                        np.full(1000, 2.0)])                                 # saturating
    c, eq = pid_c(e)
    f = ref.PID(225, 37.5, 7.5, 1e-3, 0.02)
    want = np.array([f.step(x, 150.0) for x in eq])
    assert np.max(np.abs(c)) <= 150.0
    assert np.max(np.abs(c - want)) <= PID_U_BOUND


def bp_c(r_rad, y_rad, seed=1, umax=150.0, grad=ref.BP_GRAD_CONSISTENT, sign=ref.BP_SIGN_KNOWN):
    ffi, lb = lib()
    b = module("bppid")
    lb.sd_host_bppid_init(b, 450 * 65536, 75 * 65536, 15 * 65536, 6554, 19661, seed, 1000, 20000)
    lb.sd_host_bppid_set_form(b, grad, sign)
    (r, rp), (y, yp) = arr(ffi, "int32_t", np.round(r_rad * Q16)), arr(ffi, "int32_t", np.round(y_rad * Q16))
    u, up = out(ffi, "int32_t", len(r))
    k, kp = out(ffi, "int32_t", 3 * len(r))
    lb.sd_host_bppid_run(b, len(r), rp, yp, int(umax * Q16), up, kp)
    w = ffi.new("int32_t[35]")
    lb.sd_host_bppid_weights(b, w)
    return u / Q16, k.reshape(-1, 3) / Q16, np.array(list(w)) / 2**24, r / Q16, y / Q16


@pytest.mark.timeout(60)
def test_bppid_initial_weights_identical():
    for seed in (0, 1, 12345):
        _, _, w, _, _ = bp_c(np.zeros(1), np.zeros(1), seed)  # one step at e = 0 learns nothing
        w2, w3 = ref.bp_initial_weights(seed)
        assert np.array_equal(w, np.concatenate([w2.ravel(), w3.ravel()]))


# The consistent gradient (e_k, d_k instead of their increments) learns ~100x
# faster on this sequence: Kp reaches its bound within 1 s and Ki, Kd keep
# moving, so the C/float differences (rounding in the weights, amplified by the
# learning) grow over the 20 s to 0.05 (Ki, of 54) and 0.18 (Kd, of 15); bound:
# 0.1 % of Kp's scale, 0.2 % of Ki's, 2 % of Kd's; the output (up to 490 rad/s
# here) within 0.3 rad/s (measured 0.19).
BP_GAIN_BOUND_CONSISTENT = (0.45, 0.15, 0.3)
BP_U_BOUND_CONSISTENT = 0.3


@pytest.mark.timeout(60)
@pytest.mark.parametrize("form", ["paper", "consistent"])
def test_bppid_gain_trajectories_open_loop_random(form):
    """20 s at 1 kHz of a sinusoidal reference with a lagging, noisy 'measurement':
    the fixed-point gains follow the float gains within BP_GAIN_BOUND. Open loop
    (y ignores u) the accumulated output integrates e with nothing pulling it
    back, so the output clamp is set out of reach: at the clamp sgn(du) = 0
    stops learning, and the step on which the C and the float leave the clamp
    may differ by one, after which their learning goes separate ways (the
    closed loop below includes clamping). paper: the paper's gradient and
    plant sign; consistent: the defaults."""
    rng = np.random.default_rng(5)
    t = np.arange(20000) * 1e-3
    r = 40.0 * np.sin(2 * np.pi * 0.2 * t)
    y = 40.0 * np.sin(2 * np.pi * 0.2 * (t - 0.004)) + np.cumsum(rng.normal(0, 0.002, t.size))
    y = np.round(y * 16384 / (2 * np.pi)) * (2 * np.pi / 16384)          # encoder quantised
    mode = ({"grad": ref.BP_GRAD_PAPER, "sign": ref.BP_SIGN_PAPER} if form == "paper"
            else {"grad": ref.BP_GRAD_CONSISTENT, "sign": ref.BP_SIGN_KNOWN})
    u, k, _, rq, yq = bp_c(r, y, umax=1000.0, **mode)
    f = ref.BPPID((450, 75, 15), 6554 / Q16, 19661 / Q16, 1, 1e-3, 0.02, **mode)
    bound = BP_GAIN_BOUND if form == "paper" else BP_GAIN_BOUND_CONSISTENT
    fk = np.zeros_like(k)
    fu = np.zeros_like(u)
    for i in range(len(rq)):
        fu[i] = f.step(rq[i], yq[i], 1000.0)
        fk[i] = f.k
    dev = np.max(np.abs(k - fk), axis=0)
    assert np.all(dev <= bound), dev
    assert np.max(np.abs(u - fu)) <= (BP_U_BOUND if form == "paper" else BP_U_BOUND_CONSISTENT)
    assert np.max(np.abs(k[-1] - k[0])) > 10 * BP_GAIN_BOUND[0]        # the gains did move


@pytest.fixture(scope="module")
def closed_loops():
    res = {}
    for ctrl in ("pid", "bppid"):
        spec = loop.LoopSpec(controller=ctrl, t_end=10.0)
        res[ctrl] = (loop.run(spec, "c"), loop.run(spec, "float"))
    return res


@pytest.mark.timeout(120)
@pytest.mark.parametrize("ctrl,bound", [("pid", CL_POS_BOUND_UM[0]), ("bppid", CL_POS_BOUND_UM[1])])
def test_closed_loop_10s_position_matches_reference(closed_loops, ctrl, bound):
    c, f = closed_loops[ctrl]
    assert c["faults"] == 0 and f["faults"] == 0
    assert np.max(np.abs(c["act_um"] - f["act_um"])) <= bound
    tc, tf = loop.tracking(c), loop.tracking(f)
    assert tc["rmse_um"] < 400.0                    # tracks the 50 mm / 0.2 Hz sine
    assert abs(tc["rmse_um"] - tf["rmse_um"]) <= 0.05 * tf["rmse_um"]


@pytest.mark.timeout(120)
def test_closed_loop_10s_bppid_gain_trajectories(closed_loops):
    c, f = closed_loops["bppid"]
    for key, bound in zip(("kp", "ki", "kd"), CL_GAIN_BOUND):
        assert np.max(np.abs(c[key] - f[key])) <= bound, key
    assert np.ptp(c["kp"]) > 2 * CL_GAIN_BOUND[0]   # the network adapts during the run


# Long closed loop on the motor model (C drive): the regular case's 2.1 s period,
# 55 mm, whose peak speed (155 rad/s) is above the default speed clamp (150), so
# the output saturates at every peak. BP-PID (learning on) must stay bounded and
# track within LONG_RMSE_FACTOR of the fixed PID, with no lasting offset (the
# plain incremental form drifted: offset 160 um without feed-forward, RMSE 13 %
# above the PID's with it).
LONG_T_S = 30.0
LONG_RMSE_FACTOR = 1.05
LONG_MEAN_BOUND = (2.0, 10.0)      # |mean e, last 10 s| <= 2 |PID's| + 10 um


@pytest.fixture(scope="module")
def long_loops():
    res = {}
    for ff in (True, False):
        for ctrl in ("pid", "bppid"):
            spec = loop.LoopSpec(controller=ctrl, t_end=LONG_T_S, amp_um=55000.0, freq_hz=1 / 2.1, feedforward=ff)
            res[ctrl, ff] = loop.run(spec, "c")
    return res


@pytest.mark.timeout(300)
@pytest.mark.parametrize("ff", [True, False], ids=["feedforward", "no-feedforward"])
def test_long_closed_loop_bppid_bounded_and_not_worse_than_pid(long_loops, ff):
    pid, bp = long_loops["pid", ff], long_loops["bppid", ff]
    assert pid["faults"] == 0 and bp["faults"] == 0
    tp, tb = loop.tracking(pid, 2.0), loop.tracking(bp, 2.0)
    assert tb["rmse_um"] <= LONG_RMSE_FACTOR * tp["rmse_um"], (tb, tp)

    def mean_last(o):
        sel = o["t"] >= LONG_T_S - 10.0
        return float(np.mean(o["ref_um"][sel] - o["act_um"][sel]))

    assert abs(mean_last(bp)) <= LONG_MEAN_BOUND[0] * abs(mean_last(pid)) + LONG_MEAN_BOUND[1]
    for key, scale in zip(("kp", "ki", "kd"), (337.5, 56.25, 7.5)):   # the default output scales
        g = bp[key][bp["t"] >= 1.0] / scale
        assert np.all(np.isfinite(g)) and g.min() >= 0.05 and g.max() <= 1.0, key
    assert np.ptp(bp["kp"]) > 10.0                   # it did learn


@pytest.mark.timeout(30)
def test_feedforward_matches_reference():
    """ff.c against the float FF on a CSP-like reference (linear segments of 5 ms
    through a 0.48 Hz sine, plus a step): speed FF within 2 mrad/s, iq FF within 1 mA."""
    ffi, lb = lib()
    f = module("ff")
    lb.sd_host_ff_init(f, 65536, int(0.122 * Q16), 1000, 5000)
    t = np.arange(6000) * 1e-3
    knots = 50.0 * np.sin(2 * np.pi / 2.1 * np.arange(0, 6.01, 0.005))
    r = np.interp(t, np.arange(knots.size) * 0.005, knots)
    r[4000:] += 0.02                                     # a step inside the Q16 range of a
    (rq, rp) = arr(ffi, "int32_t", np.round(r * Q16))
    v, vp = out(ffi, "int32_t", len(r))
    iq, iqp = out(ffi, "int32_t", len(r))
    lb.sd_host_ff_run(f, len(r), rp, vp, iqp)
    fr = ref.FF(1.0, 0.122e-3, 1e-3, 5e-3)
    want = np.array([(fr.step(x / Q16) * 1e3, fr.iq_ff * 1e3) for x in rq])
    assert np.max(np.abs(v - want[:, 0])) <= 2
    assert np.max(np.abs(iq - want[:, 1])) <= 1
    assert np.max(np.abs(v[100:3900])) > 140000          # it did feed the sine's speed forward


@pytest.mark.parametrize("field,value,ok", [
    ("bp_grad", 1, True), ("bp_sign", 1, False),        # consistent gradient + paper's sign: rejected
    ("ff_vel_q16", 2 * 65536, True), ("ff_vel_q16", 2 * 65536 + 1, False), ("ff_vel_q16", -1, False),
    ("ff_acc_q16", -1, False), ("ff_filter_us", 1000001, False), ("bp_grad", 2, False),
])
def test_drive_validates_the_bp_form_and_feedforward_fields(field, value, ok):
    ffi, lb = lib()
    cfg = ffi.new("sd_drive_config_t *")
    lb.sd_drive_default_config(cfg)
    assert (cfg.bp_grad, cfg.bp_sign, cfg.ff_vel_q16, cfg.ff_acc_q16, cfg.ff_filter_us) == (0, 0, 0, 0, 5000)
    setattr(cfg, field, value)
    d = ffi.new("uint64_t[]", (lb.sd_drive_size() + 7) // 8)
    rc = lb.sd_drive_init(ffi.cast("sd_drive_t *", d), cfg)
    assert (rc == lb.SD_OK) == ok
    if field == "bp_grad" and ok:                         # the paper's form: (1, 1) is accepted
        cfg.bp_sign = 1
        assert lb.sd_drive_init(ffi.cast("sd_drive_t *", d), cfg) == lb.SD_OK
