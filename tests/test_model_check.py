"""The AHRS's self-check of its acceleration model: the share of accelerometer updates the innovation gate
rejected (``Estimate.accel_rejected_fraction``), and the warning that ``run``, ``replay`` and the report give
when it is high (``ahrs.estimate.model_warning``).  For the air-data INS, the share of one air-data channel's
updates (``Estimate.air_rejected_fraction``, ``ahrs.estimate.airdata_warning``): a TAS fault raises it, a
clean log does not."""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from ahrs_synth import TABLE12, synth

from ahrs.ekf import EkfSettings
from ahrs.estimate import (
    ACCEL_REJECTED_WARN,
    AIR_REJECTED_WARN,
    Estimate,
    airdata_warning,
    campaign_warning,
    model_warning,
)
from ahrs.ins import InsSettings
from ahrs.ins_loop import run_ins
from runner import cmd_replay, cmd_run, report


def _estimate(n: int, update_every: int, rejected_updates: list[int]) -> Estimate:
    """An estimate of n samples with an accelerometer update every ``update_every`` samples; the listed
    updates (by index among the updates) rejected."""
    innov = np.full((n, 3), np.nan)
    rows = np.arange(update_every, n, update_every)
    innov[rows] = 0.1
    rej = np.zeros(n, bool)
    rej[rows[rejected_updates]] = True
    z3 = np.zeros((n, 3))
    return Estimate(np.arange(n) * 0.005, np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), z3, np.zeros((n, 3, 3)), z3, z3,
                    z3, innov, np.full((n, 3), np.nan), rej, np.zeros(n, bool))


def test_fraction_counts_updates_not_samples():
    est = _estimate(800, 8, [0, 1, 2, 3, 4])  # 99 updates, 5 rejected; 800 samples
    assert est.accel_rejected_fraction() == pytest.approx(5 / 99)


def test_fraction_without_updates_is_nan_and_gives_no_warning():
    est = _estimate(10, 100, [])
    assert np.isnan(est.accel_rejected_fraction())
    assert model_warning(est.accel_rejected_fraction()) is None


def test_warning_threshold():
    assert model_warning(ACCEL_REJECTED_WARN - 0.01) is None
    text = model_warning(0.83)
    assert text is not None and "83 %" in text and "docs/turbulence.md" in text and "\n" not in text


def test_campaign_warning_takes_the_median_and_falls_back_on_the_run():
    assert "80 %" in campaign_warning([0.9, 0.8, 0.1], 0.0)
    assert campaign_warning([0.9, 0.1, 0.2], 1.0) is None
    assert "70 %" in campaign_warning([np.nan, 0.7], 0.0)  # a row without the share is left out
    assert "60 %" in campaign_warning([np.nan], 0.6)  # none has it: the representative run's own
    assert campaign_warning([], np.nan) is None


def test_run_and_report_agree():
    """The console and the report warn on the same figure, for new rows and for rows of a campaign resumed
    from a code that did not record the share."""
    rep = SimpleNamespace(score=SimpleNamespace(accel_rejected_frac=0.9, air_rejected_frac=np.nan))
    for fracs in ([0.9, 0.8, 0.1], [0.9, 0.1, 0.2], [None, None]):
        rows = [{"metrics": {} if f is None else {"accel_rejected_frac": f}} for f in fracs]
        assert cmd_run._model_warning(rows, rep) == report._model_warning(rep.score, [r["metrics"] for r in rows])
    assert "90 %" in cmd_run._model_warning([{"metrics": {}}], rep)
    rep = SimpleNamespace(score=SimpleNamespace(accel_rejected_frac=np.nan, air_rejected_frac=0.3))
    for fracs in ([0.3, 0.2, 0.01], [0.01, 0.02, 0.3], [None, None]):
        rows = [{"metrics": {} if f is None else {"accel_rejected_frac": np.nan, "air_rejected_frac": f}}
                for f in fracs]
        assert cmd_run._model_warning(rows, rep) == report._model_warning(rep.score, [r["metrics"] for r in rows])
    assert "air-data" in cmd_run._model_warning([{"metrics": {}}], rep)


def test_replay_prints_the_share_and_the_warning(capsys):
    cmd_replay.print_model_check(_estimate(800, 8, list(range(60))))
    out = capsys.readouterr()
    assert "accelerometer updates rejected by the gate: 60.6 %" in out.out
    assert out.err.startswith("replay: warning: the innovation gate rejected 61 %")
    cmd_replay.print_model_check(_estimate(800, 8, [1]))
    assert capsys.readouterr().err == ""
    cmd_replay.print_model_check(_estimate(10, 100, []))  # e.g. the gyro-only variant
    out = capsys.readouterr()
    assert "no accelerometer updates" in out.out and "nan" not in out.out and out.err == ""


