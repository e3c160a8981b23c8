"""Measure the prototype of ``filter.py`` against the product's filter on a shipped sortie (docs/turbulence.md).

    .venv/bin/python docs/prototypes/body_velocity/measure.py flight3 --turbulence 1 --seeds 1000,1001 [--ideal]
    .venv/bin/python docs/prototypes/body_velocity/measure.py flight3 --seeds 1000-1019

Flies the scenario (with light turbulence of that seed), senses each seed with the scenario's sensors (or
error-free ones), calibrates on the shipped swing, runs both filters on the same log and prints, for each,
the mean over the seeds of the RMS roll / pitch / heading (deg); with several seeds also the p95 of those
RMS, the RMS of the seed-mean attitude error (the error common to all seeds, N / E / D) and the share of
time the Monte Carlo NEES is inside its 95 % band.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[3]
sys.path[:0] = [str(ROOT), str(Path(__file__).resolve().parent)]

import filter as vb  # noqa: E402
from scipy.stats import chi2  # noqa: E402

from ahrs.ekf import EkfSettings  # noqa: E402
from ahrs.rotations import dcm_from_quat  # noqa: E402
from ahrs.run import _alloc_outputs, field_grid, prepare, run_ahrs, to_estimate  # noqa: E402
from runner.flight import fly, fly_scenario  # noqa: E402
from runner.pipeline import ahrs_settings, calibrate_on_swing, sensor_meta, sensor_spec  # noqa: E402
from runner.scenario import Atmosphere, Turbulence, load_scenario  # noqa: E402
from runner.scoring import score_run  # noqa: E402
from sensors.spec import ideal_spec  # noqa: E402
from sensors.synthesize import synthesize  # noqa: E402

DEG = np.pi / 180.0
K_ALPHA = 416.0 / 4.2  # F-16 wing loading over lift-curve slope, kg/m^2 (ahrs.ekf.EkfSettings)
K_BETA = 416.0 / -0.9  # over the side-force slope


def prototype_params(use_bias: bool) -> np.ndarray:
    return np.array([
        8, (0.02 * DEG / 60) ** 2, 0.03 ** 2, (0.3 * DEG / 3600 / 60) ** 2,  # decimation, ARW, accel, bias RW
        0.5 * DEG, 1.5 * DEG, 1.0 ** 2, 0.1, 2.0 ** 2, 0.3,  # sideslip / alpha sigmas, TAS var and lag, baro
        K_ALPHA, np.radians(-1.5), 0.3, (500e-9) ** 2, (0.03 * DEG) ** 2,  # lift model, compass
        1.0, 10.83, 0.5 / 200.0, float(use_bias), K_BETA, 100e-6, (20e-6) ** 2 / 3600,  # decorrelation, gate...
        0.03**2, (0.58e-3 if use_bias else 0.0) ** 2, (0.03 * DEG if use_bias else 0.0) ** 2,  # compass, floors
    ])


def run_prototype(log, meta, settings, cal, grid, use_bias: bool):
    ctx = prepare(log, meta, settings, mag_cal=cal, grid=grid)
    inp, n = ctx.inputs, len(ctx.inputs.dt)
    q0 = ctx.state0.q_nb.copy()
    V0, _, h0, hdot0 = ctx.aid0[:4]
    C0 = dcm_from_quat(q0)
    # the start velocity from the air data alone (TAS, the heading, the altitude rate), so that its error
    # does not share the alignment's tilt error
    psi, vh = np.arctan2(C0[1, 0], C0[0, 0]), np.sqrt(max(V0**2 - hdot0**2, 0.0))
    v0n = np.array([vh * np.cos(psi), vh * np.sin(psi), -hdot0])
    P0 = np.zeros((vb.N, vb.N))
    P0[:3, :3] = ctx.state0.P[:3, :3]
    P0[3:6, 3:6] = np.eye(3) * 10.0**2
    P0[6, 6] = 25.0
    if use_bias:
        P0[7:10, 7:10] = np.eye(3) * (1.2 * DEG / 3600) ** 2
        P0[10:13, 10:13] = np.eye(3) * (200e-6) ** 2
    o_q, o_P, o_rej = np.zeros((n, 4)), np.zeros((n, 3, 3)), np.zeros(n, np.bool_)
    vb.run(inp.dt, inp.dtheta, inp.dv, np.ascontiguousarray(inp.mag), inp.tas, inp.alt, q0, P0, v0n, h0,
           ctx.lat0, ctx.lon0, grid.lat0, grid.dlat, grid.lon0, grid.dlon, np.asarray(grid.alts, float),
           np.ascontiguousarray(grid.B), prototype_params(use_bias), o_q, o_P, o_rej)
    out = _alloc_outputs(n)
    out.q_nb[:], out.P_att[:] = o_q, o_P
    return to_estimate(log.t_s, out, "body_velocity_prototype"), ctx


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("--turbulence", type=int, default=None, help="light turbulence with this seed")
    ap.add_argument("--seeds", default="1000,1001")
    ap.add_argument("--ideal", action="store_true", help="error-free sensors (no iron, no calibration)")
    a = ap.parse_args()
    path = ROOT / "scenarios" / f"{a.scenario}.yaml"
    sc, ac = load_scenario(path)
    if a.turbulence is not None:
        sc = sc.model_copy(update={"atmosphere": Atmosphere(turbulence=Turbulence(severity="light",
                                                                                   seed=a.turbulence))})
    f = fly(sc, ac)
    swing = fly_scenario(ROOT / "scenarios" / "swing.yaml")
    grid = field_grid(f.truth.lat[0], f.truth.lon[0], 2026.45)
    spec = sensor_spec(f.scenario, f.aircraft)
    if a.ideal:
        spec = ideal_spec(installation=spec.installation.model_copy(
            update={"imu_misalignment_deg": (0, 0, 0), "mag_misalignment_deg": (0, 0, 0)}))
    res = {"product": [], "prototype": []}
    eps = {"product": [], "prototype": []}
    cov = {"product": [], "prototype": []}
    if "-" in a.seeds:
        lo, hi = (int(x) for x in a.seeds.split("-"))
        seeds = list(range(lo, hi + 1))
    else:
        seeds = [int(s) for s in a.seeds.split(",")]
    for seed in seeds:
        cal = None if a.ideal else calibrate_on_swing(swing, spec, seed)[0].cal
        log, _ = synthesize(f.truth, spec, f.scenario.start.date, np.random.default_rng(seed))
        meta = sensor_meta(f.truth, spec, f.scenario.start.date)
        settings = ahrs_settings(spec, EkfSettings())
        est, _ = run_prototype(log, meta, settings, cal, grid, use_bias=not a.ideal)
        base = run_ahrs(log, meta, settings, mag_cal=cal, grid=grid)
        for name, e in (("product", base), ("prototype", est)):
            score, err = score_run(f.truth, e, None, detail=False)
            st = score.stats
            res[name].append([st["roll"].rms_deg, st["pitch"].rms_deg, st["heading"].rms_deg])
            idx = np.flatnonzero(err.scored)[::25]
            eps[name].append(err.eps_n[idx])
            cov[name].append(e.P_att_n[np.searchsorted(e.t_s, err.t_s[idx])])
    what = f"{a.scenario}{'' if a.turbulence is None else f' light turbulence {a.turbulence}'}"
    for name, r in res.items():
        print(f"{what} {'ideal' if a.ideal else 'table 1/2'} sensors, {name}: mean RMS roll / pitch / heading "
              f"{np.round(np.mean(r, axis=0), 3)} deg over seeds {a.seeds}")
        if len(seeds) > 1:
            e, p = np.array(eps[name]), np.array(cov[name])
            nees = np.einsum("mni,mni->mn", e, np.linalg.solve(p, e[..., None])[..., 0]).mean(axis=0)
            lo, hi = chi2.ppf([0.025, 0.975], 3 * len(seeds)) / len(seeds)
            common = np.degrees(np.sqrt(np.mean(e.mean(axis=0) ** 2, axis=0)))
            print(f"  p95 RMS {np.round(np.percentile(r, 95, axis=0), 3)}, common N / E / D {np.round(common, 3)} "
                  f"deg, Monte Carlo NEES inside {np.mean((nees > lo) & (nees < hi)):.3f}")


if __name__ == "__main__":
    main()
