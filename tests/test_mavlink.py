"""MAVLink output: a real pymavlink receiver on loopback (OS-chosen port), bounded in count and time."""

from __future__ import annotations

import argparse
import math
import socket
import threading
import time

import numpy as np
import pytest
from pymavlink import mavutil

from ahrs.rotations import euler_from_quat
from runner import mavlink_out
from runner.mavlink_out import DEFAULT_RATES, MavlinkError, stream
from tests.synth_truth import estimate_realistic, make_sensor_log, make_truth

DURATION_S = 10.0


@pytest.fixture(scope="module")
def run():
    truth = make_truth(duration_s=DURATION_S)
    log = make_sensor_log(truth)
    rng = np.random.default_rng(11)  # sensor noise: an exactly constant axis would read as a stuck sensor
    log.dtheta_b += rng.normal(scale=1e-6, size=log.dtheta_b.shape)
    log.dv_b += rng.normal(scale=1e-4, size=log.dv_b.shape)
    return truth, estimate_realistic(truth, seed=3), log


def _receiver():
    rx = mavutil.mavlink_connection("udpin:127.0.0.1:0")
    rx.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    return rx, rx.port.getsockname()[1]


def _receive(rx, done: threading.Event, max_msgs: int = 20000, max_s: float = 30.0) -> list:
    msgs, t0 = [], time.monotonic()
    while len(msgs) < max_msgs and time.monotonic() - t0 < max_s:
        m = rx.recv_match(blocking=True, timeout=0.3)
        if m is None:
            if done.is_set():
                break
            continue
        if m.get_type() != "BAD_DATA":
            msgs.append(m)
    return msgs


def _stream_to_receiver(run, tmp_path, speed, rates=None, source="estimate"):
    truth, est, log = run
    rx, port = _receiver()
    done = threading.Event()
    out = {}

    def send():
        try:
            out["stats"] = stream(
                truth,
                est,
                log,
                f"udpout:127.0.0.1:{port}",
                tmp_path / "run.tlog",
                speed=speed,
                rates=rates,
                attitude_source=source,
            )
        finally:
            done.set()

    th = threading.Thread(target=send, daemon=True)
    th.start()
    msgs = _receive(rx, done)
    th.join(timeout=30.0)
    rx.close()
    assert not th.is_alive()
    return msgs, out["stats"]


def test_types_rates_values_sequence(run, tmp_path):
    truth, est, log = run
    msgs, stats = _stream_to_receiver(run, tmp_path, speed=0.0)
    types = {m.get_type() for m in msgs}
    assert types == set(DEFAULT_RATES)
    # nothing lost on loopback, and the per-type counts match the rates over the stream
    assert len(msgs) == stats.n_sent
    span = est.t_s[-1] - est.t_s[0]
    for name, hz in DEFAULT_RATES.items():
        n = sum(m.get_type() == name for m in msgs)
        assert abs(n - hz * span) <= 1.5, (name, n, hz * span)
    # values: ATTITUDE carries the estimate at its time stamp
    e = euler_from_quat(est.q_nb)
    for m in [m for m in msgs if m.get_type() == "ATTITUDE"][::7]:
        k = int(np.argmin(np.abs(est.t_s - m.time_boot_ms / 1000.0)))
        assert abs(est.t_s[k] * 1000.0 - m.time_boot_ms) < 1.0
        assert m.roll == pytest.approx(e.roll[k], abs=1e-6)
        assert m.pitch == pytest.approx(e.pitch[k], abs=1e-6)
        d = (m.yaw - e.heading[k] + math.pi) % (2 * math.pi) - math.pi
        assert abs(d) < 1e-6
    # AHRS2 is truth: differs from the estimate by the estimate's (known, small, nonzero) error
    ahrs2 = [m for m in msgs if m.get_type() == "AHRS2"]
    assert all(abs(m.roll) <= math.pi for m in ahrs2)
    # HIGHRES_IMU: rates from the log's increments
    imu = [m for m in msgs if m.get_type() == "HIGHRES_IMU"][5]
    j = int(np.argmin(np.abs(log.t_s - imu.time_usec * 1e-6)))
    dt = log.t_s[j] - log.t_s[j - 1]
    assert imu.xgyro == pytest.approx(log.dtheta_b[j, 0] / dt, abs=1e-5)
    assert imu.zacc == pytest.approx(log.dv_b[j, 2] / dt, rel=1e-5)
    # sequence numbers increment by one mod 256
    seq = np.array([m.get_seq() for m in msgs])
    assert np.all(np.diff(seq) % 256 == 1)
    assert seq.max() == 255 and seq.min() == 0  # wrapped


