"""`ahrs-testbed run --mavlink`: a real run streamed to a real pymavlink receiver on loopback."""

from __future__ import annotations

import threading

from pymavlink import mavutil
from test_mavlink import _receive, _receiver
from test_run_cli import complete_runs, write_short, write_swing

from runner.cli import main


def test_run_streams_mavlink_and_writes_the_tlog(tmp_path):
    short, swing = write_short(tmp_path), write_swing(tmp_path)
    rx, port = _receiver()
    done = threading.Event()
    got: dict = {}
    th = threading.Thread(target=lambda: got.setdefault("msgs", _receive(rx, done, max_s=120.0)))
    th.start()
    try:
        rc = main(["run", str(short), "--swing", str(swing), "--results", str(tmp_path / "results"), "--quiet",
                   "--rerun", "none", "--mavlink", f"udpout:127.0.0.1:{port}", "--mavlink-speed", "0"])
    finally:
        done.set()
        th.join(timeout=130)
    assert rc == 0
    types = {m.get_type() for m in got["msgs"]}
    assert {"HEARTBEAT", "ATTITUDE", "ATTITUDE_QUATERNION", "AHRS2", "GLOBAL_POSITION_INT", "VFR_HUD",
            "HIGHRES_IMU"} <= types
    (run,) = complete_runs(tmp_path / "results")
    tlog = mavutil.mavlink_connection(str(run / "mavlink.tlog"))
    n = 0
    while tlog.recv_match(type="ATTITUDE") is not None:
        n += 1
    assert n == sum(1 for m in got["msgs"] if m.get_type() == "ATTITUDE") > 10
