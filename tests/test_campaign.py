"""Monte Carlo campaigns on a real Dask LocalCluster: identical results, a killed worker, resume, no double counting."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from test_run_cli import complete_runs, partial_runs, write_short, write_swing

from runner.campaign import rows_equal, run_campaign
from runner.cli import main
from runner.flight import fly_scenario
from runner.run_outputs import SeedStore


def _refuse(name: str):
    raise ValueError(f"{name} is not JSON")

distributed = pytest.importorskip("distributed")
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("campaign")
    return {"short": write_short(d), "swing": write_swing(d)}


@pytest.fixture(scope="module")
def flights(files):
    return fly_scenario(files["short"]), fly_scenario(files["swing"])


def _cluster(**config):
    import logging

    import dask

    from runner.campaign import _worker_environ

    with dask.config.set({"distributed.nanny.pre-spawn-environ": _worker_environ(), **config}):
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                           silence_logs=logging.CRITICAL)
    return cluster, distributed.Client(cluster)


@pytest.fixture(scope="module")
def client():
    cluster, c = _cluster()
    yield c
    c.close()
    cluster.close()


def _seed_of_key(key) -> int:
    return int(str(key).split("-")[2])


def test_local_cluster_gives_identical_results(flights, client):
    """The same seeds give bit-identical metrics in-process and on two worker processes (swing included)."""
    flight, swing = flights
    seeds = [11, 12, 13, 14]
    local = run_campaign(flight, seeds, swing=swing, workers=1)
    dist = run_campaign(flight, seeds, swing=swing, client=client)
    assert local.engine == "in-process" and dist.engine == "client"
    assert sorted(local.rows) == sorted(dist.rows) == seeds
    assert len({r["pid"] for r in dist.rows.values()} - {os.getpid()}) >= 1  # really ran elsewhere
    for s in seeds:
        assert rows_equal(local.rows[s], dist.rows[s]), s
    assert len({local.rows[s]["metrics"]["roll_rms_deg"] for s in seeds}) == len(seeds)  # seeds differ
    assert "swing_max_relative_deg" in dist.rows[11]["metrics"]
    # the card against the injected iron: a few hundredths of a degree level, more inverted (never banked)
    card = dist.rows[11]["metrics"]
    assert 0.0 < card["swing_card_level_rms_deg"] < 0.3 and card["swing_card_inverted_rms_deg"] > 0.0
    # the same through --cluster ADDRESS (a Client of its own on the existing scheduler)
    address = client.scheduler.address
    remote = run_campaign(flight, seeds[:2], swing=swing, cluster=address)
    assert remote.engine == f"cluster {address}"
    assert all(rows_equal(remote.rows[s], local.rows[s]) for s in seeds[:2])


def test_truth_through_shared_files_gives_identical_results(flights, client, tmp_path):
    """The truth reaches the workers as memory-mapped files (the default on the campaign's own LocalCluster):
    the same rows as in-process, and the directory is gone afterwards."""
    import numpy as np

    from runner.campaign import _open_shared, share_flight

    flight, swing = flights
    handle = share_flight(flight, tmp_path / "f")
    opened = _open_shared(handle)
    assert opened is _open_shared(handle)  # once per process
    for name in handle.fields:
        assert np.array_equal(getattr(opened.truth, name), getattr(flight.truth, name))
    assert opened.truth.segment_names == flight.truth.segment_names and opened.scenario == flight.scenario
    seeds = [21, 22, 23]
    local = run_campaign(flight, seeds, swing=swing, workers=1)
    dist = run_campaign(flight, seeds, swing=swing, client=client, truth_via="files")
    assert sorted(dist.rows) == seeds and len({r["pid"] for r in dist.rows.values()} - {os.getpid()}) >= 1
    assert all(rows_equal(local.rows[s], dist.rows[s]) for s in seeds)
    assert all(0.0 < r["cpu_s"] for r in dist.rows.values())
    with pytest.raises(ValueError, match="truth_via"):
        run_campaign(flight, seeds, client=client, truth_via="nfs")


@pytest.mark.parametrize("allowed_failures", [None, 0])
def test_killed_worker_campaign_finishes_without_loss_or_double_count(flights, client, allowed_failures):
    """SIGKILL a worker while its task runs.  By default Dask reschedules the task itself; with
    ``allowed-failures: 0`` the scheduler gives up on it (KilledWorker) and the campaign resubmits it."""
    flight, _ = flights
    own = None
    if allowed_failures is not None:
        own = _cluster(**{"distributed.scheduler.allowed-failures": allowed_failures})
        client = own[1]
    seeds = list(range(100, 116))
    reference = run_campaign(flight, seeds, workers=1).rows
    calls: Counter = Counter()
    killed: dict = {}

    def on_row(row):
        calls[row["seed"]] += 1
        if killed:
            return
        busy = {a: keys for a, keys in client.processing().items() if keys}
        if not busy:
            return
        addr = next(iter(busy))
        pid = client.run(os.getpid, workers=[addr])[addr]
        killed.update(pid=pid, seeds={_seed_of_key(k) for k in busy[addr]}, before=set(calls))
        os.kill(pid, signal.SIGKILL)  # SIGKILL while its task is running: no clean shutdown

    try:
        res = run_campaign(flight, seeds, client=client, on_row=on_row)
    finally:
        if own is not None:
            own[1].close()
            own[0].close()
    assert killed, "no task was in flight to kill"
    if allowed_failures == 0:
        assert res.resubmitted
    assert sorted(res.rows) == seeds  # nothing lost
    assert set(calls) == set(seeds) and set(calls.values()) == {1}  # nothing double-counted
    for s in seeds:
        assert rows_equal(res.rows[s], reference[s]), s
    # The worker's tasks are read a moment before the kill: one of them may still finish there, and the
    # worker may take a new one in between.  A resubmitted seed had not delivered and ran on a survivor;
    # the kill cost at least one task in flight, run again elsewhere; no other task finished on the dead one.
    assert not set(res.resubmitted) & killed["before"]
    assert all(res.rows[s]["pid"] != killed["pid"] for s in res.resubmitted)
    assert any(res.rows[s]["pid"] != killed["pid"] for s in killed["seeds"] | set(res.resubmitted))
    for s in set(seeds) - killed["before"] - killed["seeds"]:
        assert res.rows[s]["pid"] != killed["pid"], s
    if own is None:  # the cluster recovered its second worker (the nanny restarted it)
        deadline = time.time() + 30
        while len(client.scheduler_info()["workers"]) < 2 and time.time() < deadline:
            time.sleep(0.2)
        assert len(client.scheduler_info()["workers"]) == 2


def test_done_seeds_are_not_rerun_and_store_records_each_seed_once(flights, tmp_path):
    flight, _ = flights
    first = run_campaign(flight, [1, 2], workers=1).rows
    seen = []
    res = run_campaign(flight, [1, 2, 3], workers=1, done={1: first[1], 2: first[2], 9: first[1]},
                       on_row=lambda r: seen.append(r["seed"]))
    assert seen == [3] and sorted(res.rows) == [1, 2, 3] and res.rows[1] is first[1]
    store = SeedStore(tmp_path)
    assert store.save(first[1]) is True
    assert store.save(dict(first[1], wall_s=99.0)) is False  # a second completion of seed 1 is dropped
    loaded = store.load()
    assert list(loaded) == [1] and rows_equal(loaded[1], first[1]) and loaded[1]["wall_s"] == first[1]["wall_s"]
    (tmp_path / "seeds" / "2.json").write_text('{"seed": 3, "metrics": {}}')  # a foreign file is an error
    with pytest.raises(Exception, match="2.json"):
        store.load()


def test_seed_rows_are_strict_json_and_come_back_exactly(tmp_path):
    """A never-recovered segment (inf) and an undefined share (NaN) survive the seed file, which any JSON
    reader parses; a file written before the encoding (bare NaN) still loads."""
    import math

    store = SeedStore(tmp_path)
    row = {"seed": 4, "metrics": {"recover_tilt_max_s": math.inf, "air_rejected_frac": math.nan, "x": -math.inf,
                                  "roll_rms_deg": 0.05}, "series": [[1.0, math.nan]], "label": "NaN"}
    assert store.save(row)
    text = store.path(4).read_text()
    json.loads(text, parse_constant=_refuse)
    back = store.load()[4]
    assert back["metrics"]["recover_tilt_max_s"] == math.inf and back["metrics"]["x"] == -math.inf
    assert math.isnan(back["metrics"]["air_rejected_frac"]) and math.isnan(back["series"][0][1])
    assert back["metrics"]["roll_rms_deg"] == 0.05 and back["label"] == "NaN"  # a segment label stays text
    (tmp_path / "seeds" / "5.json").write_text('{"seed": 5, "metrics": {"a": NaN, "b": Infinity}}')
    old = store.load()[5]["metrics"]
    assert math.isnan(old["a"]) and old["b"] == math.inf


def test_sigterm_mid_campaign_then_resume(files, flights, tmp_path):
    """A real interruption (SIGTERM to a `run` on a LocalCluster) keeps the finished seeds; --resume completes."""
    flight, _ = flights
    n = 30
    results = tmp_path / "results"
    cmd = [sys.executable, "-m", "runner.cli", "run", str(files["short"]), "--swing", "none", "--seeds", str(n),
           "--workers", "2", "--rerun", "none", "--quiet", "--results", str(results)]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 90
    seeds_dir = None
    while time.time() < deadline and proc.poll() is None:
        parts = partial_runs(results)
        if parts and (parts[0] / "seeds").is_dir() and len(list((parts[0] / "seeds").glob("*.json"))) >= 4:
            seeds_dir = parts[0] / "seeds"
            break
        time.sleep(0.05)
    assert seeds_dir is not None, proc.communicate()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err
    assert complete_runs(results) == []
    (partial,) = partial_runs(results)
    kept = {int(p.stem): p.read_text() for p in (partial / "seeds").glob("*.json")}
    assert 4 <= len(kept) < n
    assert not list(partial.rglob(".*.part"))  # no half-written temporaries

    assert main(["run", "--resume", str(partial), "--workers", "1", "--rerun", "none", "--quiet"]) == 0
    (run,) = complete_runs(results)
    t = pq.read_table(run / "runs.parquet")
    assert t.column("seed").to_pylist() == list(range(n))  # each seed exactly once
    texts = {int(p.stem): p.read_text() for p in (run / "seeds").glob("*.json")}
    for s, text in kept.items():
        assert texts[s] == text  # finished seeds were kept, not recomputed
    rows = SeedStore(run).load()
    assert all(json.loads(text, parse_constant=_refuse) for text in texts.values())  # strict JSON
    assert {rows[s]["pid"] for s in set(rows) - set(kept)} == {os.getpid()}
    from ahrs.variants import DEFAULT_VARIANT

    reference = run_campaign(flight, range(n), workers=1, variant=DEFAULT_VARIANT).rows  # the CLI's default
    for s in range(n):
        assert rows_equal(rows[s], reference[s]), s
        assert t.column("roll_rms_deg")[s].as_py() == reference[s]["metrics"]["roll_rms_deg"]


def test_shared_truth_directory_of_a_dead_campaign_is_removed():
    """A campaign killed with SIGKILL leaves its shared-truth directory; the next campaign removes it (only
    directories of processes that no longer run)."""
    from runner.campaign import _share_dir

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    first = _share_dir()
    base = first.parent
    stale = base / f"ahrs-campaign-{dead.pid}-stale"
    stale.mkdir()
    (stale / "t_s.npy").write_bytes(b"x")
    live = base / f"ahrs-campaign-{os.getppid()}-live"  # a running process's: kept
    live.mkdir(exist_ok=True)
    second = None
    try:
        second = _share_dir()
        assert not stale.exists() and live.exists() and first.exists() and second.exists()
        assert second.name.startswith(f"ahrs-campaign-{os.getpid()}-")
    finally:
        for d in (first, live, stale, second):
            if d is not None and d.exists():
                shutil.rmtree(d)


@pytest.mark.parametrize("address,match", [("tcp://127.0.0.1:{port}", "no Dask scheduler answers at 127.0.0.1"),
                                           ("tcp://[::1", "not a scheduler address")])
def test_wrong_cluster_address_is_one_clear_error(flights, address, match):
    """A wrong ``--cluster`` fails at once with one line naming the address (no scheduler listens on a port
    just freed), instead of waiting for Dask's connect timeout."""
    import socket

    from runner.campaign import CampaignError

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    flight, swing = flights
    addr = address.format(port=port)
    with pytest.raises(CampaignError, match=match) as exc:
        run_campaign(flight, [1, 2], swing=swing, cluster=addr)
    assert addr in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize("address", ["notanaddress", "bogus:thing", "foo://h:1", "tcp://:8786", "tcp://127.0.0.1",
                                     "tcp://no-such-host.invalid:8786"])
def test_malformed_cluster_address_is_bad_input(address):
    """A ``--cluster`` value that names no scheduler at all is bad input (exit 2), not a lost cluster (5)."""
    from runner.campaign import CampaignError, ClusterAddressError, _probe_scheduler

    with pytest.raises(ClusterAddressError, match="allowed: tcp://HOST:PORT") as exc:
        _probe_scheduler(address)
    assert exc.value.exit_code == 2 and isinstance(exc.value, CampaignError)
    assert address in str(exc.value) and "\n" not in str(exc.value)


def test_unreachable_scheduler_is_exit_5():
    import socket

    from runner.campaign import CampaignError, ClusterAddressError, _probe_scheduler

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(CampaignError, match="no Dask scheduler answers") as exc:
        _probe_scheduler(f"127.0.0.1:{port}")
    assert exc.value.exit_code == 5 and not isinstance(exc.value, ClusterAddressError)
