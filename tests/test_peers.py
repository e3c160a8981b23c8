"""The imufusion peer on a short synthetic fighter flight (tests/ahrs_synth.py): convention mapping, Estimate
shape, scoring through runner.scoring, the gain sweep and the peer ratio."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ahrs.ekf import EkfSettings
from ahrs.rotations import Euler, euler_from_quat, quat_from_euler
from ahrs.run import run_ahrs
from ahrs.sensor_log import SensorLog, SensorMeta
from runner.peers import FusionSettings, compare_peers, run_imufusion, sweep_gain
from sensors.truth import Truth
from tests.ahrs_synth import CRUISE, ROLL, TABLE12, TURN, synth

PROFILE = [(CRUISE, 12.0), (ROLL, 2.3, 180.0), (CRUISE, 6.0), (TURN, 16.0, 4.0), (CRUISE, 6.0)]


def _truth(run) -> Truth:
    n = len(run.log)
    z3 = np.zeros((n, 3))
    z = np.zeros(n)
    return Truth(
        t_s=run.log.t_s.copy(),
        lat=run.lat,
        lon=run.lon,
        alt=run.alt,
        v_n=z3,
        q_nb=run.q_nb,
        omega_ib_b=z3,
        omega_dot_ib_b=z3,
        f_b=z3,
        earth_angle=z,
        tas=z,
        alt_pressure=run.alt.copy(),
        mach=z,
        alpha=z,
        beta=z,
        nz_g=z,
        wind_n=z3,
        segment=np.zeros(n, np.int64),
        segment_names=["all"],
        on_ground=np.zeros(n, bool),
    )


@pytest.fixture(scope="module")
def flight():
    run = synth(PROFILE, TABLE12, seed=4)
    return run, _truth(run)


FOG_FUSION = FusionSettings(gyroscope_range_deg_s=EkfSettings().gyro_range_deg_s)


def _static_log(q_nb: np.ndarray, n: int = 2000, rate: float = 100.0) -> tuple[SensorLog, SensorMeta]:
    """A vehicle at rest at attitude q_nb: specific force -C_bn g, body field C_bn m_n (no noise)."""
    from ahrs.geomag import decimal_year, field_n
    from ahrs.rotations import dcm_from_quat

    meta = SensorMeta(lat_deg=47.0, lon_deg=8.0, date=__import__("datetime").date(2025, 6, 1), imu_rate_hz=rate)
    C_bn = dcm_from_quat(q_nb).T
    m_n = field_n(math.radians(47.0), math.radians(8.0), 0.0, decimal_year(meta.date))
    t = np.arange(n) / rate
    f = C_bn @ np.array([0.0, 0.0, -9.80665])
    log = SensorLog(
        t_s=t,
        dtheta_b=np.zeros((n, 3)),
        dv_b=np.tile(f / rate, (n, 1)),
        mag_b=np.tile(C_bn @ m_n, (n, 1)),
        tas=np.full(n, np.nan),
        alt=np.full(n, np.nan),
        temp_c=np.full(n, np.nan),
    )
    return log, meta


@pytest.mark.parametrize(
    "roll,pitch,heading", [(30.0, 0.0, 0.0), (0.0, -20.0, 0.0), (10.0, 15.0, 120.0), (-40.0, 5.0, 250.0)]
)
def test_convention_mapping_static(roll, pitch, heading):
    """NED/FRD mapping and the declination: Fusion settles on the attitude the static sensors imply."""
    q = quat_from_euler(Euler(roll=math.radians(roll), pitch=math.radians(pitch), heading=math.radians(heading)))
    log, meta = _static_log(q)
    est = run_imufusion(log, meta)
    e = euler_from_quat(est.q_nb[-1])
    assert math.degrees(e.roll) == pytest.approx(roll, abs=0.2)
    assert math.degrees(e.pitch) == pytest.approx(pitch, abs=0.2)
    d = (math.degrees(e.heading) - heading + 180.0) % 360.0 - 180.0
    assert abs(d) < 0.3


def test_gyro_sign():
    """A pure body-z rate turns the heading the right way (FRD: positive z rate = nose right)."""
    q0 = quat_from_euler(Euler(roll=0.0, pitch=0.0, heading=0.0))
    log, meta = _static_log(q0, n=800)
    rate = 100.0
    log.dtheta_b[:, 2] = math.radians(10.0) / rate
    log.mag_b[:] = np.nan  # gyro + accelerometer only: the heading follows the gyro
    est = run_imufusion(log, meta, FusionSettings(use_mag=False))
    h = np.unwrap(euler_from_quat(est.q_nb).heading)
    # Fusion holds the heading at zero during its 3 s start-up without a magnetometer; then +10 deg/s
    assert math.degrees(h[-1] - h[400]) == pytest.approx(10.0 * (len(log) - 1 - 400) / rate, rel=0.01)


def test_estimate_shape_and_scoring(flight):
    run, truth = flight
    est = run_imufusion(run.log, run.meta, FOG_FUSION)
    n = len(run.log)
    assert est.q_nb.shape == (n, 4) and est.t_s.shape == (n,) and est.P_att_n.shape == (n, 3, 3)
    assert np.all(np.isnan(est.sigma_att_n)) and np.all(np.isnan(est.P_att_n))
    assert np.allclose(np.linalg.norm(est.q_nb, axis=1), 1.0)
    from runner.scoring import score_run

    score, err = score_run(truth, est)
    for ax in ("roll", "pitch", "heading"):
        assert math.isfinite(score.stats[ax].rms_deg) and score.stats[ax].rms_deg > 0.0
    assert score.stats["tilt"].rms_deg < 10.0  # a working peer, not a broken mapping (that gives tens of deg)


def test_sweep_and_ratio(flight):
    run, truth = flight
    sweep = sweep_gain(run.log, run.meta, lambda t: run.q_nb, gains=(0.05, 0.2, 1.0), settings=FOG_FUSION)
    assert sweep.best_gain in (0.05, 0.2, 1.0)
    assert sweep.rms_deg[sweep.best_gain] == min(sweep.rms_deg.values())
    assert len(set(sweep.rms_deg.values())) == 3  # the gain matters
    peer = run_imufusion(run.log, run.meta, sweep.settings)
    settings = dataclasses.replace(EkfSettings(), coning_compensation=False)
    ours = run_ahrs(run.log, run.meta, settings)
    cmp = compare_peers(truth, ours, peer)
    assert set(cmp.ratio) == {"roll", "pitch", "heading", "tilt"}
    for ax, r in cmp.ratio.items():
        assert math.isfinite(r) and r == pytest.approx(cmp.peer_rms_deg[ax] / cmp.ours_rms_deg[ax])
    print("\n" + cmp.table())
    print("gain sweep:", sweep.rms_deg)
    # on table-1/2 sensors through a 180 deg/s roll and a 4 g turn the paper's filter beats Fusion's fixed gain
    assert cmp.ratio["tilt"] > 1.5  # measured 3.4 (seed 4; roll 3.6, pitch 2.7, heading 28.6)
