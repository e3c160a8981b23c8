"""Benchmark: sensor synthesis of a 30-minute 800 Hz sortie vs JSBSim stepping the same sortie.

Prints the synthesis time (numba kernels warmed up first), JSBSim's measured time per 800 Hz step
(F-16 alone, a few seconds of stepping) scaled to the sortie, and their ratio (target: >= 20).
Run: ``.venv/bin/python bench/bench_sensors.py [--minutes 30]``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def jsbsim_step_s(seconds: float = 3.0) -> float:
    import jsbsim

    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    fdm.load_model("f16")
    fdm.set_dt(1.0 / 800.0)
    fdm["ic/h-sl-ft"] = 15000.0
    fdm["ic/vt-kts"] = 400.0
    fdm.run_ic()
    n = int(seconds * 800)
    t = time.perf_counter()
    for _ in range(n):
        fdm.run()
    return (time.perf_counter() - t) / n


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=30.0)
    a = ap.parse_args()
    from test_sensors_truthgen import consistent_truth

    from sensors.spec import SensorSpec
    from sensors.synthesize import synthesize

    synthesize(consistent_truth(1.0), SensorSpec(), dt.date(2025, 6, 1), np.random.default_rng(0))  # warm-up
    truth = consistent_truth(a.minutes * 60.0, coning_deg=0.02)
    best = np.inf
    for seed in range(3):
        t = time.perf_counter()
        synthesize(truth, SensorSpec(), dt.date(2025, 6, 1), np.random.default_rng(seed))
        best = min(best, time.perf_counter() - t)
    step = jsbsim_step_s()
    fly = step * (len(truth) - 1)
    print(f"truth steps: {len(truth) - 1} ({a.minutes:g} min at 800 Hz)")
    print(f"sensor synthesis: {best:.3f} s ({best / (len(truth) - 1) * 1e9:.0f} ns per truth step)")
    print(f"JSBSim F-16 stepping: {step * 1e6:.2f} us per step -> {fly:.2f} s for the sortie")
    print(f"ratio (JSBSim / synthesis): {fly / best:.1f}x  (target >= 20x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
