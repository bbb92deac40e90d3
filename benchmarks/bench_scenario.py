"""Benchmark a 20 s scenario at 11 m / 1000 kg (issue 11: <= 100 ms of kernel time), one core.

    python benchmarks/bench_scenario.py [--scenario reach-out] [--height 11000] [--repeat 7]

Reports medians after warm-up of

* kernel time: the integrator over the scenario's 20 s operating block (the
  motion and the sway after it, output every 1/60 s), from the static
  equilibrium at the configuration's height;
* the whole scenario: its script (fork raise, statics, the 20 s block) and the
  post-processing into metrics (``run_scenario``).

Table 7.2 parameters at 11 m / 1000 kg for every scenario and height.
"""
from __future__ import annotations

import argparse
import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from mastsway.model.loader import load_model  # noqa: E402
from mastsway.model.parameters import resolve_parameters  # noqa: E402
from mastsway.model.system import build_system  # noqa: E402
from mastsway.scenarios import load_scenario, run_scenario  # noqa: E402
from mastsway.simulation.simulate import Simulation, _switch, initial_switches  # noqa: E402
from timing import median_time  # noqa: E402  (benchmarks/timing.py)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="reach-out")
    ap.add_argument("--height", type=float, default=11000.0)
    ap.add_argument("--load", type=float, default=1000.0)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    model = load_model()
    params = resolve_parameters(model, "table-7.2", 11000.0, 1000.0)
    system = build_system(model, args.height, args.load)
    scenario = load_scenario(args.scenario)
    bound = scenario.bind(system)
    steps = scenario.script(model)
    last = steps[-1]
    assert last.kind == "dynamic", "the scenario must end with its operating block"
    sim = Simulation(bound, params, steps[:-1])
    setup = sim.run()
    start = setup.statics[-1]
    sw = initial_switches(bound)
    for step in steps:
        if step.kind in ("activate", "deactivate"):
            _switch(bound, sw, step)
    y0 = np.concatenate([start.q, np.zeros_like(start.q)])
    block = lambda: sim.dynamic(start.time, y0, sw, last.duration, last.dtout)  # noqa: E731
    kernel = median_time(block, args.repeat)
    n_steps = block()[2][0]
    whole = median_time(lambda: run_scenario(scenario, system, params), max(3, args.repeat // 2))
    print(f"{args.scenario} at {args.height:g} mm / {args.load:g} kg:")
    print(f"  kernel, {last.duration:g} s operating block:  {kernel * 1e3:8.1f} ms   (target <= 100 ms), "
          f"{n_steps} integrator steps")
    print(f"  whole scenario + metrics:          {whole * 1e3:8.1f} ms")


if __name__ == "__main__":
    main()
