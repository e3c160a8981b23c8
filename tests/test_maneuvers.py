"""Each maneuver of every shipped sortie reaches its targets (issue 2's figures), checked from truth."""

from __future__ import annotations

import datetime
import math

import numpy as np
import pytest
from flights import flown

from ahrs.rotations import euler_from_quat

SORTIES = ["demo", "flight1", "flight2", "flight3"]


def _wrap180(a):
    return (a + 180.0) % 360.0 - 180.0


def _segment_views(name):
    res = flown(name)
    tr = res.truth
    e = euler_from_quat(tr.q_nb)
    roll, pitch, hdg = np.degrees(e.roll), np.degrees(e.pitch), np.degrees(e.heading)
    for i, seg in enumerate(res.scenario.segments):
        idx = np.flatnonzero(tr.segment == i)
        assert idx.size > 0, f"{name}: segment {i} ({seg.type}) was never flown"
        yield i, seg, idx, tr, roll, pitch, hdg


def _roll_turned(roll_deg):
    return np.unwrap(np.radians(roll_deg))


def check_segment(seg, idx, tr, roll, pitch, hdg) -> list[str]:
    """Return the list of target violations of one segment (empty when it was flown as specified)."""
    bad = []
    r, p, h = roll[idx], pitch[idx], hdg[idx]
    t = tr.t_s[idx]
    alt = tr.alt[idx]
    entry_h, exit_h = h[0], h[-1]
    t_ = seg.type
    if t_ in ("aileron_roll", "barrel_roll", "hesitation_roll"):
        turned = math.degrees(_roll_turned(r)[-1] - _roll_turned(r)[0])
        want = 360.0 * seg.rolls * (1 if seg.direction == "right" else -1)
        if abs(turned - want) > 5.0:
            bad.append(f"rolled {turned:.1f} deg, wanted {want:.0f} within 5")
    if t_ == "hesitation_roll":
        p_dps = np.degrees(tr.omega_ib_b[idx, 0])
        still = np.abs(p_dps) < 10.0
        edges = np.flatnonzero(np.diff(still.astype(int)) == 1)
        pauses = sum(1 for k in edges if still[k + 1: k + 1 + int(0.3 / tr.dt)].all())
        if pauses < seg.points * seg.rolls - 1:
            bad.append(f"{pauses} pauses, wanted {seg.points * seg.rolls}")
    if t_ == "level_turn" and seg.bank_deg is not None:
        target = seg.bank_deg * (1 if seg.direction == "right" else -1)
        near = np.flatnonzero(np.abs(r - target) < 1.0)
        if near.size == 0:
            bad.append("never reached the bank")
        else:
            hold = r[near[0]: near[-1] + 1]
            if np.abs(hold - target).max() > 3.0:
                bad.append(f"bank strayed {np.abs(hold - target).max():.1f} deg from {target}")
            a = alt[near[0]: near[-1] + 1]
            if np.abs(a - alt[0]).max() > 100.0:
                bad.append(f"altitude strayed {np.abs(a - alt[0]).max():.0f} m")
    if t_ in ("level_turn", "climbing_turn") and seg.heading_change_deg is not None:
        turned = abs(math.degrees(np.unwrap(np.radians(h))[-1] - np.unwrap(np.radians(h))[0]))
        if abs(turned - seg.heading_change_deg) > 5.0:
            bad.append(f"turned {turned:.1f} deg, wanted {seg.heading_change_deg}")
    if t_ == "climbing_turn":
        gamma = np.degrees(np.arcsin(np.clip(-tr.v_n[idx, 2] / np.linalg.norm(tr.v_n[idx], axis=1), -1, 1)))
        target = seg.bank_deg * (1 if seg.direction == "right" else -1)
        near = np.flatnonzero(np.abs(r - target) < 2.0)
        mid = gamma[near[0]: near[-1] + 1] if near.size else gamma
        if abs(np.median(mid) - seg.climb_angle_deg) > 2.0:
            bad.append(f"flight-path angle {np.median(mid):.1f}, wanted {seg.climb_angle_deg}")
    if t_ == "loop" and (abs(_wrap180(exit_h - entry_h)) > 10.0 or abs(p[-1] - p[0]) > 10.0):
        bad.append(f"exit heading/pitch off by {_wrap180(exit_h - entry_h):.1f}/{p[-1] - p[0]:.1f} deg")
    if t_ == "cuban_eight":
        # it leaves slower than it entered, so compare the flight path, not the pitch attitude
        gam = np.degrees(np.arcsin(np.clip(-tr.v_n[idx, 2] / np.linalg.norm(tr.v_n[idx], axis=1), -1, 1)))
        if abs(_wrap180(exit_h - entry_h)) > 10.0 or abs(gam[-1] - gam[0]) > 10.0:
            bad.append(f"exit heading/path off by {_wrap180(exit_h - entry_h):.1f}/{gam[-1] - gam[0]:.1f} deg")
    if t_ in ("loop", "cuban_eight"):
        if p.max() < 80 or p.min() > -40:
            bad.append("did not loop through the vertical")
    if t_ in ("immelmann", "split_s"):
        if abs(abs(_wrap180(exit_h - entry_h)) - 180.0) > 10.0:
            bad.append(f"heading changed {_wrap180(exit_h - entry_h):.1f}, wanted 180 within 10")
        if (alt[-1] - alt[0]) * (1 if t_ == "immelmann" else -1) < 1000.0:
            bad.append(f"altitude change {alt[-1] - alt[0]:.0f} m has the wrong sign or is too small")
    if t_ == "inverted":
        inv = np.abs(r) > 175.0
        longest = np.max(np.diff(np.flatnonzero(np.diff(np.r_[0, inv.astype(int), 0]) != 0))[::2], initial=0)
        if longest * tr.dt < seg.hold_s - 1.0:  # the roll in and out take the edges of the hold
            bad.append(f"inverted within 5 deg for {longest * tr.dt:.1f} s, wanted {seg.hold_s}")
    if t_ == "vertical_climb" and p.max() < seg.pitch_deg - 1.5:
        bad.append(f"max pitch {p.max():.1f}, wanted >= {seg.pitch_deg}")
    if t_ == "wind_up_turn" and tr.nz_g[idx].max() < 0.8 * seg.g_end:
        bad.append(f"max load {tr.nz_g[idx].max():.1f} g, wanted {seg.g_end}")
    if t_ == "speed_change" and abs(tr.tas[idx][-1] - seg.tas_mps) > 3.0:
        bad.append(f"ended at {tr.tas[idx][-1]:.1f} m/s, wanted {seg.tas_mps}")
    if t_ == "cruise" and seg.alt_m is None and t[-1] - t[0] > 15:
        late = idx[t > t[0] + 10.0]
        if np.ptp(tr.alt[late]) > 60.0 or np.ptp(np.degrees(np.unwrap(np.radians(hdg[late])))) > 2.0:
            bad.append("did not hold altitude (60 m) and heading (2 deg)")
    return bad


