"""Flight-layer cost: JSBSim stepping alone vs the full flight layer (autopilot + recording).

Both fly the same scenario: the layer flies it under the maneuver autopilot and records truth; then
JSBSim alone replays the autopilot's recorded stick inputs at the same steps (the only Python work
left per step is ``fdm.run()``).  Prints seconds of flight per wall second for each and their ratio
(target: layer / JSBSim-alone <= 1.5).

    .venv/bin/python bench/bench_flight.py [SCENARIO.yaml]   (default scenarios/demo.yaml)
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from runner.flight import _new_fdm, fly
from runner.scenario import load_scenario


def jsbsim_alone(scenario, aircraft, controls, steps: int) -> float:
    fdm = _new_fdm(scenario, aircraft)
    pm = fdm.get_property_manager()
    nodes = [pm.get_node(n, True) for n in ("fcs/aileron-cmd-norm", "fcs/elevator-cmd-norm",
                                             "fcs/throttle-cmd-norm", "fcs/speedbrake-cmd-norm")]
    ticks = {int(row[0]): row[1:] for row in controls}
    run = fdm.run
    t0 = time.perf_counter()
    for k in range(steps):
        c = ticks.get(k)
        if c is not None:
            for node, v in zip(nodes, c, strict=True):
                node.set_double_value(float(v))
        run()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", type=Path,
                    default=Path(__file__).resolve().parents[1] / "scenarios/demo.yaml",
                    help="scenario YAML to fly (default scenarios/demo.yaml)")
    scenario, aircraft = load_scenario(ap.parse_args().scenario)
    fly(scenario, aircraft)  # warm-up (imports, JIT, file cache)
    t0 = time.perf_counter()
    res = fly(scenario, aircraft, record_controls=True)
    layer = time.perf_counter() - t0
    alone = jsbsim_alone(scenario, aircraft, res.controls, res.jsbsim_steps)
    sim_s = float(res.truth.t_s[-1])
    n = res.jsbsim_steps
    print(f"scenario {scenario.name}: {sim_s:.0f} s of flight, {n} steps at {scenario.rates.sim_hz:.0f} Hz")
    print(f"JSBSim alone : {sim_s / alone:8.1f} s of flight per wall second ({alone / n * 1e6:.2f} us/step)")
    print(f"flight layer : {sim_s / layer:8.1f} s of flight per wall second ({layer / n * 1e6:.2f} us/step)")
    print(f"layer / JSBSim-alone = {layer / alone:.2f}   (target <= 1.5)")


if __name__ == "__main__":
    main()
