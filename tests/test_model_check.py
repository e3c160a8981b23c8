"""The AHRS's self-check of its acceleration model: the share of accelerometer updates the innovation gate
rejected (``Estimate.accel_rejected_fraction``), and the warning that ``run``, ``replay`` and the report give
when it is high (``ahrs.estimate.model_warning``)."""

from types import SimpleNamespace

import numpy as np
import pytest

from ahrs.estimate import ACCEL_REJECTED_WARN, Estimate, campaign_warning, model_warning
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
    rep = SimpleNamespace(score=SimpleNamespace(accel_rejected_frac=0.9))
    for fracs in ([0.9, 0.8, 0.1], [0.9, 0.1, 0.2], [None, None]):
        rows = [{"metrics": {} if f is None else {"accel_rejected_frac": f}} for f in fracs]
        assert cmd_run._model_warning(rows, rep) == report._model_warning(rep.score, [r["metrics"] for r in rows])
    assert "90 %" in cmd_run._model_warning([{"metrics": {}}], rep)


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
