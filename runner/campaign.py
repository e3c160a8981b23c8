"""Monte Carlo campaigns: one flight (flown once), many sensor-error seeds, in-process or on Dask.

Only the sensor errors vary between seeds, so the truth is flown once and reused: each task is
:func:`seed_row` = :func:`runner.pipeline.run_seed` on the shared flight (and compass swing) with one
seed, reduced to a small row (the flat metrics of :meth:`runner.scoring.RunScore.flat`).  The arrays of
a seed never leave the worker.

Engines
    * in-process loop (``workers == 1`` and no cluster);
    * a :class:`distributed.LocalCluster` of ``workers`` single-threaded worker processes;
    * an existing Dask cluster (``cluster="tcp://host:8786"``): its workers need this package installed
      (and run ~1.4x faster without Dask's default ``MALLOC_TRIM_THRESHOLD_``, see :func:`_worker_environ`).

Truth reaches the workers once.  On the LocalCluster the campaign starts, the truth arrays of the flight
(and the swing) are written once to ``.npy`` files in a temporary directory (``/dev/shm`` when there is
one) and every worker maps them copy-on-write (:func:`_open_shared`): one copy in the page cache for all
workers, ~0.3 s instead of ~3.8 s for pickling a 30-minute sortie (~400 MB) to each worker over TCP.
On any other cluster (``cluster=``, ``client=``) the :class:`~runner.flight.FlightResult` is scattered
with ``broadcast=True`` so each worker holds one copy, and the tasks reference it.  Either way a worker
keeps the flight between tasks, and with it the caches the seeds share (resampled truth, WMM field).

Robustness
    A row is recorded per seed exactly once (the seed is the key): a task rerun after its worker died,
    or a duplicate completion, cannot be double-counted.  Dask reschedules a task whose worker died; a
    task the scheduler gave up on (``KilledWorker``) or whose scattered input was lost is resubmitted
    here (``max_attempts`` per seed), re-scattering the input if no worker holds it any more.  Any other
    exception in a seed is a bug or bad input and stops the campaign (the seeds finished so far are
    already persisted by ``on_row``).  Results do not depend on the engine: each seed draws from its
    own ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import pickle
import shutil
import tempfile
import time
import uuid
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ahrs.variants import DEFAULT_VARIANT
from runner.flight import FlightResult
from runner.pipeline import SeedResult, run_seed
from runner.results import pid_alive
from runner.scoring import ScoreConfig

__all__ = ["CampaignResult", "row_of", "run_campaign", "seed_row"]

Row = dict[str, Any]


def row_of(res: SeedResult, wall_s: float = float("nan")) -> Row:
    """The campaign row of one seed: ``{'seed', 'metrics': flat metrics, 'wall_s', 'consistency', ['swing': ...,
    'card_truth': ...]}``: ``swing`` the swing's table-3 summary (the card against the swing's own attitude
    reference), ``card_truth`` the card against the injected iron (:func:`card_truth`).

    ``consistency`` is the seed's 1 Hz error and NEES series (:func:`runner.consistency.consistency_series`)
    from which the run computes the Monte Carlo NEES over its seeds."""
    from runner.consistency import consistency_series

    row: Row = {"seed": int(res.seed), "metrics": {k: float(v) for k, v in res.score.flat().items()},
                "wall_s": float(wall_s), "pid": os.getpid(), "consistency": consistency_series(res.errors)}
    if res.swing is not None:
        from runner.calibration_table import calibration_rows

        _, summ = calibration_rows(list(zip(res.swing.heading_compass_cal_deg, res.swing.heading_ahrs_deg,
                                            strict=True)))
        row["swing"] = {k: float(v) for k, v in summ.items()}
        row["metrics"]["swing_fixed_offset_deg"] = float(summ["fixed_offset_deg"])
        row["metrics"]["swing_max_relative_deg"] = float(summ["max_relative_deg"])
        if res.mag_cal is not None:  # the card against the injected iron, at the sortie's start point: truth-side,
            truth = card_truth(res)  # so kept apart from the swing's own table-3 figures
            row["card_truth"] = truth
            row["metrics"].update({f"swing_{k}": v for k, v in truth.items()})
    return row


def card_truth(res: SeedResult) -> dict[str, float]:
    """:func:`runner.calibration_table.card_truth_summary` of the seed's card in the field at its log's start."""
    from ahrs import geomag
    from runner.calibration_table import card_truth_summary

    m = res.meta
    m_n = geomag.field_n(np.radians(m.lat_deg), np.radians(m.lon_deg), float(m.alt_m), geomag.decimal_year(m.date))
    return card_truth_summary(res.mag_cal.A, res.mag_cal.c, res.realized.mag, m_n)


def seed_row(flight: FlightResult, seed: int, swing: FlightResult | None = None, variant: str = DEFAULT_VARIANT,
             score_config: ScoreConfig | None = None, spec=None) -> Row:
    """One Monte Carlo task: run the seed end to end and keep only its row.

    ``flight`` / ``swing`` may be :class:`SharedFlight` handles (opened once per process).  The row's
    ``cpu_s`` is this process's CPU time over the task: ``wall_s`` well above it means the task waited for
    a core (other processes on the machine), not that it did more work."""
    t0, c0 = time.perf_counter(), time.process_time()
    flight = _open_shared(flight)
    swing = _open_shared(swing)
    res = run_seed(flight, int(seed), swing=swing, variant=variant, score_config=score_config, spec=spec,
                   detail=False)  # the row is RunScore.flat(): no per-segment statistics needed
    row = row_of(res, time.perf_counter() - t0)
    row["cpu_s"] = float(time.process_time() - c0)
    return row


# --------------------------------------------------------------------------- truth shared through files


@dataclasses.dataclass(frozen=True)
class SharedFlight:
    """A handle (a few kB to pickle) to a :class:`~runner.flight.FlightResult` whose truth arrays are ``.npy``
    files in ``directory``; ``shell`` is the pickled flight without its truth arrays."""

    directory: str
    fields: tuple[str, ...]
    shell: bytes


def share_flight(flight: FlightResult | None, directory: Path) -> SharedFlight | None:
    """Write the truth arrays of ``flight`` to ``directory`` (created) for :func:`_open_shared`."""
    if flight is None:
        return None
    directory.mkdir(parents=True)
    truth = flight.truth
    arrays = {}
    for f in dataclasses.fields(truth):
        v = getattr(truth, f.name)
        if isinstance(v, np.ndarray):
            np.save(directory / f"{f.name}.npy", np.ascontiguousarray(v), allow_pickle=False)
            arrays[f.name] = None
    hollow = dataclasses.replace(truth, **arrays)
    shell = pickle.dumps(dataclasses.replace(flight, truth=hollow), protocol=pickle.HIGHEST_PROTOCOL)
    return SharedFlight(str(directory), tuple(arrays), shell)


_OPENED: dict[str, FlightResult] = {}


def _open_shared(flight):
    """The flight of a :class:`SharedFlight` handle, mapped once per process (anything else is returned as is).

    The arrays are copy-on-write maps of the files (``mmap_mode='c'``: writable numpy arrays whose pages
    the workers share until written, which scoring and synthesis never do); the same object serves every
    task of this process, so the caches kept on the truth are reused across seeds."""
    if not isinstance(flight, SharedFlight):
        return flight
    out = _OPENED.get(flight.directory)
    if out is None:
        out = pickle.loads(flight.shell)
        for name in flight.fields:
            arr = np.load(Path(flight.directory) / f"{name}.npy", mmap_mode="c", allow_pickle=False)
            setattr(out.truth, name, np.asarray(arr))
        while len(_OPENED) >= 2:  # a long-lived worker serving many campaigns: keep the current flight and swing
            _OPENED.pop(next(iter(_OPENED)))
        _OPENED[flight.directory] = out
    return out


def _share_dir() -> Path:
    """A new private directory for the shared truth: in ``/dev/shm`` (memory) when it exists, else the
    temporary directory.  Directories left by a campaign process that no longer runs (killed with SIGKILL,
    so its ``finally`` never ran) are removed first: they would hold memory in ``/dev/shm`` until reboot."""
    base = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else tempfile.gettempdir()
    for old in Path(base).glob("ahrs-campaign-*-*"):
        try:
            pid = int(old.name.split("-")[2])
        except (IndexError, ValueError):
            continue
        if pid != os.getpid() and not pid_alive(pid):
            shutil.rmtree(old, ignore_errors=True)
    return Path(tempfile.mkdtemp(prefix=f"ahrs-campaign-{os.getpid()}-", dir=base))


@dataclasses.dataclass
class CampaignResult:
    rows: dict[int, Row]  # every requested seed, keyed by seed
    engine: str  # 'in-process', 'local-cluster', 'cluster <address>'
    workers: int
    resubmitted: list[int]  # seeds run again after their worker was lost
    duplicates: int  # completions dropped because the seed was already recorded
    wall_s: float


class CampaignError(Exception):
    exit_code = 5


def truth_nbytes(flight: FlightResult | None) -> int:
    """Bytes of the truth arrays of a flight (what each worker holds once)."""
    if flight is None:
        return 0
    n = 0
    for f in dataclasses.fields(flight.truth):
        v = getattr(flight.truth, f.name)
        n += getattr(v, "nbytes", 0)
    return n


def default_workers(flight: FlightResult, swing: FlightResult | None = None) -> int:
    """All cores, but no more workers than memory allows: each holds the truth (flight and swing) once
    and one seed's arrays at a time (peak ~0.5x the truth, traced on the demo sortie), plus ~300 MB of
    interpreter and libraries; 2x the truth per worker leaves headroom."""
    cores = os.cpu_count() or 1
    try:
        import psutil

        avail = psutil.virtual_memory().available
    except Exception:  # pragma: no cover - psutil comes with distributed
        return cores
    need = 2 * (truth_nbytes(flight) + truth_nbytes(swing)) + 300e6
    return max(1, min(cores, int(0.8 * avail // need)))


def _worker_environ() -> dict:
    """Dask's worker environment without ``MALLOC_TRIM_THRESHOLD_``.

    Dask sets it (65536) to return freed memory to the OS eagerly; setting it at all also fixes glibc's
    mmap threshold at 128 KiB, so every array of a seed is mmapped and unmapped and page-faulted anew:
    a seed then runs ~1.4x slower on a worker than in-process (measured on the demo sortie).  Freed
    memory staying in the worker is fine here: a seed's peak is ~0.5x the truth and repeats per task.
    """
    import dask

    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", default={}) or {})
    env.pop("MALLOC_TRIM_THRESHOLD_", None)
    return env


def _is_worker_loss(exc: BaseException) -> bool:
    """True for failures caused by losing a worker (or its data), not by the seed's own computation."""
    from distributed.comm.core import CommClosedError
    from distributed.scheduler import KilledWorker

    lost = (KilledWorker, CommClosedError, ConnectionError, TimeoutError)
    try:
        from distributed.client import FutureCancelledError

        lost = (*lost, FutureCancelledError)
    except ImportError:  # pragma: no cover - older distributed
        pass
    return isinstance(exc, lost)


