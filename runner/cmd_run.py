"""``ahrs-testbed run SCENARIO.yaml``: fly, sense, estimate, score, report; Monte Carlo with gates.

::

    ahrs-testbed run SCENARIO.yaml [--seeds N] [--first-seed S] [--cluster ADDRESS] [--workers N]
                     [--rerun spawn [PORT] | save PATH.rrd | connect [URL] | none] [--results DIR] [--quiet]
                     [--swing SWING.yaml | none] [--variant V] [--resume DIR] [--mavlink TARGET]

Writes ``<results>/<scenario>/<UTC stamp>/`` atomically (see :mod:`runner.run_outputs` for the files):
``truth.parquet``, the sensor log with its metadata and realized errors, ``estimate.parquet``,
``errors.parquet``, ``metrics.json``, ``runs.parquet``, ``report.html`` and ``recording.rrd``.

The flight is flown once; an airborne scenario also "flies" the ground compass swing
(``scenarios/swing.yaml`` unless ``--swing`` names another or ``none``) and every seed calibrates its
own deviation card on it.  Seeds: ``--seeds N`` or the scenario's ``monte_carlo:`` block (default 1),
starting at ``--first-seed`` (or ``monte_carlo.first_seed``, default 0).  The first seed is run in this
process with every output kept; the others run as Monte Carlo tasks (in-process, on a LocalCluster of
``--workers`` processes, or on the Dask cluster at ``--cluster``) and contribute their metrics row.

Exit status: 0; 2 bad input; 3 a flight that cannot be flown; 4 a gate of the scenario's ``gates:``
block failed (each failed gate is named on stderr); 5 a service an option names is not there (no Dask
scheduler at ``--cluster``, no viewer for ``--rerun spawn / connect``; checked before anything is flown) or
the campaign could not finish (workers lost); 130 interrupted.  An interrupted Monte Carlo campaign keeps its
finished seeds in the hidden partial directory and prints the ``--resume`` command that continues it.  A
Rerun or MAVLink stream that fails at the end does not change the status: the run is kept, the recording is
saved as ``recording.rrd`` (MAVLink: ``mavlink.tlog`` is written) and a warning line says so (Rerun's own logger
may print lines of its own when its stream fails).
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from ahrs.variants import DEFAULT_VARIANT
from runner.config import ConfigError, load_yaml
from runner.output_files import check_results_root
from runner.results import check_run_parent
from runner.scenario import MAX_SEED, MAX_SEEDS, SCENARIO_DIR, check_gates, load_scenario, swing_file

EXIT_GATES = 4
DEFAULT_SWING = SCENARIO_DIR / "swing.yaml"
NO_CARD_WARNING = ("no compass swing (swing: none): the fluxgate's iron and mounting are left uncorrected and the "
                   "filter's heading sigma does not include them, so the heading and NEES figures are not a "
                   "calibrated unit's")
DERIVED = ("runs.parquet", "metrics.json", "filter_settings.yaml", "report.html", "recording.rrd")


class RunError(Exception):
    """Bad input to ``run``: one line naming the file or option, the field and what is allowed."""

    exit_code = 2


class UnreachableError(RunError):
    """A service an option names is not there (``--cluster``, ``--rerun spawn / connect``), found before any work."""

    exit_code = 5


def add_parser(sub) -> None:
    from ahrs.variants import DEFAULT_VARIANT, VARIANTS

    p = sub.add_parser("run", help="fly, sense, estimate, score and report a scenario; Monte Carlo with gates",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("scenario", nargs="?", metavar="SCENARIO", help="scenario YAML (optional with --resume)")
    p.add_argument("--seeds", type=int, metavar="N", help="Monte Carlo seeds (default: monte_carlo.seeds or 1)")
    p.add_argument("--first-seed", type=int, metavar="S", help="first seed (default: monte_carlo.first_seed or 0)")
    p.add_argument("--cluster", metavar="ADDRESS", help="run the seeds on this Dask scheduler (tcp://host:8786)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="local worker processes (default: all cores; 1 = in-process)")
    p.add_argument("--rerun", nargs="+", metavar="MODE",
                   help="spawn [PORT] | save PATH.rrd | connect [URL] | none "
                        "(default: save recording.rrd in the run dir)")
    p.add_argument("--results", default="results", metavar="DIR", help="results root (default: ./results)")
    p.add_argument("--swing", metavar="SWING", help="compass-swing scenario for the calibration, or 'none'")
    p.add_argument("--variant", default=None, choices=VARIANTS,
                   help=f"AHRS variant (default: {DEFAULT_VARIANT}; with --resume: the campaign's)")
    p.add_argument("--resume", metavar="DIR", help="continue the interrupted campaign in this partial run directory")
    p.add_argument("--mavlink", metavar="TARGET",
                   help="also stream the run as MAVLink, e.g. udpout:127.0.0.1:14550 (writes mavlink.tlog)")
    p.add_argument("--mavlink-speed", type=float, default=1.0, metavar="X",
                   help="MAVLink pace as a multiple of real time; 0 = as fast as possible (default 1)")
    p.add_argument("--mavlink-attitude", choices=("estimate", "truth"), default="estimate",
                   help="what ATTITUDE / ATTITUDE_QUATERNION carry (AHRS2 always carries truth)")
    p.add_argument("--no-compare", dest="compare", action="store_false",
                   help="skip the ablation variants and the imufusion peer on the first seed")
    p.add_argument("--quiet", action="store_true", help="no progress bars or tables (failed gates still named)")
    p.set_defaults(func=main)


# --------------------------------------------------------------------------- progress stages


class _NullTask:
    def advance(self, n: int = 1) -> None:
        pass

    def total(self, n: int) -> None:
        pass


class _Task:
    def __init__(self, progress, task):
        self.p, self.t = progress, task

    def advance(self, n: int = 1) -> None:
        self.p.advance(self.t, n)

    def total(self, n: int) -> None:
        self.p.update(self.t, total=n)


class Stages:
    """One rich progress bar per stage (on stderr), a tick line with the stage's time when it ends."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.times: dict[str, float] = {}
        if not quiet:
            from rich.console import Console

            self.console = Console(stderr=True)

    @contextlib.contextmanager
    def __call__(self, key: str, label: str, total: int | None = None):
        t0 = time.perf_counter()
        if self.quiet:
            yield _NullTask()
            self.times[key] = time.perf_counter() - t0
            return
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

        cols = [SpinnerColumn(), TextColumn("[bold]{task.description}")]
        if total is not None:
            cols += [BarColumn(), MofNCompleteColumn()]
        with Progress(*cols, TimeElapsedColumn(), console=self.console, transient=True) as p:
            yield _Task(p, p.add_task(label, total=total))
        dt = time.perf_counter() - t0
        self.times[key] = dt
        self.console.print(f"[green]✓[/] {label} [dim]({dt:.1f} s)[/]")