def test_truth_source_and_pacing(run, tmp_path):
    truth, est, log = run
    rates = {"HEARTBEAT": 1.0, "ATTITUDE": 10.0}
    t0 = time.monotonic()
    msgs, stats = _stream_to_receiver(run, tmp_path, speed=8.0, rates=rates, source="truth")
    wall = time.monotonic() - t0
    assert wall >= DURATION_S / 8.0 * 0.9  # paced, not as fast as possible
    assert {m.get_type() for m in msgs} == {"HEARTBEAT", "ATTITUDE"}
    et = euler_from_quat(truth.q_nb)
    for m in [m for m in msgs if m.get_type() == "ATTITUDE"][::5]:
        i = int(np.searchsorted(truth.t_s, m.time_boot_ms / 1000.0 + 1e-9, side="right") - 1)
        assert m.roll == pytest.approx(et.roll[i], abs=1e-6)


def test_tlog_reads_back(run, tmp_path):
    _, est, _ = run
    msgs, stats = _stream_to_receiver(run, tmp_path, speed=0.0)
    tlog = tmp_path / "run.tlog"
    assert stats.tlog_path == tlog and tlog.is_file()
    assert not list(tmp_path.glob(".*.part"))
    rd = mavutil.mavlink_connection(str(tlog))
    back = []
    while True:
        m = rd.recv_match()
        if m is None:
            break
        back.append(m)
    assert len(back) == stats.n_sent
    assert [m.get_type() for m in back] == [m.get_type() for m in msgs]
    stamps = np.array([m._timestamp for m in back])
    assert np.all(np.diff(stamps) >= 0)
    assert stamps[-1] - stamps[0] == pytest.approx(est.t_s[-1] - est.t_s[0], abs=0.05)  # run pace in the file
    # and the tlog importer reads it as a sensor log with the ATTITUDE reference
    from runner.log_import import import_log

    imp = import_log(tlog)
    assert imp.report.format == "tlog" and imp.reference is not None
    assert imp.report.imu.startswith("HIGHRES_IMU")
    assert abs(imp.meta.lat_deg - 45.0) < 0.5  # GLOBAL_POSITION_INT (no GPS_RAW_INT in the stream)


def test_existing_tlog_not_overwritten(run, tmp_path):
    truth, est, log = run
    p = tmp_path / "run.tlog"
    p.write_bytes(b"mine")
    with pytest.raises(MavlinkError, match="exists"):
        stream(truth, est, log, None, p, speed=0.0)
    assert p.read_bytes() == b"mine"


@pytest.mark.parametrize("addr", ["127.0.0.1:14550", "udpout:127.0.0.1", "serial:/dev/x:1"])
def test_bad_address(run, addr):
    truth, est, log = run
    with pytest.raises(MavlinkError, match="address"):
        stream(truth, est, log, addr, None)


def test_cli_hook(run, tmp_path):
    truth, est, log = run
    p = argparse.ArgumentParser()
    mavlink_out.add_mavlink_args(p)
    assert mavlink_out.run_mavlink(p.parse_args([]), tmp_path, truth, est, log) is None
    rx, port = _receiver()
    args = p.parse_args(["--mavlink", f"udpout:127.0.0.1:{port}", "--mavlink-speed", "0"])
    st = mavlink_out.run_mavlink(args, tmp_path, truth, est, log)
    rx.close()
    assert (tmp_path / "mavlink.tlog").is_file() and st.n_sent > 100


@pytest.mark.parametrize("addr", ["udpout:127.0.0.1:14550", "udpin:0.0.0.0:14550", "tcp:localhost:5760",
                                  "tcpin:127.0.0.1:1"])
def test_check_address_accepts_addresses(addr):
    mavlink_out.check_address(addr)


@pytest.mark.parametrize("addr", ["bogus:thing", "udpout:127.0.0.1:99999", "udpout:127.0.0.1:0", "serial:/dev/x:1",
                                  "udpout:127.0.0.1"])
def test_check_address_refuses_in_one_line(addr):
    """What ``run --mavlink`` checks before it flies (it used to find out after the run)."""
    with pytest.raises(ValueError, match="not a MAVLink address; allowed: udpout:HOST:PORT") as exc:
        mavlink_out.check_address(addr)
    assert "\n" not in str(exc.value)