class ClusterAddressError(CampaignError):
    """A ``--cluster`` value that is no scheduler address at all (bad input, not a lost cluster)."""

    exit_code = 2


#: the schemes of Dask's comm layer; only tcp is probed here, the others go to Dask as they are
DASK_SCHEMES = ("tcp", "tls", "inproc", "ucx", "ws", "wss")


def _probe_scheduler(address: str, timeout_s: float = 5.0) -> None:
    """A quick TCP probe of a ``tcp://host:port`` (or ``host:port``) scheduler address, so that a wrong address
    fails at once with a clear error instead of after Dask's connect timeout; other schemes go to Dask as is.

    Raises :class:`ClusterAddressError` (exit 2) for a malformed address or an unknown host, and
    :class:`CampaignError` (exit 5) when nothing answers there."""
    import socket
    from urllib.parse import urlsplit

    from runner.netcheck import tcp_answers

    allowed = "allowed: tcp://HOST:PORT (or HOST:PORT) of a running Dask scheduler"
    if "://" in address:
        scheme = address.split("://", 1)[0]
        if scheme not in DASK_SCHEMES:
            raise ClusterAddressError(f"--cluster {address}: unknown scheme {scheme!r}; {allowed}, or another of "
                                      f"Dask's schemes ({', '.join(DASK_SCHEMES)})")
        if scheme != "tcp":
            return
    elif ":" not in address:
        raise ClusterAddressError(f"--cluster {address}: not a scheduler address (no port); {allowed}")
    try:
        u = urlsplit(address if "://" in address else f"tcp://{address}")
        host, port = u.hostname, u.port
    except ValueError as exc:
        raise ClusterAddressError(f"--cluster {address}: not a scheduler address ({exc}); {allowed}") from None
    if not host:
        raise ClusterAddressError(f"--cluster {address}: not a scheduler address (no host); {allowed}")
    if port is None:  # Dask itself refuses a tcp address without one
        raise ClusterAddressError(f"--cluster {address}: not a scheduler address (no port); {allowed}")
    exc = tcp_answers(host, port, timeout_s)
    if isinstance(exc, socket.gaierror):
        raise ClusterAddressError(f"--cluster {address}: unknown host {host!r} ({exc.strerror}); {allowed}")
    if exc is not None:
        raise CampaignError(f"--cluster {address}: no Dask scheduler answers at {host}:{port} ({exc})")


