"""Single-leg closed-loop demo: PID vs BP-PID on the float motor model.

    python -m stilldeck_emu.reference.demo [--t-end 10] [--amp-mm 50] [--freq-hz 0.2]
                                           [--backend float|c] [--json] [--plot out.png]

One electric cylinder (Table 1 motor, 10 mm lead, 1:1.5) with 50 kg moving mass
and 200 N load follows a sinusoidal stroke reference sent as 200 Hz CSP
setpoints; the drive runs at 20 kHz current / 5 kHz speed / 1 kHz position.
backend "float" runs the float64 reference controllers, "c" the fixed-point
firmware through cffi (needs build/host/libstilldeck_fw.so). Prints RMS and max
tracking error after the first second, and the BP-PID gains at the end.
"""
from __future__ import annotations

import argparse
import json
import sys

from .loop import LoopSpec, run, tracking


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m stilldeck_emu.reference.demo",
                                 description="PID vs BP-PID tracking on one simulated leg")
    ap.add_argument("--t-end", type=float, default=10.0, help="simulated seconds (default 10)")
    ap.add_argument("--amp-mm", type=float, default=50.0, help="stroke amplitude, mm (default 50)")
    ap.add_argument("--freq-hz", type=float, default=0.2, help="reference frequency (default 0.2)")
    ap.add_argument("--backend", choices=("float", "c"), default="float")
    ap.add_argument("--feedforward", action="store_true", help="send the reference velocity as vel_ff")
    ap.add_argument("--seed", type=int, default=1, help="BP weight seed")
    ap.add_argument("--json", action="store_true", help="machine-readable output")
    ap.add_argument("--plot", metavar="PNG", help="write a tracking-error plot")
    a = ap.parse_args(argv)
    if not (0 < a.t_end <= 600):
        ap.error("--t-end must be in (0, 600] s")
    if not (0 <= a.amp_mm <= 100):
        ap.error("--amp-mm must be in [0, 100] (the stroke is +-100 mm)")
    if not (0 < a.freq_hz <= 5):
        ap.error("--freq-hz must be in (0, 5]")

    results, runs = {}, {}
    for ctrl in ("pid", "bppid"):
        spec = LoopSpec(controller=ctrl, t_end=a.t_end, amp_um=a.amp_mm * 1000, freq_hz=a.freq_hz,
                        feedforward=a.feedforward, seed=a.seed)
        bar = None
        if sys.stderr.isatty() and not a.json:
            try:
                from tqdm import tqdm
                bar = tqdm(total=100, desc=ctrl, unit="%", file=sys.stderr, leave=False)
            except ImportError:
                bar = None

        def progress(frac, bar=bar):
            if bar is not None:
                bar.n = int(frac * 100)
                bar.refresh()

        try:
            out = run(spec, a.backend, progress=progress)
        except FileNotFoundError as e:
            print(f"demo: {e}", file=sys.stderr)
            return 1
        finally:
            if bar is not None:
                bar.close()
        fig = tracking(out, t_from=min(1.0, a.t_end / 2))
        fig.update(faults=int(out["faults"]), kp_end=float(out["kp"][-1]), ki_end=float(out["ki"][-1]),
                   kd_end=float(out["kd"][-1]))
        results[ctrl], runs[ctrl] = fig, out

    if a.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        for ctrl, out in runs.items():
            ax[0].plot(out["t"], out["ref_um"] - out["act_um"], label=ctrl, lw=0.8)
            ax[1].plot(out["t"], out["kp"], label=f"{ctrl} Kp", lw=0.8)
        ax[0].set_ylabel("ref - act [um]")
        ax[1].set_ylabel("Kp [(rad/s)/rad]")
        ax[1].set_xlabel("t [s]")
        for x in ax:
            x.legend()
            x.grid(True, alpha=0.3)
        fig.tight_layout()
        fig.savefig(a.plot, dpi=120)

    if a.json:
        print(json.dumps({"backend": a.backend, "t_end_s": a.t_end, "amp_mm": a.amp_mm,
                          "freq_hz": a.freq_hz, "results": results}))
    else:
        print(f"single leg, {a.amp_mm:g} mm at {a.freq_hz:g} Hz, {a.t_end:g} s simulated, backend {a.backend}")
        print(f"{'controller':<10} {'RMSE um':>9} {'max um':>9}  gains at end (Kp, Ki, Kd)")
        for ctrl, r in results.items():
            print(f"{ctrl:<10} {r['rmse_um']:9.1f} {r['max_err_um']:9.1f}  "
                  f"{r['kp_end']:.2f}, {r['ki_end']:.3f}, {r['kd_end']:.3f}"
                  + (f"  FAULTS 0x{r['faults']:x}" if r["faults"] else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