# --------------------------------------------------------------------------- inputs


def _check_gates(file: str, gates: dict[str, float], with_swing: bool) -> None:
    try:
        check_gates(file, gates, with_swing)
    except ConfigError as exc:
        raise RunError(str(exc)) from None


def _rerun_target(words: list[str] | None):
    """None for 'none'; the default is saving recording.rrd in the run directory (``RerunTarget('save', None)``)."""
    from runner.rerun_log import RerunTarget, RerunUnavailable, check_target, parse_target

    if not words:
        return RerunTarget("save", None)
    try:
        tgt = parse_target(words, allow_none=True)
        if tgt is not None:
            check_target(tgt)  # a viewer to spawn or to connect to, before anything is flown
    except ValueError as exc:
        raise RunError(str(exc)) from None
    except RerunUnavailable as exc:
        raise UnreachableError(str(exc)) from None
    if tgt is None:
        return None
    if tgt.mode == "save" and Path(tgt.arg).exists():
        raise RunError(f"--rerun save {tgt.arg}: the file exists; not overwriting it (choose another path)")
    return tgt


def _mavlink_module(target: str | None):
    if not target:
        return None
    try:
        mod = importlib.import_module("runner.mavlink_out")
    except ModuleNotFoundError as exc:
        if exc.name == "runner.mavlink_out":
            raise RunError("--mavlink: MAVLink output (runner.mavlink_out) is not part of this build") from None
        raise
    if not hasattr(mod, "send_run"):
        raise RunError("--mavlink: runner.mavlink_out has no send_run(target, ...) entry point")
    check = getattr(mod, "check_address", None)
    if check is not None:
        try:
            check(target)
        except ValueError as exc:
            raise RunError(f"--mavlink {target}: {exc}") from None
    return mod


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _truth_fingerprint(truth) -> str:
    h = hashlib.sha256()
    for a in (truth.t_s, truth.q_nb, truth.omega_ib_b, truth.f_b):
        h.update(a.tobytes())
    return h.hexdigest()


def _settings_fingerprint(settings) -> str:
    """sha256 of what the filter assumes (:func:`runner.pipeline.scenario_ahrs_settings`), for ``--resume``."""
    from runner.scoring import to_jsonable

    return hashlib.sha256(json.dumps(to_jsonable(settings), sort_keys=True).encode()).hexdigest()