def run_campaign(
    flight: FlightResult,
    seeds: Iterable[int],
    *,
    swing: FlightResult | None = None,
    variant: str = DEFAULT_VARIANT,
    score_config: ScoreConfig | None = None,
    spec=None,
    done: Mapping[int, Row] | None = None,
    on_row: Callable[[Row], None] | None = None,
    cluster: str | None = None,
    workers: int | None = None,
    client=None,
    max_attempts: int = 3,
    truth_via: str | None = None,
) -> CampaignResult:
    """Run every seed not already in ``done``; returns all rows (``done`` included), keyed by seed.

    ``on_row(row)`` is called in this process once per newly finished seed (persist it there: that is
    what a resumed campaign starts from).  ``client``: an existing ``distributed.Client`` (tests);
    otherwise ``cluster`` (an address) or a LocalCluster of ``workers`` processes (default: all cores);
    ``workers == 1`` without a cluster runs in this process.  ``truth_via``: ``'files'`` (shared
    memory-mapped files, the default on the LocalCluster started here: the workers must see this machine's
    file system) or ``'scatter'`` (the default on a given cluster or client).
    """
    if truth_via not in (None, "files", "scatter"):
        raise ValueError(f"run_campaign: truth_via must be 'files' or 'scatter', got {truth_via!r}")
    t0 = time.perf_counter()
    seeds = [int(s) for s in seeds]
    if len(set(seeds)) != len(seeds):
        raise ValueError("run_campaign: seeds must be distinct")
    rows: dict[int, Row] = {int(k): v for k, v in (done or {}).items() if int(k) in set(seeds)}
    todo = [s for s in seeds if s not in rows]
    if spec is None:
        from runner.pipeline import sensor_spec

        spec = sensor_spec(flight.scenario, flight.aircraft)
    n_workers = workers or default_workers(flight, swing)

    def record(row: Row) -> bool:
        s = int(row["seed"])
        if s in rows:
            return False
        rows[s] = row
        if on_row is not None:
            on_row(row)
        return True

    if client is None and cluster is None and (n_workers <= 1 or len(todo) <= 1):
        for s in todo:
            record(seed_row(flight, s, swing, variant, score_config, spec))
        return CampaignResult(rows, "in-process", 1, [], 0, time.perf_counter() - t0)

    import dask
    from distributed import Client, LocalCluster

    own_cluster = own_client = None
    if client is None:
        if cluster is not None:
            _probe_scheduler(cluster)
            try:
                client = own_client = Client(cluster, timeout="30s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise CampaignError(f"--cluster {cluster}: cannot connect to the Dask scheduler ({exc})") from None
            engine = f"cluster {cluster}"
        else:
            n_workers = min(n_workers, len(todo))  # every worker receives the truth: start no idle ones
            with dask.config.set({"distributed.nanny.pre-spawn-environ": _worker_environ()}):
                own_cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                           dashboard_address=":0", silence_logs=logging.ERROR)
            client = own_client = Client(own_cluster)
            engine = "local-cluster"
    else:
        engine = "client"
    share = None
    try:
        n_live = len(client.scheduler_info().get("workers", {}))
        if (truth_via or ("files" if own_cluster is not None else "scatter")) == "files":
            share = _share_dir()
            refs = (share_flight(flight, share / "flight"), share_flight(swing, share / "swing"))
        else:
            refs = None
        resub, dups = _dask_loop(client, flight, swing, todo, variant, score_config, spec, record, max_attempts,
                                 refs)
    finally:
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()
        if share is not None:
            shutil.rmtree(share, ignore_errors=True)
    return CampaignResult(rows, engine, n_live or n_workers, resub, dups, time.perf_counter() - t0)


