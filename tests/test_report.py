"""runner.report: the HTML page is self-contained, carries the paper's views, and its numbers are the scores."""

from __future__ import annotations

import base64
import dataclasses
import re

import numpy as np
import pytest
from synth_truth import DEG, estimate_euler_offset, estimate_realistic, make_truth

from runner import report as R
from runner import scoring as S

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def scored():
    truth = make_truth()
    est = estimate_realistic(truth, seed=1)
    score, err = S.score_run(truth, est)
    return truth, est, score, err


def _pngs(page: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r"data:image/png;base64,([A-Za-z0-9+/=]+)", page)]


def test_page_is_self_contained_with_the_paper_views(scored):
    _, _, score, err = scored
    page = R.render_html(score, err, title="synthetic <flight>")
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    assert "synthetic &lt;flight&gt;" in page  # escaped
    assert not re.search(r"(src|href)=['\"](?!data:)", page)  # nothing fetched from outside
    imgs = _pngs(page)
    assert len(imgs) == 3  # attitude, errors, zoom (no Monte Carlo here)
    assert all(b.startswith(PNG_MAGIC) and len(b) > 20_000 for b in imgs)
    for heading in ("figures 2/4/6", "figures 3/5/7", "figure 8", "table 4 style", "Per maneuver segment", "NEES"):
        assert heading in page
    assert "Compass calibration" not in page and "Monte Carlo" not in page and "Peers" not in page


def test_table4_numbers_are_the_scores(scored):
    _, _, score, err = scored
    page = R.render_html(score, err)
    row = re.search(r"this run, exact truth: RMS</td>(.*?)</tr>", page).group(1)
    cells = [float(x) for x in re.findall(r"<td>([-0-9.]+)</td>", row)]
    want = [score.stats[a].rms_deg for a in ("roll", "pitch", "heading", "tilt", "heading_eps")]
    np.testing.assert_allclose(cells, want, atol=5e-4)
    assert "0.680" in page and "1.300" in page  # the paper's table 4 beside it
    assert "1 Hz recorder, 20 ms clock mismatch" in page


def test_segment_table_lists_every_segment(scored):
    truth, _, score, err = scored
    page = R.render_html(score, err)
    table = re.search(r"<table class='seg'>(.*?)</table>", page, re.S).group(1)
    for i, name in enumerate(truth.segment_names):
        assert f"{i}: {name}" in table
    # a flown scenario's segment names carry their index ("0:cruise", runner.scenario.segment_name): shown once
    named = dataclasses.replace(truth, segment_names=[f"{i}:{n}" for i, n in enumerate(truth.segment_names)])
    score2, err2 = S.score_run(named, estimate_realistic(named, seed=1))
    table = re.search(r"<table class='seg'>(.*?)</table>", R.render_html(score2, err2), re.S).group(1)
    assert "0:level" in table and "0: 0:" not in table


def test_zoom_window_is_the_largest_roll_activity(scored):
    _, _, _, err = scored
    png, (t0, t1) = R.fig_zoom(err, 45.0)
    assert t1 - t0 == pytest.approx(45.0)
    assert t0 <= 10.0 and t1 >= 22.0  # contains the two rolls and the turn entry
    assert base64.b64decode(png).startswith(PNG_MAGIC)


def test_optional_sections(scored):
    truth, _, score, err = scored
    rows = []
    for d in (0.05, 0.1, 0.2):
        sc, _ = S.score_run(truth, estimate_euler_offset(truth, d_roll=d * DEG), S.ScoreConfig(paper_recorder=False))
        rows.append(sc.flat())
    gates = S.evaluate_gates(rows, {"roll_rms_p95_deg": 0.15, "roll_rms_p50_deg": 0.15})
    cal = [(-173.35, -173.12), (-136.91, -136.81), (-86.94, -86.84), (-43.07, -42.88), (29.50, 29.66), (89.83, 89.95)]
    page = R.render_html(
        score,
        err,
        calibration=cal,
        monte_carlo_rows=rows,
        gates=gates,
        peers={"paper9": score.flat(), "ablation <no mag>": rows[0]},
    )
    assert len(_pngs(page)) == 4
    assert "Compass calibration" in page and "Monte Carlo (3 runs)" in page
    assert page.count("class='fail'") == 1 and page.count("class='pass'") == 1
    assert "ablation &lt;no mag&gt;" in page
    # the table-3 arithmetic: -173.12 - -173.35 = 0.23
    assert "<td>0.23</td>" in page
    # the statistics over the runs, as the console prints them (the figures are one seed's)
    runs = re.search(r"<table class='runs'>(.*?)</table>", page, re.S).group(1)
    row = re.search(r"<tr><td class='txt'>roll_rms_deg</td>(.*?)</tr>", runs, re.S).group(1)
    worst = max(r["roll_rms_deg"] for r in rows)
    assert f"<td>{R._fmt(worst)}</td>" in row and f"<td>{len(rows)}</td>" in row