def _code_version() -> str:
    repo = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(["git", "-C", str(repo), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (rev or "unknown") + ("+dirty" if dirty else "")


def _resolve_swing(arg: str | None, scenario, scenario_file: Path) -> Path | None:
    """The swing scenario file: ``--swing``, else the scenario's own ``swing:`` key, else scenarios/swing.yaml."""
    if arg is not None:
        if arg == "none":
            return None
        p = Path(arg)
        where = "--swing"
    else:
        named = getattr(scenario, "swing", None)  # an optional top-level key, relative to the scenario file
        if named is None:
            return DEFAULT_SWING
        if str(named) == "none":
            return None
        p = swing_file(str(named), scenario_file)  # load_scenario has checked it
        where = f"{scenario_file}: swing"
    if not p.is_file():
        raise RunError(f"{where}: {p}: no such scenario file; allowed: a ground_swing scenario YAML or 'none'")
    return p


class _Plan:
    """Everything decided before any work starts (all input checks happen here)."""

    def __init__(self, args):
        if args.scenario is None and args.rerun and len(args.rerun) > 1 and args.rerun[-1].endswith((".yaml", ".yml")):
            args.scenario = args.rerun.pop()  # `run --rerun save x.rrd SCENARIO.yaml`: nargs took the scenario
        self.resume = Path(args.resume) if args.resume else None
        self.filter_settings = None  # what the filter assumes (runner.filter_config; set in _run, before flying)
        self.state: dict[str, Any] = {}
        if self.resume is not None:
            from runner.run_outputs import CampaignDir

            CampaignDir(Path("."), "x", resume=self.resume)  # validates the directory (raises CampaignDirError)
            self.state = json.loads((self.resume / "campaign.json").read_text())
            self.scenario_file = self.resume / "scenario.yaml"
            started = self.state.get("scenario_sha256")
            if started is not None and _sha256(self.scenario_file) != started:  # its rows were made by that file
                raise RunError(f"{self.scenario_file}: changed since the campaign started (its sha256 is not "
                               "campaign.json's scenario_sha256); allowed: the file as the campaign wrote it (start "
                               "a new run for a changed scenario)")
            if args.scenario and Path(args.scenario).read_bytes() != self.scenario_file.read_bytes():
                raise RunError(f"--resume {self.resume}: {args.scenario} differs from the scenario the campaign "
                               "started with (its scenario.yaml); resume without SCENARIO or with the same file")
        elif args.scenario:
            self.scenario_file = Path(args.scenario)
        else:
            raise RunError("run: SCENARIO is required (or --resume DIR)")
        if not self.scenario_file.is_file():
            raise RunError(f"{self.scenario_file}: no such file")
        try:
            # a campaign's scenario.yaml has its swing beside it (swing.yaml), not where its swing: key points
            self.scenario, self.aircraft = load_scenario(self.scenario_file,
                                                         check_swing=self.resume is None and args.swing is None)
        except ConfigError as exc:
            raise RunError(str(exc)) from None
        sc = self.scenario
        mc = sc.monte_carlo
        if self.resume is not None:
            self.seeds = [int(s) for s in self.state["seeds"]]
            if args.seeds is not None and args.seeds != len(self.seeds):
                raise RunError(f"--resume: the campaign has {len(self.seeds)} seeds; --seeds {args.seeds} differs")
            if args.first_seed is not None and args.first_seed != self.seeds[0]:
                raise RunError(f"--resume: the campaign starts at seed {self.seeds[0]}; --first-seed differs")
            self.variant = self.state["variant"]
            if args.variant is not None and args.variant != self.variant:
                raise RunError(f"--resume: the campaign runs variant {self.variant}; --variant {args.variant} "
                               "differs (resume without --variant, or start a new run)")
            sw = self.resume / "swing.yaml"
            self.swing_file = sw if sw.is_file() else None
            if args.swing is not None:
                asked = None if args.swing == "none" else Path(args.swing)
                same = (asked is None and self.swing_file is None) or (
                    asked is not None and asked.is_file() and self.swing_file is not None
                    and asked.read_bytes() == self.swing_file.read_bytes())
                if not same:
                    had = "no swing" if self.swing_file is None else "the swing in its swing.yaml"
                    raise RunError(f"--resume: the campaign calibrates with {had}; --swing {args.swing} differs "
                                   "(resume without --swing, or start a new run)")
        else:
            n = args.seeds if args.seeds is not None else (mc.seeds if mc else 1)
            first = args.first_seed if args.first_seed is not None else (mc.first_seed if mc else 0)
            if not 1 <= n <= MAX_SEEDS:
                raise RunError(f"--seeds: {n}; allowed: 1 to {MAX_SEEDS}")
            if first < 0:
                raise RunError(f"--first-seed: {first}; allowed: 0 or more")
            if first + n - 1 > MAX_SEED:
                opt = f"--first-seed {first}" if args.first_seed is not None else f"--seeds {n}"
                raise RunError(f"{opt}: the last seed {first + n - 1} is above the largest seed; allowed: first "
                               f"seed + seeds - 1 <= {MAX_SEED} (2**63 - 1)")
            self.seeds = list(range(first, first + n))
            self.variant = args.variant or DEFAULT_VARIANT
            self.swing_file = None if sc.on_ground else _resolve_swing(args.swing, sc, self.scenario_file)
        if args.workers is not None and args.workers < 1:
            raise RunError(f"--workers: {args.workers}; allowed: 1 or more")
        self.swing_scenario = None
        if self.swing_file is not None:
            try:
                self.swing_scenario, _ = load_scenario(self.swing_file)
            except ConfigError as exc:
                raise RunError(str(exc)) from None
            if not self.swing_scenario.on_ground:
                where = f"--swing {args.swing}: " if args.swing is not None and self.resume is None else ""
                raise RunError(f"{where}{self.swing_file}: not a compass swing; allowed: a scenario of ground_swing "
                               "segments")
        from runner.pipeline import sensor_spec

        self.spec = sensor_spec(sc, self.aircraft)  # the unit every seed draws (runner.pipeline.run_seed)
        if self.swing_scenario is not None:  # the swing is sensed with this scenario's unit (--swing, --resume)
            from runner.scenario_checks import check_swing_rate

            try:
                check_swing_rate(self.spec.imu_rate_hz, self.swing_scenario, self.swing_file,
                                 str(self.scenario_file), load_yaml(self.scenario_file)[1],
                                 no_swing="--swing none" if self.resume is None else "a new run with --swing none")
            except ConfigError as exc:
                raise RunError(str(exc)) from None
        self.calibrated = sc.on_ground or self.swing_scenario is not None
        _check_gates(str(self.scenario_file), dict(sc.gates), self.calibrated)
        self.rerun = _rerun_target(args.rerun)
        self.mavlink = _mavlink_module(args.mavlink)
        self.mavlink_target = args.mavlink
        self.compare = args.compare
        self.mavlink_speed = args.mavlink_speed
        self.mavlink_attitude = args.mavlink_attitude
        if args.mavlink and not (args.mavlink_speed >= 0 and math.isfinite(args.mavlink_speed)):
            raise RunError(f"--mavlink-speed: {args.mavlink_speed!r}; allowed: >= 0 (0 = as fast as possible)")
        self.results = check_results_root(args.results)
        if self.resume is None:
            check_run_parent(self.results, sc.name)
        self.cluster = args.cluster
        if self.cluster is not None:  # a wrong address fails now, not after the flight and the first seed
            from runner.campaign import _probe_scheduler

            _probe_scheduler(self.cluster)
        self.workers = args.workers
        self.warnings: list[str] = []  # printed once the run directory is in place ({run}: its path)
        self.segment_loads: list = []  # runner.segment_loads.SegmentLoad of the flight (set in _run)


# --------------------------------------------------------------------------- main


def main(args) -> int:
    plan = _Plan(args)
    previous = signal.getsignal(signal.SIGTERM)

    def _term(signum, frame):  # a CI timeout or `kill`: clean up like Ctrl-C
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, _term)
    except ValueError:  # not the main thread
        previous = None
    try:
        return _run(plan, args.quiet)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _run(plan: _Plan, quiet: bool) -> int:
    from runner.flight import fly
    from runner.pipeline import ahrs_settings
    from runner.run_outputs import CampaignDir

    stages = Stages(quiet)
    sc = plan.scenario
    # what the filter will assume (runner.filter_config; every seed's run_seed builds the same): the resume
    # check runs before anything is flown, and metrics.json and filter_settings.yaml record it
    plan.filter_settings = ahrs_settings(plan.spec, None, sc.ahrs)
    if plan.resume is not None and plan.state.get("filter_settings_sha256") not in (
            None, _settings_fingerprint(plan.filter_settings)):
        raise RunError(f"--resume {plan.resume}: what the filter assumes differs from what the campaign's rows "
                       "were made with (campaign.json's filter_settings_sha256; the code that builds the settings "
                       "changed); start a new run")
    flight = fly(sc, plan.aircraft, source=str(plan.scenario_file), progress=not quiet)
    stages.times["fly"] = flight.wall_s
    swing = None
    if sc.on_ground:
        swing = flight  # a swing run calibrates on itself and then scores the AHRS on the ground
    elif plan.swing_scenario is not None:
        with stages("fly_swing", f"compass swing {plan.swing_scenario.name}"):
            swing = fly(plan.swing_scenario, plan.aircraft, source=str(plan.swing_file))
    _check_synthesis(plan, flight, swing)
    if swing is None:
        plan.warnings.append(NO_CARD_WARNING)
    from runner.segment_loads import load_warnings, segment_loads

    plan.segment_loads = segment_loads(flight.truth, sc.segments)
    plan.warnings += load_warnings(plan.segment_loads)
    fingerprint = _truth_fingerprint(flight.truth)
    if plan.resume is not None and plan.state.get("truth_sha256") not in (None, fingerprint):
        raise RunError(f"--resume {plan.resume}: the flight flown now differs from the one the campaign started "
                       "with (JSBSim or the flight code changed); start a new run")

    run = CampaignDir(plan.results, sc.name, resume=plan.resume)
    try:
        with run:
            code = _in_run_dir(plan, run, flight, swing, fingerprint, stages, quiet)
    except BaseException as exc:
        if _interrupted(exc):
            _tell_partial(run, plan, "interrupted")
            return 130
        _tell_partial(run, plan, "failed")
        from sensors.synthesize import SynthesisError

        if isinstance(exc, SynthesisError):  # the truth or the spec cannot be sensed: bad input, one line
            raise RunError(f"{plan.scenario_file}: {exc}") from None
        raise
    for w in plan.warnings:
        print(f"ahrs-testbed run: warning: {w.replace('{run}', str(run.final))}", file=sys.stderr)
    if not quiet:
        print(f"run {sc.name}: {len(plan.seeds)} seed(s) -> {run.final}")
    return code


def _check_synthesis(plan: _Plan, flight, swing) -> None:
    """What the sensors cannot synthesize from the flown truth (:func:`sensors.synthesize.check_inputs`: rates
    above the truth's, a truth too short or not finite) is bad input, found before the run directory is made."""
    from sensors.synthesize import SynthesisError, check_inputs

    for f, file in ((flight, plan.scenario_file), (swing, plan.swing_file)):
        if f is not None:
            try:
                check_inputs(f.truth, plan.spec)
            except SynthesisError as exc:
                raise RunError(f"{file or plan.scenario_file}: {exc}") from None


def _interrupted(exc: BaseException | None) -> bool:
    """A Ctrl-C (or SIGTERM), also when it surfaced as another error: a KeyboardInterrupt raised inside a
    numba-compiled function comes out as ``SystemError(... returned a result with an exception set)``
    chained to it."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _tell_partial(run, plan: _Plan, what: str) -> None:
    if getattr(run, "kept", False):
        n = len(list((run.path / "seeds").glob("*.json")))
        print(f"ahrs-testbed run: {what}; {n} of {len(plan.seeds)} seeds finished are kept in {run.path}; "
              f"continue with: ahrs-testbed run --resume {run.path}", file=sys.stderr)
    elif what == "interrupted":
        print("ahrs-testbed run: interrupted; nothing was left half-written", file=sys.stderr)


def _in_run_dir(plan: _Plan, run, flight, swing, fingerprint: str, stages: Stages, quiet: bool) -> int:
    from runner.campaign import row_of, run_campaign
    from runner.pipeline import run_seed
    from runner.run_outputs import SeedStore, write_json, write_settings
    from runner.scoring import aggregate_runs, evaluate_gates, to_jsonable
    from runner.truth_io import write_truth

    sc = plan.scenario
    path: Path = run.path
    if plan.resume is None:
        run.copy_input(plan.scenario_file, "scenario.yaml")
        if plan.swing_file is not None:
            run.copy_input(plan.swing_file, "swing.yaml")
        plan.state = {
            "scenario": sc.name,
            "seeds": plan.seeds,
            "variant": plan.variant,
            "swing": plan.swing_scenario.name if plan.swing_scenario is not None else None,
            "scenario_sha256": _sha256(plan.scenario_file),
            "truth_sha256": fingerprint,
            "filter_settings_sha256": _settings_fingerprint(plan.filter_settings),
            "code": _code_version(),
            "resumable": len(plan.seeds) > 1,
        }
        write_json(path / "campaign.json", to_jsonable(plan.state))
        if len(plan.seeds) == 1:  # a single run is not resumable: a failure removes its directory
            run.keep_partial = lambda: False
    else:
        for name in DERIVED:
            (path / name).unlink(missing_ok=True)
        code_now = _code_version()
        if plan.state.get("code") != code_now and not quiet:
            print(f"run: note: the campaign started with code {plan.state.get('code')}, resuming with {code_now}",
                  file=sys.stderr)
    store = SeedStore(path)
    done = store.load()
    if not (path / "truth.parquet").exists():
        with stages("truth", "write truth.parquet"):
            write_truth(flight.truth, path / "truth.parquet")

    spec = plan.spec
    rep_seed = plan.seeds[0]
    with stages("seed", f"seed {rep_seed}: sense, {'calibrate, ' if swing else ''}estimate, score"):
        t0 = time.perf_counter()
        rep = run_seed(flight, rep_seed, swing=swing, variant=plan.variant, spec=spec)
        rep_row = row_of(rep, time.perf_counter() - t0)
    if rep_seed not in done:
        store.save(rep_row)
        done[rep_seed] = rep_row
    with stages("outputs", "write sensor log, estimate, errors", total=4 if rep.swing is not None else 3) as bar:
        _write_seed_outputs(path, rep, bar)

    rest = [s for s in plan.seeds if s not in done]
    engine = "in-process"
    if rest or len(plan.seeds) > 1:
        with stages("monte_carlo", f"Monte Carlo: {len(plan.seeds)} seeds", total=len(plan.seeds)) as bar:
            bar.advance(len(plan.seeds) - len(rest))

            def on_row(row):
                store.save(row)
                bar.advance()

            res = run_campaign(flight, rest, swing=swing, variant=plan.variant, spec=spec, on_row=on_row,
                               cluster=plan.cluster, workers=plan.workers)
            engine = res.engine if rest else "resumed"
            if res.resubmitted and not quiet:
                print(f"run: {len(res.resubmitted)} seed(s) rerun after a worker was lost: {res.resubmitted}",
                      file=sys.stderr)
            done.update(res.rows)
    missing = [s for s in plan.seeds if s not in done]
    if missing:  # pragma: no cover - run_campaign returns every seed or raises
        raise RuntimeError(f"seeds {missing} have no result")
    rows = [done[s] for s in plan.seeds]
    flat_rows = [r["metrics"] for r in rows]
    agg = aggregate_runs(flat_rows)
    gates = evaluate_gates(agg, dict(sc.gates)) if sc.gates else []
    consistency = _consistency(rows)

    from runner.run_outputs import runs_table, write_parquet

    write_parquet(path / "runs.parquet", runs_table(rows))
    comparison = None
    if plan.compare and not sc.on_ground:
        from runner.compare import compare

        with stages("compare", f"seed {rep_seed}: ablation variants and imufusion on the same log"):
            comparison = compare(flight, rep, spec)
    write_settings(path / "filter_settings.yaml", plan.filter_settings)
    cal, card = None, None
    if rep.swing is not None:
        cal = list(zip(rep.swing.heading_compass_cal_deg.tolist(), rep.swing.heading_ahrs_deg.tolist(), strict=True))
        card = rep_row.get("card_truth")  # the representative seed's row is always made in this run
    metrics = {
        "scenario": sc.name,
        "variant": plan.variant,
        "seed": rep_seed,
        "seeds": plan.seeds,
        "engine": engine,
        "score": rep.score.to_dict(),
        # the load factor each segment asked for, held for 1 s and peaked at (runner.segment_loads)
        "segment_loads": [x.to_dict() for x in plan.segment_loads],
        "calibration": rep_row.get("swing"),  # the swing's own table 3
        "card_truth": card,  # the card against the injected iron (truth-side; runner.calibration_table)
        # what the filter assumed (runner.filter_config; before the log's temperatures and the card adjust it)
        "filter_settings": to_jsonable(plan.filter_settings),
        "monte_carlo": {"n_runs": len(rows), "aggregate": to_jsonable(agg), "consistency": to_jsonable(consistency)},
        "gates": [to_jsonable(g) for g in gates],
        "gates_passed": all(g.passed for g in gates),
        "comparison": to_jsonable(comparison.to_dict()) if comparison is not None else None,
        "stage_wall_s": {k: round(v, 3) for k, v in stages.times.items()},
        "code": plan.state.get("code"),
    }
    write_json(path / "metrics.json", to_jsonable(metrics))  # strict JSON: the rows carry raw floats
    if not quiet:
        _print_tables(rows, agg, gates, consistency)

    with stages("report", "report.html"):
        _write_report(path, plan, rep, rows, gates, engine, comparison, consistency, cal, card)
    if plan.rerun is not None:
        with stages("rerun", f"Rerun recording ({plan.rerun.mode})"):
            _log_rerun(path, plan, flight, rep, gates)
    if plan.mavlink is not None:
        with stages("mavlink", f"MAVLink to {plan.mavlink_target}"):
            _send_mavlink(path, plan, flight, rep, quiet)
    warn = _model_warning(rows, rep)
    if warn:
        print(f"ahrs-testbed run: warning: {warn}", file=sys.stderr)
    failed = [g for g in gates if not g.passed]
    for g in failed:
        print(f"ahrs-testbed run: gate {g.gate} FAILED: {g.value:.6g}, allowed {g.bound} ({len(rows)} seeds)",
              file=sys.stderr)
    return EXIT_GATES if failed else 0


def _model_warning(rows, rep) -> str | None:
    """The AHRS's self-check over the seeds (:func:`ahrs.estimate.campaign_warning`, as the report does)."""
    from ahrs.estimate import campaign_warning

    return campaign_warning([r["metrics"].get("accel_rejected_frac", math.nan) for r in rows],
                            rep.score.accel_rejected_frac,
                            [r["metrics"].get("air_rejected_frac", math.nan) for r in rows],
                            rep.score.air_rejected_frac)


def _write_seed_outputs(path: Path, rep, bar) -> None:
    from runner.run_outputs import errors_table, estimate_table, write_mag_cal, write_parquet
    from runner.sensor_io import SENSE_FILES, write_sense_outputs

    sense = [path / SENSE_FILES[k] for k in ("parquet", "meta", "errors", "series")]
    if not all(p.exists() for p in sense):  # a resumed run may hold some of them
        for p in sense:
            p.unlink(missing_ok=True)
        write_sense_outputs(path, rep.log, rep.meta, rep.realized, formats=("parquet",))
    bar.advance()
    for name, make in (("estimate.parquet", lambda: estimate_table(rep.estimate)),
                       ("errors.parquet", lambda: errors_table(rep.errors))):
        if not (path / name).exists():
            write_parquet(path / name, make())
        bar.advance()
    if rep.swing is not None:
        if not (path / "mag_cal.yaml").exists():
            write_mag_cal(path / "mag_cal.yaml", rep.swing)
        bar.advance()


def _consistency(rows):
    """The Monte Carlo NEES and common-error share over the seeds (None with one seed, or with rows of a
    resumed run written before rows carried their series)."""
    from runner.consistency import monte_carlo_consistency

    series = [r.get("consistency") for r in rows]
    if len(series) < 2 or any(s is None or not s["t_s"] for s in series):
        return None
    try:
        return monte_carlo_consistency(series)
    except ValueError as e:  # e.g. no time where every seed has a finite NEES: the rest of the run stands
        print(f"ahrs-testbed run: no Monte Carlo consistency: {e}", file=sys.stderr)
        return None


def _write_report(path: Path, plan: _Plan, rep, rows, gates, engine: str, comparison=None,
                  consistency=None, calibration=None, card=None) -> None:
    from runner.report import render_html, write_report

    sc = plan.scenario
    n = len(rows)
    meta = {
        "scenario": sc.name,
        "seed": rep.seed,
        "seeds": f"{plan.seeds[0]}..{plan.seeds[-1]} ({n})" if n > 1 else str(plan.seeds[0]),
        "engine": engine,
        "swing": plan.swing_scenario.name if plan.swing_scenario is not None else ("self" if sc.on_ground else "none"),
        "code": plan.state.get("code", ""),
    }
    title = f"{sc.name}: " + (f"Monte Carlo, {n} seeds (figures: seed {rep.seed})" if n > 1 else f"seed {rep.seed}")
    text = render_html(rep.score, rep.errors, title=title, meta=meta, calibration=calibration, card_truth=card,
                       monte_carlo_rows=[r["metrics"] for r in rows] if n > 1 or gates else None, gates=gates or None,
                       peers=comparison.metrics if comparison is not None else None, consistency=consistency,
                       notes=[NO_CARD_WARNING] if calibration is None and not sc.on_ground else (),
                       segment_loads=plan.segment_loads)
    write_report(path / "report.html", text)


def _log_rerun(path: Path, plan: _Plan, flight, rep, gates) -> None:
    """Record the run to ``--rerun``'s target.  A stream to a viewer that fails (it went away, or never came
    up) is saved as recording.rrd in the run directory instead, with a warning: it never costs the run."""
    from runner.rerun_log import RerunTarget, log_run

    tgt = plan.rerun
    if tgt.mode == "save" and tgt.arg is None:
        tgt = RerunTarget("save", str(path / "recording.rrd"))
    t_end = float(rep.estimate.t_s[-1])
    events: list[tuple[float, str, str]] = [
        (float(rep.estimate.t_s[0]), "INFO", f"{plan.scenario.name}: seed {rep.seed}, variant {plan.variant}")
    ]
    for g in gates:
        events.append((t_end, "INFO" if g.passed else "WARN",
                       f"gate {g.gate}: {g.value:.4g} (allowed {g.bound}) {'PASS' if g.passed else 'FAIL'}"))

    def record(target):
        log_run(flight.truth, rep.estimate, rep.log, events, target, err=rep.errors,
                recording_id=f"{plan.scenario.name}-{run_stamp(path)}")

    if tgt.mode == "save":
        record(tgt)
        return
    try:  # a viewer that went away (or never came up) costs the stream, never the run
        record(tgt)
    except Exception as exc:
        opt = " ".join(w for w in ("--rerun", tgt.mode, tgt.arg) if w)
        what = f"the Rerun recording was not streamed ({opt}: {_first_line(exc)})"
        try:
            record(RerunTarget("save", str(path / "recording.rrd")))
        except Exception as exc2:
            plan.warnings.append(f"{what} and could not be saved ({_first_line(exc2)}); the run is kept in {{run}}; "
                                 "for the recording run it again with --rerun save PATH.rrd")
            return
        plan.warnings.append(f"{what}; it is saved instead: open it with: rerun {{run}}/recording.rrd")


def _send_mavlink(path: Path, plan: _Plan, flight, rep, quiet: bool) -> None:
    """Stream the run as MAVLink; when the link fails (nothing listens, no network) the run is kept and
    mavlink.tlog is still written (everything that would have been sent, as fast as it can be written)."""
    kw = dict(truth=flight.truth, estimate=rep.estimate, sensor_log=rep.log, meta=rep.meta, run_dir=path,
              attitude_source=plan.mavlink_attitude)
    try:
        plan.mavlink.send_run(plan.mavlink_target, quiet=quiet, speed=plan.mavlink_speed, **kw)
    except OSError as exc:
        plan.mavlink.send_run(None, quiet=True, speed=0.0, **kw)
        plan.warnings.append(f"the MAVLink stream to {plan.mavlink_target} failed ({_first_line(exc)}); what it "
                             "would have carried is in {run}/mavlink.tlog (QGroundControl or pymavlink's "
                             "mavplayback.py replay it)")


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _print_tables(rows, agg, gates, consistency=None) -> None:
    from rich import box
    from rich.console import Console
    from rich.table import Table

    from runner.mc_table import runs_table_columns

    console = Console()
    if not console.is_terminal:  # a CI log does not wrap: give the tables room
        console = Console(width=max(console.width, 160))
    flat = [r["metrics"] for r in rows]
    must = len(runs_table_columns(flat, gates or (), rest=False))  # the main metrics and the gated ones
    cols = runs_table_columns(flat, gates or ())[: max(must, (console.width - 8) // 9)]  # what fits, in order
    t = Table(title="per-run metrics (angles in deg)", header_style="bold", box=box.SIMPLE_HEAD)
    t.add_column("seed", justify="right")
    for _, lab in cols:
        t.add_column(lab, justify="right", no_wrap=False, min_width=6)
    for r in rows:
        t.add_row(str(r["seed"]), *[_fmt(r["metrics"].get(k), 1 if k == "nees_mean" else 3) for k, _ in cols])
    console.print(t)
    if len(rows) > 1:
        p = Table(title=f"over {len(rows)} runs", header_style="bold", box=box.SIMPLE_HEAD)
        p.add_column("metric")
        for a in ("p50", "p95", "max", "mean"):
            p.add_column(a, justify="right")
        for k, _ in cols:
            if k in agg:
                p.add_row(k, *[_fmt(agg[k][a]) for a in ("p50", "p95", "max", "mean")])
        console.print(p)
    if consistency is not None:
        from runner.consistency import scatter_summary

        n = consistency.nees
        c = Table(title=f"Monte Carlo consistency over {n.n_runs} seeds ({consistency.n_samples} samples): mean NEES "
                        f"{n.mean_nees:.2f}, inside the 95 % band [{n.bound_lo:.2f}, {n.bound_hi:.2f}] "
                        f"{100 * n.frac_inside:.1f} % (above {100 * n.frac_above:.1f} %)",
                  header_style="bold", box=box.SIMPLE_HEAD)
        for col in ("eps_n axis", "RMS (deg)", "common to all seeds (deg)", "common share", "+-"):
            c.add_column(col, justify="left" if col == "eps_n axis" else "right")
        for a in consistency.rms_deg:
            c.add_row(a, _fmt(consistency.rms_deg[a], 4), _fmt(consistency.common_rms_deg[a], 4),
                      _fmt(consistency.common_share[a], 2), _fmt(consistency.common_share_se[a], 2))
        console.print(c)
        if line := scatter_summary(consistency):
            console.print(line)
        if consistency.by_maneuver:
            b = Table(title="consistency by maneuver (e2/P: error variance over claimed variance, N / E / D; "
                            "along P's principal axes, smallest / middle / largest eigenvalue)",
                      header_style="bold", box=box.SIMPLE_HEAD)
            for col in ("maneuver", "time", "inside", "above", "mean NEES", "e2/P N/E/D", "e2/P principal",
                        "common N/E/D"):
                b.add_column(col, justify="left" if col == "maneuver" else "right")
            for g in consistency.by_maneuver:
                b.add_row(g.kind, _fmt(g.time_share, 2), _fmt(g.frac_inside, 2), _fmt(g.frac_above, 2),
                          _fmt(g.mean_nees, 2), " / ".join(_fmt(v, 2) for v in g.variance_ratio.values()),
                          " / ".join(_fmt(v, 2) for v in g.principal_ratio.values()),
                          " / ".join(_fmt(v, 2) for v in g.common_share.values()))
            console.print(b)
    if gates:
        g = Table(title="gates", header_style="bold", box=box.SIMPLE_HEAD)
        for c in ("gate", "value", "allowed", "result"):
            g.add_column(c, justify="left" if c == "gate" else "right")
        for x in gates:
            g.add_row(x.gate, _fmt(x.value, 4), x.bound, "[green]PASS[/]" if x.passed else "[red]FAIL[/]")
        console.print(g)


def _is_nan(v) -> bool:
    """True for a missing metric or a NaN one (a share that no update fed)."""
    return v is None or math.isnan(float(v))


def _fmt(v, nd: int = 3) -> str:
    if _is_nan(v):
        return "–"
    v = float(v)
    if math.isinf(v):
        return "never" if v > 0 else "-inf"
    return f"{v:.{nd}f}"


def run_stamp(path: Path) -> str:
    """The UTC stamp of a run directory, partial (``.<stamp>.<pid>.partial``) or final."""
    name = path.name
    return name.split(".")[1] if name.startswith(".") else name
