"""FOC current loop and SVPWM (fixed point, cffi) against the float64 reference."""
import numpy as np
import pytest

from core_helpers import arr, lib, module, out
from stilldeck_emu.reference import control as ref

KP_Q16, KI_Q16 = 3603030, 749430195       # defaults (sd_drive_default_config)
DUTY_BOUND = 32                           # Q15 LSB (0.1 %), documented in docs/fixed-point.md
VOLT_BOUND_MV = 250                        # Kp x 1 mA rounding + integrator random walk over 1 s


def run_c(ia, ib, th, vbus, idr, iqr):
    ffi, lb = lib()
    foc = module("foc")
    lb.sd_host_foc_init(foc, KP_Q16, KI_Q16, 50)
    n = len(ia)
    bufs = [arr(ffi, "int32_t", ia), arr(ffi, "int32_t", ib), arr(ffi, "uint16_t", th),
            arr(ffi, "int32_t", vbus), arr(ffi, "int32_t", idr), arr(ffi, "int32_t", iqr)]
    o, op = out(ffi, "int32_t", 9 * n)
    lb.sd_host_foc_run(foc, n, *[b[1] for b in bufs], op)
    return o.reshape(n, 9)


def run_ref(ia, ib, th, vbus, idr, iqr):
    f = ref.FOC(KP_Q16 / 65536, KI_Q16 / 65536, 50e-6)
    res = np.zeros((len(ia), 9))
    for k in range(len(ia)):
        duty = f.step(ia[k] / 1e3, ib[k] / 1e3, float(th[k]) * 2 * np.pi / 65536, vbus[k] / 1e3,
                      idr[k] / 1e3, iqr[k] / 1e3)
        res[k] = (f.id * 1e3, f.iq * 1e3, f.vd * 1e3, f.vq * 1e3, f.valpha * 1e3, f.vbeta * 1e3,
                  *(d * 32768 for d in duty))
    return res


def random_regime(seed, n=20000):
    """Currents that follow random iq steps with measurement noise at a drifting
    angle and a rippling bus: the loop's normal (unsaturated) regime."""
    rng = np.random.default_rng(seed)
    iqr = np.repeat(rng.integers(-8000, 8000, n // 200), 200).astype(np.int32)
    idr = np.zeros(n, np.int32)
    th = (np.cumsum(rng.integers(0, 400, n)) % 65536).astype(np.uint16)
    the = th.astype(float) * 2 * np.pi / 65536
    lag = np.concatenate([[0], iqr[:-1]]).astype(float)     # measured current follows one tick late
    iq = lag + rng.normal(0, 30, n)
    idm = rng.normal(0, 30, n)
    al = idm * np.cos(the) - iq * np.sin(the)
    be = idm * np.sin(the) + iq * np.cos(the)
    ia = np.round(al).astype(np.int32)
    ib = np.round(-0.5 * al + np.sqrt(3) / 2 * be).astype(np.int32)
    vbus = (310000 + 3000 * np.sin(np.arange(n) * 2 * np.pi / 200)).astype(np.int32)
    return ia, ib, th, vbus, idr, iqr


@pytest.mark.timeout(60)
@pytest.mark.parametrize("seed", [1, 2])
def test_random_sequence_duties_within_bound(seed):
    seq = random_regime(seed)
    c = run_c(*seq)
    f = run_ref(*seq)
    assert np.max(np.abs(c[:, 0:2] - f[:, 0:2])) <= 3          # id, iq: mA
    assert np.max(np.abs(c[:, 2:6] - f[:, 2:6])) <= VOLT_BOUND_MV
    assert np.max(np.abs(c[:, 6:9] - f[:, 6:9])) <= DUTY_BOUND


@pytest.mark.timeout(60)
def test_step_and_saturation_sequence():
    """Current-reference steps large enough to hit the voltage circle both ways."""
    n = 6000
    ia = np.zeros(n, np.int32)
    ib = np.zeros(n, np.int32)
    th = (np.arange(n) * 37 % 65536).astype(np.uint16)
    vbus = np.full(n, 310000, np.int32)
    idr = np.zeros(n, np.int32)
    iqr = np.concatenate([np.full(2000, 9000), np.full(2000, -9000), np.zeros(2000)]).astype(np.int32)
    c = run_c(ia, ib, th, vbus, idr, iqr)
    f = run_ref(ia, ib, th, vbus, idr, iqr)
    vmax = 310 * 0.96 / np.sqrt(3) * 1e3
    assert np.max(np.hypot(c[:, 2], c[:, 3])) <= vmax + 3      # on the circle, never outside
    assert np.max(np.abs(c[:, 6:9] - f[:, 6:9])) <= DUTY_BOUND


@pytest.mark.timeout(30)
def test_svpwm_vectorised_reference():
    ffi, lb = lib()
    rng = np.random.default_rng(2)
    va = rng.uniform(-200000, 200000, 5000)
    vb = rng.uniform(-200000, 200000, 5000)
    vbus = rng.uniform(250000, 350000, 5000)
    want = ref.svpwm_np(va / 1e3, vb / 1e3, vbus / 1e3) * 32768
    d = ffi.new("uint16_t[3]")
    got = np.zeros((5000, 3))
    for k in range(5000):
        lb.sd_host_svpwm(int(va[k]), int(vb[k]), int(vbus[k]), d)
        got[k] = list(d)
    assert np.max(np.abs(got - want)) <= 2


def _measure():                                             # pragma: no cover - manual
    for seed in (1, 2, 3):
        seq = random_regime(seed)
        c, f = run_c(*seq), run_ref(*seq)
        print("idq", np.max(np.abs(c[:, 0:2] - f[:, 0:2])), "v", np.max(np.abs(c[:, 2:6] - f[:, 2:6])),
              "duty", np.max(np.abs(c[:, 6:9] - f[:, 6:9])))


if __name__ == "__main__":
    _measure()
