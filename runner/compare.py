"""What each part of the design buys: the paper's filter, its ablation variants and a peer AHRS, on one log.

Every estimator runs on the same sensor log of the same seed (the same unit, the same deviation card),
so the differences are the estimators' alone:

* the run's estimate (by default ``paper9_sf``, the paper's filter plus gyro scale-factor states);
* ``paper9`` (the paper's 9-state filter), ``no_maneuver_states``, ``no_airdata_mean``, ``gyro_only``:
  :mod:`ahrs.variants`; ``airdata_ins``, the alternative that integrates the accelerometers into a velocity
  the air data measure (:mod:`ahrs.ins`);
* ``imufusion``: x-io Fusion (a widely used complementary AHRS, :mod:`runner.peers`), its gain swept once
  on this run against truth and the best kept, which is as fair to it as tuning gets.
"""

from __future__ import annotations

import dataclasses

from ahrs.run import run_ahrs
from runner.peers import DEFAULT_GAINS, run_imufusion, sweep_gain
from runner.pipeline import SeedResult, scenario_ahrs_settings
from runner.scoring import ScoreConfig, score_run, truth_at

ABLATIONS = ("paper9_sf", "paper9", "no_maneuver_states", "no_airdata_mean", "gyro_only", "airdata_ins")
AXES = ("roll_rms_deg", "pitch_rms_deg", "heading_rms_deg", "tilt_rms_deg", "heading_eps_rms_deg")


@dataclasses.dataclass
class Comparison:
    """name -> flat metrics (as ``RunScore.flat()``), the peer's gain sweep, and peer / ours RMS ratios."""

    metrics: dict[str, dict]
    imufusion_gain: float
    imufusion_sweep_rms_deg: dict[float, float]
    ratio_imufusion_to_ours: dict[str, float]

    def to_dict(self) -> dict:
        return {
            "metrics": self.metrics,
            "imufusion": {"gain": self.imufusion_gain,
                          "sweep_rms_deg": {str(k): v for k, v in self.imufusion_sweep_rms_deg.items()}},
            "ratio_imufusion_to_ours": self.ratio_imufusion_to_ours,
        }


def compare(flight, rep: SeedResult, spec, score_config: ScoreConfig | None = None,
            variants=ABLATIONS, gains=DEFAULT_GAINS) -> Comparison:
    """Score the ablation variants and imufusion on ``rep``'s log against ``flight.truth``."""
    metrics = {f"{rep.estimate.variant} (this run)": rep.score.flat()}
    settings = scenario_ahrs_settings(flight, spec)
    for v in variants:
        if v == rep.estimate.variant:
            continue
        est = run_ahrs(rep.log, rep.meta, settings, variant=v, mag_cal=rep.mag_cal)
        metrics[v] = score_run(flight.truth, est, score_config)[0].flat()
    log = rep.log
    if rep.mag_cal is not None:  # the peer gets the same calibrated magnetometer as ours
        log = dataclasses.replace(log, mag_b=rep.mag_cal.apply(log.mag_b))
    sweep = sweep_gain(log, rep.meta, lambda t: truth_at(flight.truth, t).q_nb, gains)
    peer = run_imufusion(log, rep.meta, sweep.settings)
    metrics[f"imufusion (gain {sweep.best_gain:g})"] = flat_peer = score_run(flight.truth, peer, score_config)[0].flat()
    ours = rep.score.flat()
    ratio = {k: (flat_peer[k] / ours[k]) if ours.get(k) else float("nan") for k in AXES if k in ours}
    return Comparison(metrics, sweep.best_gain, sweep.rms_deg, ratio)