def _dask_loop(client, flight, swing, todo, variant, score_config, spec, record, max_attempts, shared=None):
    """Submit every seed and collect the rows; ``shared``: :class:`SharedFlight` handles of the flight and
    swing (passed to each task as they are), else the flight and swing are scattered."""
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]

    def scatter():
        if shared is not None:
            return shared
        f = client.scatter(flight, broadcast=True, hash=False)
        s = client.scatter(swing, broadcast=True, hash=False) if swing is not None else None
        return f, s

    refs = scatter()
    attempts: dict[int, int] = {}
    resubmitted: list[int] = []
    duplicates = 0

    def submit(seed: int):
        attempts[seed] = attempts.get(seed, 0) + 1
        key = f"ahrs-seed-{seed}-{token}-{attempts[seed]}"
        return client.submit(seed_row, refs[0], seed, refs[1], variant, score_config, spec, key=key, pure=False)

    futures = {submit(s): s for s in todo}
    ac = as_completed(list(futures))
    for fut in ac:
        seed = futures.pop(fut)
        if fut.status == "finished":
            try:
                row = fut.result()
            except Exception as exc:  # the data went missing between completion and fetch
                if not _is_worker_loss(exc):
                    raise
            else:
                if not record(row):
                    duplicates += 1
                fut.release()
                continue
            exc = None
        else:
            exc = _exception_of(fut)
            if isinstance(exc, ImportError):
                _cancel(client, futures)
                raise CampaignError(f"seed {seed}: a Dask worker cannot import {exc.name or 'the testbed'} ({exc}); "
                                    "install ahrs-testbed in the workers' environment") from exc
            if exc is not None and not _is_worker_loss(exc):
                _cancel(client, futures)
                raise exc
        if attempts[seed] >= max_attempts:
            _cancel(client, futures)
            raise CampaignError(f"seed {seed}: lost its worker {attempts[seed]} times ({exc!r}); giving up")
        if shared is None and not _held(client, refs):
            refs = scatter()
        resubmitted.append(seed)
        new = submit(seed)
        futures[new] = seed
        ac.add(new)
    return resubmitted, duplicates


def _exception_of(fut) -> BaseException | None:
    try:
        return fut.exception(timeout=5)
    except Exception as exc:  # cancelled futures raise here
        return exc


def _held(client, refs) -> bool:
    try:
        who = client.who_has([r for r in refs if r is not None])
    except Exception:
        return False
    return all(len(v) > 0 for v in who.values())


def _cancel(client, futures) -> None:
    try:
        client.cancel(list(futures))
    except Exception:  # pragma: no cover - closing anyway
        pass


def rows_equal(a: Row, b: Row) -> bool:
    """Same seed and bit-identical metrics (NaN equals NaN); wall time and worker pid are ignored."""
    if int(a["seed"]) != int(b["seed"]) or set(a["metrics"]) != set(b["metrics"]):
        return False
    for k, va in a["metrics"].items():
        vb = b["metrics"][k]
        if not (va == vb or (isinstance(va, float) and isinstance(vb, float) and math.isnan(va) and math.isnan(vb))):
            return False
    return True
