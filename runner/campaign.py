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

Truth reaches the workers once: the :class:`~runner.flight.FlightResult` (and the swing) is scattered
with ``broadcast=True`` so each worker holds one copy (a 30-minute sortie is ~400 MB in memory), and the
tasks reference it.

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
import time
import uuid
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from runner.flight import FlightResult
from runner.pipeline import SeedResult, run_seed
from runner.scoring import ScoreConfig

__all__ = ["CampaignResult", "row_of", "run_campaign", "seed_row"]

Row = dict[str, Any]


def row_of(res: SeedResult, wall_s: float = float("nan")) -> Row:
    """The campaign row of one seed: ``{'seed', 'metrics': flat metrics, 'wall_s', ['swing': ...]}``."""
    row: Row = {"seed": int(res.seed), "metrics": {k: float(v) for k, v in res.score.flat().items()},
                "wall_s": float(wall_s), "pid": os.getpid()}
    if res.swing is not None:
        from runner.report import calibration_rows

        _, summ = calibration_rows(list(zip(res.swing.heading_compass_cal_deg, res.swing.heading_ahrs_deg,
                                            strict=True)))
        row["swing"] = {k: float(v) for k, v in summ.items()}
        row["metrics"]["swing_fixed_offset_deg"] = float(summ["fixed_offset_deg"])
        row["metrics"]["swing_max_relative_deg"] = float(summ["max_relative_deg"])
    return row


def seed_row(flight: FlightResult, seed: int, swing: FlightResult | None = None, variant: str = "paper9",
             score_config: ScoreConfig | None = None, spec=None) -> Row:
    """One Monte Carlo task: run the seed end to end and keep only its row."""
    t0 = time.perf_counter()
    res = run_seed(flight, int(seed), swing=swing, variant=variant, score_config=score_config, spec=spec)
    return row_of(res, time.perf_counter() - t0)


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


def run_campaign(
    flight: FlightResult,
    seeds: Iterable[int],
    *,
    swing: FlightResult | None = None,
    variant: str = "paper9",
    score_config: ScoreConfig | None = None,
    spec=None,
    done: Mapping[int, Row] | None = None,
    on_row: Callable[[Row], None] | None = None,
    cluster: str | None = None,
    workers: int | None = None,
    client=None,
    max_attempts: int = 3,
) -> CampaignResult:
    """Run every seed not already in ``done``; returns all rows (``done`` included), keyed by seed.

    ``on_row(row)`` is called in this process once per newly finished seed (persist it there: that is
    what a resumed campaign starts from).  ``client``: an existing ``distributed.Client`` (tests);
    otherwise ``cluster`` (an address) or a LocalCluster of ``workers`` processes (default: all cores);
    ``workers == 1`` without a cluster runs in this process.
    """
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
    try:
        n_live = len(client.scheduler_info().get("workers", {}))
        resub, dups = _dask_loop(client, flight, swing, todo, variant, score_config, spec, record, max_attempts)
    finally:
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()
    return CampaignResult(rows, engine, n_live or n_workers, resub, dups, time.perf_counter() - t0)


def _dask_loop(client, flight, swing, todo, variant, score_config, spec, record, max_attempts):
    from distributed import as_completed

    token = uuid.uuid4().hex[:8]

    def scatter():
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
        if not _held(client, refs):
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