def test_calibration_rows_wrap_and_offset():
    rows, summ = R.calibration_rows([(179.9, -179.9), (10.0, 10.2)])
    assert rows[0][3] == pytest.approx(0.2)  # across +-180, not -359.8
    assert summ["fixed_offset_deg"] == pytest.approx(0.2)
    assert summ["max_relative_deg"] == pytest.approx(0.0, abs=1e-9)


def test_write_report_is_atomic_and_refuses_overwrite(scored, tmp_path):
    _, _, score, err = scored
    page = R.render_html(score, err)
    out = R.write_report(tmp_path / "sub" / "report.html", page)
    assert out.read_text(encoding="utf-8") == page
    with pytest.raises(FileExistsError, match="refusing to overwrite"):
        R.write_report(out, "other")
    assert out.read_text(encoding="utf-8") == page
    R.write_report(out, "other", overwrite=True)
    assert out.read_text(encoding="utf-8") == "other"
    assert sorted(p.name for p in out.parent.iterdir()) == ["report.html"]


def test_long_flight_decimation_keeps_spikes():
    """A one-sample 3 deg spike in an hour at 200 Hz must survive the min/max decimation."""
    n = 720_000
    t = np.arange(n) / 200.0
    y = np.zeros(n)
    y[123_457] = 3.0
    tt, yy = R._minmax(t, y)
    assert tt.size < 20_000
    assert yy.max() == 3.0


def test_runs_table_carries_the_gated_metrics_as_the_console_does(scored):
    """The report's "over N runs" table shows what the console's does: the main metrics, every gated one
    (here the tilt p95, not among the main five's Euler angles), then the rest the runs carry."""
    from runner.mc_table import runs_table_columns

    truth, _, score, err = scored
    rows = []
    for d in (0.05, 0.1):
        sc, _ = S.score_run(truth, estimate_euler_offset(truth, d_roll=d * DEG), S.ScoreConfig(paper_recorder=False))
        rows.append({**sc.flat(), "swing_max_relative_deg": 0.04 + d})
    gates = S.evaluate_gates(rows, {"heading_eps_rms_p95_deg": 0.3, "swing_max_relative_max_deg": 0.5})
    page = R.render_html(score, err, monte_carlo_rows=rows, gates=gates)
    runs = re.search(r"<table class='runs'>(.*?)</table>", page, re.S).group(1)
    shown = re.findall(r"<tr><td class='txt'>([a-z_0-9]+)</td>", runs)
    cols = [k for k, _ in runs_table_columns(rows, gates)]
    assert shown == cols
    assert "swing_max_relative_deg" in shown and "heading_eps_rms_deg" in shown
    must = [k for k, _ in runs_table_columns(rows, gates, rest=False)]
    assert must[:5] == ["roll_rms_deg", "pitch_rms_deg", "heading_rms_deg", "tilt_rms_deg", "heading_eps_rms_deg"]
    assert must[5:] == ["swing_max_relative_deg"]  # the gated metric beyond the main five, before the rest
    assert "air_rejected_frac" not in shown  # no run carries it as a number


def test_segment_table_says_never_for_an_error_that_never_recovers():
    """A segment whose tilt error stays above the threshold to the end reads "never", as the caption says
    (a dash is for what does not apply)."""
    from synth_truth import estimate_eps, estimate_times

    truth = make_truth()
    t = estimate_times(truth)
    eps = np.column_stack([np.where(t > 55.0, 1.0 * DEG, 0.0), np.zeros_like(t), np.zeros_like(t)])
    score, err = S.score_run(truth, estimate_eps(truth, eps))
    table = re.search(r"<table class='seg'>(.*?)</table>", R.render_html(score, err), re.S).group(1)
    rows = [re.findall(r"<td[^>]*>(.*?)</td>", r) for r in re.findall(r"<tr>(.*?)</tr>", table, re.S)[1:]]
    by_name = {r[0]: r[-2:] for r in rows}
    assert by_name["3: pullup"] == ["never", "0.000"]  # the tilt never recovers; the heading was never off
    assert by_name["4: level"] == ["–", "–"]  # the last segment has no recovery to measure
    assert by_name["0: level"] == ["0.000", "0.000"]
