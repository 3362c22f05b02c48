"""Helpers shared by the emulator's tests: the kernel (or a skip), a sinusoidal
deck table for hil_run, and a local deck motion on the scenario contract."""
import math
from types import SimpleNamespace

import numpy as np
import pytest


def load_hil():
    """(ffi, lib) of the compiled kernel, or skip the test."""
    from stilldeck_emu import kernel
    try:
        return kernel.load()
    except kernel.KernelMissing as e:
        pytest.skip(str(e))


def _load_libs():
    from stilldeck_emu import fw, kernel
    kernel.load()
    fw.load()


def libs_ok():
    """True when the firmware library and the kernel load."""
    try:
        _load_libs()
        return True
    except Exception:  # noqa: BLE001
        return False


needs_libs = pytest.mark.skipif(not libs_ok(), reason="kernel/firmware library not built")


def deck_rows(n, dt, amp=1.0):
    """n + 1 kernel deck rows every dt: heave 60 mm, roll 30 mrad, pitch 20 mrad at 2.1 s, times amp."""
    t = np.arange(n + 1) * dt
    w = 2 * math.pi / 2.1
    s, c = np.sin(w * t), np.cos(w * t)
    rows = np.stack([0.06 * s, 0.03 * s, 0.02 * c, 0.06 * w * c, 0.03 * w * c, -0.02 * w * s,
                     -0.06 * w * w * s, -0.03 * w * w * s, -0.02 * w * w * c], axis=1) * amp
    return np.ascontiguousarray(rows)


class LocalDeck:
    """A local deck motion on the scenario contract: heave 30 mm, roll/pitch 1 deg,
    3 s period, times amp (0: a still deck). Sensor and estimator are the
    subclass's (make_sensor, make_estimator)."""
    name = "local-sine"

    def __init__(self, amp=1.0):
        self.amp = amp

    def deck_motion(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        w = 2 * math.pi / 3.0
        s, c = np.sin(w * t), np.cos(w * t)
        a, r = 0.03 * self.amp, math.radians(1.0) * self.amp
        return SimpleNamespace(heave_m=a * s, heave_v=a * w * c, heave_a=-a * w * w * s,
                               roll_rad=r * s, roll_v=r * w * c, roll_a=-r * w * w * s,
                               pitch_rad=r * c, pitch_v=-r * w * s, pitch_a=-r * w * w * c,
                               wave_elevation_m=10 * a * s)


def fw_can_ready():
    """True when the kernel and the firmware library with the CANopen node load."""
    try:
        from stilldeck_emu import fw, kernel
        _, lib = fw.load()
        kernel.load()
        return hasattr(lib, "sd_node_init")
    except Exception:  # noqa: BLE001
        return False


def require_libs():
    """Skip unless the kernel and the firmware library load."""
    try:
        _load_libs()
    except Exception as e:  # noqa: BLE001
        pytest.skip("kernel/firmware library not built: %s" % e)


def enabled_drives(ffi, lib, step_um, elec_offsets=None):
    """Six firmware drives (the firmware's defaults), enabled and sent
    to leg * step_um with a 5 ms interpolation. Returns (drives, keep-alive, last config)."""
    from stilldeck_emu import fw as fwmod
    out, keep = [], []
    for leg in range(6):
        cfg = ffi.new("sd_drive_config_t *")
        lib.sd_drive_default_config(cfg)
        fwmod.ideal_plant_config(cfg)            # the kernel's plant is the ideal one
        if elec_offsets is not None:
            cfg.elec_offset_counts = int(round(elec_offsets[leg]))
        buf = ffi.new("uint64_t[]", lib.sd_drive_size() // 8 + 1)
        d = ffi.cast("sd_drive_t *", buf)
        assert lib.sd_drive_init(d, cfg) == 0
        assert lib.sd_drive_enable(d, True) == 0
        # the enable sequence on a plant at rest (zero current, encoder 0, 310 V)
        hold = ffi.new("sd_tick_in_t *", {"adc_ia": 2048, "adc_ib": 2048, "adc_vbus": 2822})
        assert fwmod.SEQ_NAMES[lib.sd_host_drive_hold_run(d, 2000, hold)] == "ready"
        assert lib.sd_drive_set_position_um(d, step_um * (leg + 1), 0, 5000) == 0
        keep += [cfg, buf]
        out.append(d)
    return out, keep, cfg


class Hold:
    """A setpoint source: every drive enabled at t = 0 in position mode, holding where
    its leg stands (the top rides the deck); calls = {t: fn(sim)} run at t."""

    def __init__(self, calls=None):
        self.calls = dict(calls or {})

    def start(self, sim):
        ffi, lib = sim.fw
        for d in sim.drives:
            lib.sd_drive_set_mode(d, lib.SD_MODE_POSITION)
            assert lib.sd_drive_enable(d, True) == 0

    def step(self, sim, t):
        for when in [w for w in self.calls if w <= t + 1e-9]:
            self.calls.pop(when)(sim)
