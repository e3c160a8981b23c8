"""runner.rerun_log: save an .rrd from a synthetic run and read it back with Rerun's own chunk API."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from synth_truth import EST_DECIM, estimate_realistic, make_sensor_log, make_truth

from ahrs.rotations import dcm_from_quat, quat_from_xyzw
from runner import rerun_log as RL

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402


@pytest.fixture(scope="module")
def run():
    truth = make_truth(duration_s=30.0)
    est = estimate_realistic(truth, seed=3)
    return truth, est, make_sensor_log(truth)


@pytest.fixture(scope="module")
def saved(run, tmp_path_factory):
    truth, est, slog = run
    path = tmp_path_factory.mktemp("rrd") / "recording.rrd"
    events = [(1.0, "run started"), (12.5, "WARN", "something odd"), {"t_s": 29.0, "text": "done"}]
    RL.log_run(truth, est, slog, events, f"save {path}", rate_3d_hz=20.0, recording_id="test-run")
    reader = RrdReader(path)
    rows: Counter = Counter()
    static: set = set()
    chunks = reader.stream().to_chunks()
    for ch in chunks:
        if ch.is_static:
            static.add(ch.entity_path)
        else:
            rows[ch.entity_path] += ch.num_rows
    return path, reader, rows, static, chunks


def test_file_complete_with_recording_and_blueprint(saved):
    path, reader, *_ = saved
    assert path.exists() and path.stat().st_size > 10_000
    recs = reader.recordings()
    assert len(recs) == 1 and recs[0].recording_id == "test-run" and recs[0].application_id == "ahrs-testbed"
    assert len(reader.blueprints()) == 1
    assert not list(path.parent.glob(".*.tmp"))  # nothing half-written left behind


def test_entities_and_row_counts(saved, run):
    truth, est, slog = run
    _, _, rows, static, _ = saved
    n = len(est)
    for ent in ("attitude_deg/roll", "attitude_deg/pitch", "attitude_deg/heading"):
        assert rows[f"/{ent}"] == n
    for ent in ("roll", "pitch", "heading", "tilt", "eps_D"):
        assert rows[f"/error_deg/{ent}"] == n
    for ent in ("gyro_dps", "accel_mps2", "tas_mps", "alt_m", "temp_c"):
        assert rows[f"/sensors/{ent}"] == len(slog)
    assert rows["/sensors/mag_uT"] == int(np.all(np.isfinite(slog.mag_b), axis=1).sum())
    assert rows["/innovations/accel_mps2"] == int(np.all(np.isfinite(est.innov_accel_b), axis=1).sum())
    assert rows["/innovations/mag_nT"] == int(np.all(np.isfinite(est.innov_mag_b), axis=1).sum())
    assert rows["/gating/accel"] == int(est.rejected_accel.sum()) > 0
    assert rows["/gating/mag"] == 0
    n3 = len(np.arange(0, n, 10))  # 200 Hz thinned to 20 Hz
    for ent in ("/world/aircraft", "/attitude/truth", "/attitude/estimate"):
        assert rows[ent] == n3
    n_seg = int(np.count_nonzero(np.diff(truth.segment))) + 1
    assert rows["/maneuver/segment"] == n_seg == 3  # 30 s: level, roll, turn
    # 3 run events + segment starts + one gate-rejection run
    assert rows["/events"] == 3 + n_seg + 1
    for ent in ("/world/path", "/world/aircraft/mesh", "/attitude/truth/mesh", "/attitude/estimate/mesh", "/world"):
        assert ent in static


def test_scalar_values_round_trip(saved, run):
    """The roll plot holds [truth, estimate] in degrees at the estimate times."""
    est = run[1]
    chunks = saved[4]
    ch = [c for c in chunks if c.entity_path == "/attitude_deg/roll" and not c.is_static]
    tab = [c.to_record_batch() for c in ch]
    names = tab[0].schema.names
    scal = [nm for nm in names if nm.endswith("Scalars:scalars")]
    assert scal, names
    vals = np.concatenate([np.array(b.column(scal[0]).to_pylist(), dtype=float) for b in tab])
    assert vals.shape == (len(est), 2)
    from ahrs.rotations import euler_from_quat

    np.testing.assert_allclose(vals[:, 1], np.rad2deg(euler_from_quat(est.q_nb).roll), atol=1e-9)
    assert np.nanmax(np.abs(vals[:, 0] - vals[:, 1])) < 5.0


def test_refuses_to_overwrite(saved, run):
    path = saved[0]
    truth, est, slog = run
    with pytest.raises(FileExistsError, match="refusing to overwrite"):
        RL.log_run(truth, est, slog, None, ["save", str(path)])


def test_parse_target():
    assert RL.parse_target("spawn") == RL.RerunTarget("spawn")
    assert RL.parse_target("spawn 9900") == RL.RerunTarget("spawn", "9900")
    assert RL.parse_target(["save", "a/b.rrd"]) == RL.RerunTarget("save", "a/b.rrd")
    assert RL.parse_target("connect") == RL.RerunTarget("connect", RL.DEFAULT_CONNECT_URL)
    assert RL.parse_target("connect rerun+http://h:1/proxy").arg == "rerun+http://h:1/proxy"
    for bad in ("", "save", "save x.txt", "spawn now", "spawn 0", "spawn 70000", "stream x"):
        with pytest.raises(ValueError, match="--rerun"):
            RL.parse_target(bad)


def test_display_frame_is_enu():
    """Flying north climbs +y, east +x, climbing +z; level heading 90 deg puts the nose on +x."""
    truth = make_truth(duration_s=8.0)  # level, heading 30 deg
    p, q_db = RL.display_frame(truth)
    d = p[-1] - p[0]
    hdg = np.arctan2(d[0], d[1])
    assert np.rad2deg(hdg) == pytest.approx(30.0, abs=0.01)
    assert abs(d[2]) < 10.0  # flat within Earth curvature over 1.6 km
    nose_d = dcm_from_quat(q_db[0]) @ [1.0, 0.0, 0.0]
    np.testing.assert_allclose(nose_d, [np.sin(np.deg2rad(30)), np.cos(np.deg2rad(30)), 0.0], atol=1e-12)
    down_d = dcm_from_quat(q_db[0]) @ [0.0, 0.0, 1.0]
    np.testing.assert_allclose(down_d, [0.0, 0.0, -1.0], atol=1e-12)
    assert np.linalg.det(RL.C_DN) == pytest.approx(1.0)


def test_mesh_is_an_aircraft():
    v, t = RL.aircraft_mesh(15.0)
    assert v.shape[1] == 3 and t.shape[1] == 3 and t.max() < len(v)
    assert v[:, 0].max() == pytest.approx(7.5) and v[:, 0].min() == pytest.approx(-7.5)
    assert v[:, 2].min() < -3.0  # the fin points up (-z in FRD)
    assert np.ptp(v[:, 1]) == pytest.approx(9.4, abs=0.01)  # wing span


def test_transform_quaternions_are_display_attitudes(saved, run):
    _, est, _ = run
    chunks = [c for c in saved[4] if c.entity_path == "/attitude/estimate" and not c.is_static]
    b = chunks[0].to_record_batch()
    qcol = [nm for nm in b.schema.names if nm.endswith("quaternion")]
    assert qcol, b.schema.names
    q = quat_from_xyzw(np.array(b.column(qcol[0]).to_pylist()[0], dtype=float))
    want = RL.quat_display(est.q_nb[0])
    assert abs(abs(q @ want) - 1.0) < 1e-6
    assert EST_DECIM == 4



def _rerun_binary():
    """The ``rerun`` CLI binary itself (the venv's ``rerun`` script is a Python wrapper that starts it as a
    child, which a signal to the wrapper would leave running)."""
    from pathlib import Path

    rerun_cli = pytest.importorskip("rerun_cli")
    exe = Path(rerun_cli.__file__).with_name("rerun")
    if not exe.exists():
        pytest.skip("the rerun CLI binary is not installed")
    return exe


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_listening(port: int, proc, timeout_s: float = 20.0) -> None:
    import socket
    import time

    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        assert proc is None or proc.poll() is None, "the Rerun receiver exited"
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise AssertionError(f"nothing listens on port {port}")


def _rows(path) -> Counter:
    rows: Counter = Counter()
    for ch in RrdReader(path).stream().to_chunks():
        if not ch.is_static:
            rows[ch.entity_path] += ch.num_rows
    return rows


def _wait_settled(path, timeout_s: float = 30.0, quiet_s: float = 1.5) -> None:
    """Until ``path`` exists and its size has not changed for ``quiet_s`` (or ``timeout_s`` has passed)."""
    import time

    t_end, last, since = time.monotonic() + timeout_s, -1, time.monotonic()
    while time.monotonic() < t_end:
        size = path.stat().st_size if path.exists() else -1
        if size != last:
            last, since = size, time.monotonic()
        elif size > 0 and time.monotonic() - since >= quiet_s:
            return
        time.sleep(0.1)


def _stop(pid: int) -> None:
    """SIGINT (the receiver finishes its file), then SIGKILL if it does not exit within 10 s."""
    import os
    import signal
    import time

    try:
        os.kill(pid, signal.SIGINT)
    except ProcessLookupError:
        return
    t_end = time.monotonic() + 10.0
    while time.monotonic() < t_end:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
    os.kill(pid, signal.SIGKILL)


RECEIVED = ("/attitude_deg/roll", "/error_deg/tilt", "/error_deg/eps_D")


def test_connect_streams_to_a_running_rerun_server(run, saved, tmp_path):
    """``connect URL``: the stream reaches a real Rerun gRPC receiver (the ``rerun`` CLI saving what it
    gets, no display needed) with the same rows as the saved recording."""
    import subprocess

    truth, est, slog = run
    port, out = _free_port(), tmp_path / "received.rrd"
    proc = subprocess.Popen([str(_rerun_binary()), "--save", str(out), "--port", str(port)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_listening(port, proc)
        rec = RL.log_run(truth, est, slog, [(1.0, "run started")], f"connect rerun+http://127.0.0.1:{port}/proxy",
                         rate_3d_hz=20.0, recording_id="test-connect")
        rec.disconnect()
        _wait_settled(out)  # the client has flushed; let the receiver write what it got before stopping it
    finally:
        _stop(proc.pid)
        proc.wait()
    got, want = _rows(out), saved[2]
    for ent in RECEIVED:
        assert got[ent] == want[ent] > 0, ent


def test_spawn_starts_the_viewer_found_on_path(run, saved, tmp_path, monkeypatch):
    """``spawn PORT``: Rerun starts the ``rerun`` executable found on PATH and streams to it.  The viewer
    here is a stand-in that runs the real ``rerun`` CLI headless, saving what it receives."""
    import os
    import sys
    from pathlib import Path

    truth, est, slog = run
    out, bindir, port = tmp_path / "spawned.rrd", tmp_path / "bin", _free_port()
    bindir.mkdir()
    stub = bindir / "rerun"
    stub.write_text(f'#!/bin/sh\necho $$ "$@" > "{tmp_path}/args"\nexec "{_rerun_binary()}" --save "{out}" "$@"\n')
    stub.chmod(0o755)
    monkeypatch.setenv("PATH", f"{bindir}:{Path(sys.executable).parent}:{os.environ.get('PATH', '/usr/bin:/bin')}")
    rec = RL.log_run(truth, est, slog, [(1.0, "run started")], f"spawn {port}", rate_3d_hz=20.0,
                     recording_id="test-spawn")
    rec.flush()
    rec.disconnect()
    words = (tmp_path / "args").read_text().split()  # the stub's pid (exec keeps it), then Rerun's arguments
    _wait_settled(out)
    _stop(int(words[0]))
    assert f"--port={port}" in words
    got, want = _rows(out), saved[2]
    for ent in RECEIVED:
        assert got[ent] == want[ent] > 0, ent


def test_check_target_finds_what_is_missing_before_the_work(tmp_path, monkeypatch):
    """``spawn`` needs a viewer on its port, or the ``rerun`` executable on PATH and a display, ``connect`` a
    server answering at its URL: missing, each is one line naming the option (checked before ``run`` flies anything)."""
    import socket

    free = str(_free_port())  # no viewer listens there: spawn would start one
    stub = tmp_path / "rerun"
    stub.write_text("#!/bin/sh\nexit 0\n")
    stub.chmod(0o755)
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    monkeypatch.setenv("DISPLAY", ":0")
    with pytest.raises(RL.RerunUnavailable, match="--rerun spawn: no Rerun Viewer executable 'rerun' on PATH"):
        RL.check_target(RL.RerunTarget("spawn", free))
    monkeypatch.setenv("PATH", str(tmp_path))
    RL.check_target(RL.RerunTarget("spawn", free))  # found
    monkeypatch.delenv("DISPLAY")
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_SOCKET", raising=False)
    monkeypatch.setattr(RL.sys, "platform", "linux")
    with pytest.raises(RL.RerunUnavailable, match="--rerun spawn: no display"):
        RL.check_target(RL.RerunTarget("spawn", free))
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    with socket.socket() as srv:  # a viewer already listening (or a tunnel to one): Rerun streams to it
        srv.bind(("127.0.0.1", 0))
        srv.listen()
        RL.check_target(RL.RerunTarget("spawn", str(srv.getsockname()[1])))  # no executable, no display needed

    port = _free_port()  # nothing listens on a port just freed
    with pytest.raises(RL.RerunUnavailable, match=f"no Rerun Viewer answers at 127.0.0.1:{port}") as exc:
        RL.check_target(RL.RerunTarget("connect", f"rerun+http://127.0.0.1:{port}/proxy"))
    assert "\n" not in str(exc.value)
    for bad in ("http://127.0.0.1:9876", "rerun+http://:9876/proxy", "rerun+http://h:99999/proxy"):
        with pytest.raises(ValueError, match="not a Rerun URL"):
            RL.check_target(RL.RerunTarget("connect", bad))
    with socket.socket() as srv:
        srv.bind(("127.0.0.1", 0))
        srv.listen()
        RL.check_target(RL.RerunTarget("connect", f"rerun+http://127.0.0.1:{srv.getsockname()[1]}/proxy"))
    RL.check_target(RL.RerunTarget("save", str(tmp_path / "x.rrd")))  # nothing to check here