def _air_estimate(n: int, rejected: dict[int, list[int]]) -> Estimate:
    """An estimate with a TAS / sideslip / angle-of-attack update every 8 samples; ``rejected[j]``: the
    updates of channel j (by index) the gate rejected."""
    est = _estimate(n, 8, [])
    rows = np.arange(8, n, 8)
    nis = np.full((n, 3), np.nan)
    nis[rows] = 0.5
    rej = np.zeros((n, 3), bool)
    for j, idx in rejected.items():
        rej[rows[idx], j] = True
        nis[rows[idx], j] = 50.0  # what the gate rejects is large
    return dataclasses.replace(est, innov_accel_b=np.full((n, 3), np.nan), nis_air=nis, rejected_air=rej)


def test_air_fraction_is_the_most_rejected_channels():
    est = _air_estimate(800, {0: [0, 1], 2: list(range(20))})  # 99 updates per channel
    assert est.air_rejected_fraction() == pytest.approx(20 / 99)  # the angle of attack's, the most rejected
    assert np.isnan(_estimate(800, 8, []).air_rejected_fraction())  # a variant without air-data updates
    np.testing.assert_allclose(est.air_nis_mean(), [0.5, 0.5, 0.5])  # of the accepted updates


def test_air_warning_threshold_and_campaign_preference():
    assert airdata_warning(AIR_REJECTED_WARN - 0.001) is None and airdata_warning(np.nan) is None
    text = airdata_warning(0.4)
    assert text is not None and "40 %" in text and "\n" not in text
    # an air-data INS campaign warns on its air data, not on an accelerometer share it does not have
    assert "air-data" in campaign_warning([np.nan, np.nan], np.nan, [0.3, 0.2], np.nan)
    assert campaign_warning([0.9], 0.9, [0.01], np.nan) is None
    assert "accelerometer" in campaign_warning([0.9], 0.9, [np.nan], np.nan)


def test_replay_prints_the_air_share_and_the_warning(capsys):
    cmd_replay.print_model_check(_air_estimate(800, {0: list(range(40))}))
    out = capsys.readouterr()
    assert "air-data updates rejected by the gate (the channel most rejected): 40.4 %" in out.out
    assert out.err.startswith("replay: warning: the innovation gate rejected 40 % of one air-data channel")
    cmd_replay.print_model_check(_air_estimate(800, {}))
    assert capsys.readouterr().err == ""


@pytest.fixture(scope="module")
def ins_cruise():
    """A synthetic sortie with table 1/2 class errors, and the air-data INS on it (the airframe of
    tests/test_ins.py)."""
    r = synth(profile=[(0, 60.0), (2, 40.0, 2.0), (0, 60.0)], errors=TABLE12, seed=5)
    airframe = InsSettings(lift_curve_slope_per_rad=416.0 / 54.4, alpha_zero_lift_deg=0.0, sideforce_slope_per_rad=0.0)
    return r, airframe, run_ins(r.log, r.meta, EkfSettings(), None, "numba", r.grid, airframe)


def test_air_data_self_check_is_quiet_on_a_clean_log(ins_cruise):
    _, _, est = ins_cruise
    assert est.air_rejected_fraction() < 0.1 * AIR_REJECTED_WARN
    assert np.all(np.isfinite(est.air_nis_mean()))


def test_air_data_self_check_flags_a_tas_fault(ins_cruise):
    """TAS 15 m/s high over the second half (a pitot fault): the gate rejects most of those TAS updates and
    the warning fires; the same log without the fault does not (above)."""
    r, airframe, _ = ins_cruise
    tas = np.array(r.log.tas, float)
    tas[r.log.t_s > 80.0] += 15.0
    est = run_ins(dataclasses.replace(r.log, tas=tas), r.meta, EkfSettings(), None, "numba", r.grid, airframe)
    assert est.air_rejected_fraction() > AIR_REJECTED_WARN
    assert airdata_warning(est.air_rejected_fraction()) is not None


def test_console_drops_a_share_no_run_has(capsys):
    """paper9_sf runs have no air-data share and INS runs no accelerometer share: the per-run table leaves out
    a column whose every value is NaN, and keeps one that any run fills."""
    rows = [{"seed": s, "metrics": {"roll_rms_deg": 0.1, "accel_rejected_frac": a, "air_rejected_frac": np.nan}}
            for s, a in ((0, 0.05), (1, np.nan))]
    from runner.scoring import aggregate_runs

    cmd_run._print_tables(rows, aggregate_runs([r["metrics"] for r in rows]), [])
    out = capsys.readouterr().out
    assert "acc rej" in out and "air rej" not in out
