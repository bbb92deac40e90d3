"""Benchmark the exports (issue 13): medians after warm-up, one core.

    python benchmarks/bench_export.py [--repeat 5]

Reports: one linear model (equilibrium, K, C, B, C matrices), the exact linear
response of a 6 s pull at 60 Hz, and the co-simulation slave's cost per
second of mast time at 100 Hz communication against one uninterrupted run of
the same 6 s (the price of restarting the integrator at every communication point).
"""
from __future__ import annotations

import argparse
import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from mastsway.export.cosim import MastCoSimulation  # noqa: E402
from mastsway.export.response import linear_response  # noqa: E402
from mastsway.export.statespace import linear_model  # noqa: E402
from mastsway.model.loader import load_model  # noqa: E402
from mastsway.model.parameters import resolve_parameters  # noqa: E402
from mastsway.model.system import build_system  # noqa: E402
from mastsway.physics.profiles import Profile  # noqa: E402
from timing import median_time  # noqa: E402  (benchmarks/timing.py)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    model = load_model()
    system = build_system(model, 11000.0, 1000.0)
    params = resolve_parameters(model, "table-7.2", 11000.0, 1000.0)
    lm = linear_model(system, params)
    t = 7.0 + np.arange(361) / 60
    pull = Profile.step5(7.2, 0.0, 8.2, 10.0)
    build = median_time(lambda: linear_model(system, params), args.repeat)
    response = median_time(lambda: linear_response(lm.A, lm.B[:, :1], lm.C, lm.D[:, :1], [(pull, 0)], 7.0, t),
                           args.repeat)
    print(f"linear model (11 m / 1000 kg)        {build:8.3f} s")
    print(f"linear response, 6 s at 60 Hz        {response:8.3f} s")

    def slave(dt: float) -> None:
        sim = MastCoSimulation(system, params)
        for k in range(int(round(6.0 / dt))):
            sim.step(k * dt, dt, 1000.0, 0.0)          # a 1000 N pull step at time 0

    whole = median_time(lambda: slave(6.0), args.repeat)
    stepped = median_time(lambda: slave(0.01), args.repeat)
    print(f"FMU slave, 6 s in one step           {whole:8.3f} s")
    print(f"FMU slave, 6 s at 100 Hz             {stepped:8.3f} s  ({stepped / whole:.1f}x)")


if __name__ == "__main__":
    main()
