"""``ahrs-testbed fly SCENARIO`` and ``ahrs-testbed validate FILE...``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from runner.config import ConfigError
from runner.output_files import check_results_root
from runner.results import RunDir, check_run_parent
from runner.scenario import load_scenario


def add_validate_parser(sub) -> None:
    p = sub.add_parser("validate", help="check scenario files without flying them")
    p.add_argument("files", nargs="+", metavar="FILE")
    p.set_defaults(func=validate_main)


def add_parser(sub) -> None:
    p = sub.add_parser("fly", help="fly a scenario in JSBSim and record exact truth")
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("--results", default="results", help="results root (default: ./results)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(func=main)


def validate_main(args) -> int:
    status = 0
    for f in args.files:
        try:
            scenario, aircraft = load_scenario(f, check_swing=True)
        except ConfigError as exc:
            print(str(exc), file=sys.stderr)
            status = 2
            continue
        print(f"{f}: ok ({len(scenario.segments)} segments, aircraft {aircraft.name})")
    return status


def main(args) -> int:
    from runner.flight import fly
    from runner.segment_loads import load_warnings, segment_loads
    from runner.truth_io import write_truth

    scenario, aircraft = load_scenario(args.scenario)
    check_results_root(args.results)
    check_run_parent(Path(args.results), scenario.name)  # before the flight, not after it
    result = fly(scenario, aircraft, source=args.scenario, progress=not args.quiet)
    loads = segment_loads(result.truth, scenario.segments)
    with RunDir(Path(args.results), scenario.name) as run:
        write_truth(result.truth, run.path / "truth.parquet")
        run.copy_input(args.scenario, "scenario.yaml")
        summary = {
            "scenario": scenario.name,
            "duration_s": float(result.truth.t_s[-1]),
            "samples": len(result.truth),
            "sim_hz": scenario.rates.sim_hz,
            "segments": result.truth.segment_names,
            # the load factor each segment asked for, held for 1 s and peaked at (runner.segment_loads)
            "segment_loads": [x.to_dict() for x in loads],
            "wall_s": result.wall_s,
        }
        (run.path / "flight.json").write_text(json.dumps(summary, indent=2))
    for w in load_warnings(loads):
        print(f"ahrs-testbed fly: warning: {w}", file=sys.stderr)
    if not args.quiet:
        print(f"flew {scenario.name}: {summary['duration_s']:.0f} s of flight in {result.wall_s:.1f} s -> {run.final}")
    return 0
