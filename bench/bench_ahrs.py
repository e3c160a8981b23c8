"""Replay throughput of the compiled AHRS loop (IMU samples per second) and its ratio to imufusion; the same
for the variant with accelerometer-bias and card-frame states (``paper9_sf_ba``) and for the air-data INS
(``airdata_ins``, :mod:`ahrs.ins_kernel`).

Run: ``.venv/bin/python bench/bench_ahrs.py``.  Prints ratios measured in this one run (no timed tests).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def main() -> None:
    import imufusion
    from ahrs_synth import TABLE12, synth

    from ahrs.ins_kernel import ins_kernel_loop
    from ahrs.kernel import kernel_loop
    from ahrs.run import prepare

    r = synth(errors=TABLE12, seed=0)
    ctx = prepare(r.log, r.meta, grid=r.grid)
    args = (ctx.inputs, ctx.state0, ctx.lat0, ctx.lon0, ctx.aid0, ctx.grid, ctx.params)
    kernel_loop(*args)  # compile / load cache
    n = len(r.log)
    best = min(_timed(lambda: kernel_loop(*args)) for _ in range(5))
    ahrs_rate = n / best
    gyr = np.degrees(r.log.dtheta_b / 0.005)
    acc = r.log.dv_b / 0.005 / 9.80665
    mag = np.nan_to_num(r.log.mag_b * 1e6)

    def fusion():
        f = imufusion.Ahrs()
        for k in range(n):
            f.update(gyr[k], acc[k], mag[k])

    fbest = min(_timed(fusion) for _ in range(3))
    fus_rate = n / fbest
    print(f"samples {n}: ahrs kernel {ahrs_rate:,.0f} samples/s, imufusion {fus_rate:,.0f} samples/s, "
          f"per-sample cost ratio ahrs/imufusion = {fus_rate / ahrs_rate:.2f}")
    ba = prepare(r.log, r.meta, variant="paper9_sf_ba", grid=r.grid)
    ba_args = (ba.inputs, ba.state0, ba.lat0, ba.lon0, ba.aid0, ba.grid, ba.params)
    kernel_loop(*ba_args)
    ba_rate = n / min(_timed(lambda: kernel_loop(*ba_args)) for _ in range(5))
    print(f"paper9_sf_ba kernel {ba_rate:,.0f} samples/s (22 error states), per-sample cost ratio "
          f"paper9_sf_ba/imufusion = {fus_rate / ba_rate:.2f}, paper9_sf_ba/paper9_sf = {ahrs_rate / ba_rate:.2f}")
    ins_args = _ins_args(r)
    ins_kernel_loop(*ins_args)  # compile / load cache
    ins_rate = n / min(_timed(lambda: ins_kernel_loop(*ins_args)) for _ in range(5))
    print(f"airdata_ins kernel {ins_rate:,.0f} samples/s, per-sample cost ratio airdata_ins/imufusion = "
          f"{fus_rate / ins_rate:.2f}, airdata_ins/paper9_sf = {ahrs_rate / ins_rate:.2f}")


def _ins_args(r) -> tuple:
    """The INS loop's inputs as :func:`ahrs.ins_loop.run_ins` prepares them (their preparation is not timed)."""
    from ahrs.ins_loop import prepare_ins

    inputs, st0, grid, _, params = prepare_ins(r.log, r.meta, grid=r.grid)
    return inputs, st0, grid, params


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


if __name__ == "__main__":
    main()
