"""Monte Carlo cost: one extra seed against a single run, per IMU sample; N seeds on a 2-core LocalCluster.

    .venv/bin/python bench/bench_campaign.py [--scenario scenarios/flight1.yaml] [--seeds 8] [--workers 2]
                                             [--swing scenarios/swing.yaml | none] [--local-seeds 2]
                                             [--variant V]

Target (issue 5): 100 seeds x a 30-minute sortie in under 60 s on 2 cores.  Prints what it measures
in this one run and the ratios; the 100-seed figure is projected from the measured per-seed wall time
on the cluster (plus its start-up), scaled to a 30-minute sortie by IMU samples.  The machine may be
shared: each task's CPU time is printed beside its wall time (CPU / wall below 1 means the task waited
for a core), with the projection for a core per worker from the CPU times.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import sys
import time
from pathlib import Path

# one thread per process, as Dask gives its workers (distributed.nanny.pre-spawn-environ): an in-process seed
# is then the same single-threaded work as a task on a worker, and the two compare
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

TARGET_S = 60.0
TARGET_SEEDS = 100
SORTIE_S = 1800.0


def _components(flight, swing, spec, seed: int, variant: str) -> dict[str, float]:
    """Wall time of each stage of one seed (what run_seed does, timed piece by piece)."""
    import numpy as np

    from ahrs.run import run_ahrs
    from runner.pipeline import _site_grid, calibrate_on_swing, scenario_ahrs_settings
    from runner.scoring import score_run
    from sensors.synthesize import sensor_meta, synthesize

    out = {}
    cal = None
    if swing is not None:
        t = time.perf_counter()
        res, _ = calibrate_on_swing(swing, spec, seed)
        cal = res.cal
        out["swing sense + calibrate"] = time.perf_counter() - t
    t = time.perf_counter()
    log, _ = synthesize(flight.truth, spec, flight.scenario.start.date, np.random.default_rng(seed))
    meta = sensor_meta(flight.truth, spec, flight.scenario.start.date)
    out["sense (synthesize)"] = time.perf_counter() - t
    t = time.perf_counter()
    est = run_ahrs(log, meta, scenario_ahrs_settings(flight, spec), variant=variant, mag_cal=cal,
                   grid=_site_grid(meta.lat_deg, meta.lon_deg, meta.date))
    out["estimate (run_ahrs)"] = time.perf_counter() - t
    t = time.perf_counter()
    score_run(flight.truth, est)
    out["score"] = time.perf_counter() - t
    out["_imu_samples"] = len(log.t_s)
    return out


def _breakdown(flight, swing, spec, seed: int, variant: str) -> dict[str, float]:
    """Wall time of the pieces of the swing calibration and of run_ahrs (timed again, apart from the stages)."""
    import numpy as np

    from ahrs import run as R
    from ahrs.compass_cal import run_swing
    from ahrs.kernel import kernel_loop
    from ahrs.variants import model_for, without_airdata
    from runner.pipeline import _site_grid, scenario_ahrs_settings, sense_swing
    from sensors.synthesize import sensor_meta, synthesize

    out = {}
    cal = None
    if swing is not None:
        slog, smeta, _ = sense_swing(swing, spec, seed)
        t = time.perf_counter()
        cal = run_swing(slog, smeta).cal
        out["swing: run_swing"] = time.perf_counter() - t
    log, _ = synthesize(flight.truth, spec, flight.scenario.start.date, np.random.default_rng(seed))
    meta = sensor_meta(flight.truth, spec, flight.scenario.start.date)
    settings = scenario_ahrs_settings(flight, spec)
    grid = _site_grid(meta.lat_deg, meta.lon_deg, meta.date)
    model = model_for(variant, settings)
    t = time.perf_counter()
    inp = R.prepare_inputs(log, meta, settings, model, cal)
    out["run_ahrs: prepare_inputs"] = time.perf_counter() - t
    if not np.any(np.isfinite(inp.tas)):
        model = without_airdata(model)
    lat0, lon0 = np.radians(meta.lat_deg), np.radians(meta.lon_deg)
    alt0 = float(inp.alt[np.isfinite(inp.alt)][0]) if np.any(np.isfinite(inp.alt)) else meta.alt_m
    m_n = R.field_at(grid, lat0, lon0, alt0)
    t = time.perf_counter()
    R.initial_alignment(inp, meta, settings, model, m_n, R.gravity(lat0, alt0))
    out["run_ahrs: initial_alignment"] = time.perf_counter() - t
    ctx = R.prepare(log, meta, settings, variant, cal, grid)
    t = time.perf_counter()
    kernel_loop(ctx.inputs, ctx.state0, ctx.lat0, ctx.lon0, ctx.aid0, ctx.grid, ctx.params)
    out["run_ahrs: filter loop (numba)"] = time.perf_counter() - t
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(REPO / "scenarios" / "flight1.yaml"))
    ap.add_argument("--swing", default=str(REPO / "scenarios" / "swing.yaml"), help="swing scenario or 'none'")
    ap.add_argument("--seeds", type=int, default=8, help="seeds on the cluster")
    ap.add_argument("--local-seeds", type=int, default=2, help="seeds timed in-process")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--variant", default=None, help="AHRS variant (default: the CLI's, ahrs.variants.DEFAULT_VARIANT)")
    a = ap.parse_args()
    from ahrs.variants import DEFAULT_VARIANT

    variant = a.variant or DEFAULT_VARIANT

    from runner.campaign import run_campaign, seed_row
    from runner.flight import fly_scenario
    from runner.pipeline import run_seed, sensor_spec

    load = os.getloadavg()[0]
    print(f"machine: {os.cpu_count()} cores, load average {load:.2f} at start; scenario {a.scenario}; swing {a.swing}; "
          f"variant {variant}")
    t = time.perf_counter()
    flight = fly_scenario(a.scenario)
    t_fly = time.perf_counter() - t
    swing = None
    t_swing = 0.0
    if a.swing != "none":
        t = time.perf_counter()
        swing = fly_scenario(a.swing)
        t_swing = time.perf_counter() - t
    spec = sensor_spec(flight.scenario, flight.aircraft)
    dur = float(flight.truth.t_s[-1])
    n_truth = len(flight.truth)

    seed_row(flight, 10_000, swing, variant, spec=spec)  # warm-up: numba caches, imports (the campaign's too)
    t = time.perf_counter()
    rep = run_seed(flight, 0, swing=swing, spec=spec, variant=variant)
    t_seed0 = time.perf_counter() - t
    n_imu = len(rep.log.t_s)
    t_single = t_fly + t_swing + t_seed0

    t = time.perf_counter()
    local = run_campaign(flight, range(1, 1 + a.local_seeds), swing=swing, spec=spec, workers=1, variant=variant)
    t_local = (time.perf_counter() - t) / a.local_seeds
    cpu_local = sum(r["cpu_s"] for r in local.rows.values()) / a.local_seeds
    comp = _components(flight, swing, spec, 1, variant)
    parts = _breakdown(flight, swing, spec, 1, variant)
    assert len(local.rows) == a.local_seeds

    t = time.perf_counter()
    dist = run_campaign(flight, range(100, 100 + a.seeds), swing=swing, spec=spec, workers=a.workers,
                        variant=variant)
    t_dist = time.perf_counter() - t
    assert sorted(dist.rows) == list(range(100, 100 + a.seeds)) and dist.engine == "local-cluster"
    per_task = sorted(r["wall_s"] for r in dist.rows.values())
    per_cpu = sorted(r["cpu_s"] for r in dist.rows.values())
    cpu_med = per_cpu[len(per_cpu) // 2]
    # steady-state wall per seed on the cluster: the total minus start-up (first task on each worker
    # includes the worker's imports and numba cache loads), measured as total minus the median task
    t_task_med = per_task[len(per_task) // 2]
    startup = max(0.0, t_dist - t_task_med * a.seeds / a.workers)
    per_seed_cluster = (t_dist - startup) / a.seeds
    scale = SORTIE_S / dur
    # projection to 100 seeds x 30 min: the swing calibration is a fixed cost per seed, the rest scales
    # with the flight's IMU samples; the cluster's contention (task wall on a worker against the same
    # seed in-process) is measured, not assumed
    fixed = comp.get("swing sense + calibrate", 0.0)
    variable = sum(v for k, v in comp.items() if not k.startswith("_") and k != "swing sense + calibrate")
    contention = t_task_med / t_local
    per_seed_30 = (fixed + variable * scale) * contention
    proj = startup + math.ceil(TARGET_SEEDS / a.workers) * per_seed_30
    # the same with each worker on a core of its own: a task's CPU time on a worker against in-process (the
    # work a worker does per seed), start-up as measured (it is mostly CPU-bound too, so this is optimistic
    # only in how the cores are shared, not in the work)
    overhead = cpu_med / cpu_local
    proj_cpu = (startup * cpu_med / t_task_med
                + math.ceil(TARGET_SEEDS / a.workers) * (fixed + variable * scale) * overhead)
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    us = 1e6 / n_imu
    print(f"flight: {dur:.0f} s, {n_truth} truth samples, {n_imu} IMU samples "
          f"({n_imu / dur:.0f} Hz); fly {t_fly:.1f} s, swing {t_swing:.1f} s")
    print(f"single run (fly + swing + one seed):      {t_single:8.2f} s  = {t_single * us:8.2f} us / IMU sample")
    print(f"  of which the seed itself:               {t_seed0:8.2f} s  = {t_seed0 * us:8.2f} us / IMU sample")
    print(f"extra seed, in-process (truth reused):    {t_local:8.2f} s  = {t_local * us:8.2f} us / IMU sample  "
          f"(ratio to a single run {t_local / t_single:.2f})")
    for k, v in comp.items():
        if not k.startswith("_"):
            print(f"    {k:34s} {v:8.2f} s  = {v * us:8.2f} us / IMU sample")
    for k, v in parts.items():  # timed apart, not in the projection
        print(f"      {k:40s} {v:8.3f} s")
    print(f"{a.seeds} seeds on a LocalCluster of {a.workers} workers: {t_dist:.1f} s wall "
          f"(start-up + warm-up ~{startup:.1f} s, then {per_seed_cluster:.2f} s / seed = "
          f"{per_seed_cluster * us:.2f} us / IMU sample of wall time)")
    print(f"  per-task wall on the workers: median {t_task_med:.2f} s, max {per_task[-1]:.2f} s "
          f"({contention:.2f}x the same seed in-process)")
    print(f"  per-task CPU on the workers: median {cpu_med:.2f} s ({overhead:.2f}x the CPU of a seed in-process, "
          f"{cpu_local:.2f} s); CPU / wall {cpu_med / t_task_med:.2f} (below 1: the task waited for a core)")
    print(f"one seed of a {SORTIE_S / 60:.0f}-min sortie on a worker: {per_seed_30:.1f} s "
          f"(swing {fixed * contention:.1f} s fixed + flight {variable * scale * contention:.1f} s)")
    print(f"projected {TARGET_SEEDS} seeds x {SORTIE_S / 60:.0f}-min sortie on {a.workers} cores: {proj:.0f} s "
          f"(target {TARGET_S:.0f} s: {'MET' if proj <= TARGET_S else 'NOT MET'}, ratio {proj / TARGET_S:.1f}x)")
    print(f"  with a core per worker (CPU time, the machine not shared): {proj_cpu:.0f} s "
          f"(ratio {proj_cpu / TARGET_S:.2f}x)")
    print(f"peak RSS of this process: {rss_mb:.0f} MB; load average at the end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