@pytest.mark.parametrize("name", SORTIES)
def test_every_segment_reaches_its_targets(name):
    failures = []
    for i, seg, idx, tr, roll, pitch, hdg in _segment_views(name):
        for msg in check_segment(seg, idx, tr, roll, pitch, hdg):
            failures.append(f"{name} segment {i} ({seg.type}): {msg}")
    assert not failures, "\n".join(failures)


def test_checks_can_fail():
    """The target checks are live: a roll segment judged against the wrong count is reported."""
    res = flown("demo")
    i = next(k for k, s in enumerate(res.scenario.segments) if s.type == "aileron_roll")
    seg = res.scenario.segments[i].model_copy(update={"rolls": 2.0})
    tr = res.truth
    e = euler_from_quat(tr.q_nb)
    idx = np.flatnonzero(tr.segment == i)
    msgs = check_segment(seg, idx, tr, np.degrees(e.roll), np.degrees(e.pitch), np.degrees(e.heading))
    assert any("rolled" in m for m in msgs)


def test_sorties_are_the_papers():
    """Sortie shapes of the paper's section 5: long enough, with the attitudes its figures show."""
    for name in ("flight1", "flight2", "flight3"):
        tr = flown(name).truth
        assert tr.t_s[-1] >= 1800.0
    e1 = euler_from_quat(flown("flight1").truth.q_nb)
    assert np.degrees(np.abs(e1.roll)).max() > 175 and np.degrees(e1.pitch).max() > 80
    t1 = flown("flight1").truth
    fig8 = (t1.t_s >= 2005) & (t1.t_s <= 2050)
    assert abs(np.unwrap(e1.roll[fig8])[-1] - np.unwrap(e1.roll[fig8])[0]) > np.radians(350)
    assert np.ptp(np.degrees(e1.pitch[fig8])) > 10
    e2 = euler_from_quat(flown("flight2").truth.q_nb)
    r2 = np.degrees(np.abs(e2.roll))
    assert 55 < np.percentile(r2, 99) < 70 and np.degrees(np.abs(e2.pitch)).max() < 25
    e3 = euler_from_quat(flown("flight3").truth.q_nb)
    t3 = flown("flight3").truth
    assert (np.degrees(e3.pitch) > 85).sum() * t3.dt > 60  # near-vertical for more than a minute in all
    assert (np.degrees(np.abs(e3.roll)) > 175).sum() * t3.dt > 200


def test_segment_loads_compare_the_g_held_with_the_request():
    """The g asked (a figure's g, its default, a wind-up turn's larger end; none for a turn by bank) against the
    g the segment held for a second (its highest 1-s mean of nz) and its peak, and a warning only beyond the
    tolerances, short (15 %) or over (50 %, a segment's recovery may pull harder): a one-sample spike does not
    warn."""
    from types import SimpleNamespace

    from runner.scenario import Scenario
    from runner.segment_loads import G_OVERSHOOT, G_TOLERANCE, HOLD_S, held_load, load_warnings, segment_loads

    sc = Scenario.model_validate({
        "name": "g", "aircraft": "f16",
        "start": {"lat_deg": 40, "lon_deg": 116, "alt_m": 5000, "tas_mps": 250, "heading_deg": 0,
                  "date": datetime.date(2026, 6, 15)},
        "segments": [{"type": "loop"}, {"type": "wind_up_turn", "g_start": 6, "g_end": 2, "duration_s": 5},
                     {"type": "level_turn", "bank_deg": 60, "duration_s": 5}, {"type": "immelmann", "g": 5.5},
                     {"type": "barrel_roll"}]})
    held = [5.0 * (1 + G_OVERSHOOT) - 0.01, 6.0 * (1 + G_OVERSHOOT) + 0.06, 2.0, 4.6, 3.0 * (1 - G_TOLERANCE) + 0.01]
    fs = 100.0
    n = 300  # 3 s per segment: 1 g, then the held g for 1.5 s, then 1.5 g
    nz = np.concatenate([np.r_[np.ones(75), np.full(150, h), np.full(75, 1.5)] for h in held])
    nz[4 * n + 280] = 9.0  # a one-sample spike at the barrel roll's end
    truth = SimpleNamespace(segment=np.repeat(np.arange(5), n), nz_g=nz, t_s=np.arange(5 * n) / fs,
                            segment_names=[f"{i}:{s.type}" for i, s in enumerate(sc.segments)])
    loads = segment_loads(truth, sc.segments)
    assert [(x.index, x.requested_g) for x in loads] == [(0, 5.0), (1, 6.0), (3, 5.5), (4, 3.0)]
    np.testing.assert_allclose([x.held_g for x in loads], [held[0], held[1], held[3], held[4]], atol=1e-9)
    assert [x.peak_g for x in loads] == [held[0], held[1], held[3], 9.0]
    warn = load_warnings(loads)
    assert len(warn) == 2, warn
    assert warn[0].startswith(f"segment 1 (1:wind_up_turn) asked for 6 g and held 9.06 g for {HOLD_S:g} s (+51.0 %;")
    assert warn[1].startswith("segment 3 (3:immelmann) asked for 5.5 g and held 4.60 g for 1 s (-16.4 %")
    # the mean over the hold does not depend on the sample rate, and a record shorter than it is averaged whole
    t = np.arange(0.0, 4.0, 0.01)
    x = np.where((t >= 1.0) & (t < 2.5), 4.0, 1.0)
    assert held_load(t, x) == pytest.approx(4.0) and held_load(t[::7], x[::7]) == pytest.approx(4.0, abs=0.03)
    assert held_load(t[:50], x[:50]) == pytest.approx(1.0)
    # a NaN sample spoils only the windows that hold it; with nothing finite the g held is NaN, and missed
    y = x.copy()
    y[150] = np.nan  # inside the 4-g stretch: its other windows still hold 4 g
    assert held_load(t, y) == pytest.approx(4.0, abs=0.05) and np.isfinite(held_load(t, y))
    assert math.isnan(held_load(t, np.full_like(t, np.nan)))
    from runner.segment_loads import SegmentLoad

    assert SegmentLoad(0, "0:loop", 5.0, float("nan"), float("nan")).missed


@pytest.mark.parametrize("name", ["demo", "flight1", "flight2", "flight3"])
def test_the_shipped_sorties_fly_the_g_they_ask_for(name):
    """Every shipped sortie's segments hold the load factor they ask for within the warning's tolerances, so
    `fly` and `run` print no load-factor warning for them (the smallest margin: demo's vertical climb, 4.77 of
    5.5 g)."""
    from runner.segment_loads import load_warnings, segment_loads

    res = flown(name)
    loads = segment_loads(res.truth, res.scenario.segments)
    assert load_warnings(loads) == []
    assert all(x.held_g <= x.peak_g + 1e-9 for x in loads)
    if name == "flight3":
        assert len(loads) == 40 and min(x.held_g / x.requested_g for x in loads) < 0.92  # not a vacuous pass


def test_an_envelope_failure_shows_the_value_apart_from_the_limit():
    """999.96 m against a 1000 m floor read '1000 m is below the floor altitude 1000 m' (rounded to metres)."""
    from runner.autopilot import APState, Controller, SegmentFailed
    from runner.scenario import load_aircraft

    c = Controller(load_aircraft("f16"))
    ok = dict(t=0.0, roll=0.0, pitch=0.0, heading=0.0, p=0.0, q=0.0, alt=5000.0, hdot=0.0, tas=250.0, nz=1.0,
              alpha=0.05)
    c.check_envelope(APState(**ok))
    for change, text in ((dict(alt=999.96), "altitude 999.96 m is below the floor altitude 1000 m"),
                         (dict(tas=79.999), "true airspeed 79.999 m/s below 80 m/s"),
                         (dict(alpha=math.radians(26.04)), "angle of attack 26.04 deg past the 26 deg limit")):
        with pytest.raises(SegmentFailed, match=text):
            c.check_envelope(APState(**{**ok, **change}))
