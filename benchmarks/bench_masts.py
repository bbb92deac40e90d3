"""Benchmark every built-in mast (issue 10): full script and fit evaluation, medians, one core.

    python benchmarks/bench_masts.py [--repeat 5]

Per mast, at its highest Table 1.1 height with its rated load and default
parameters: the full scripted sway test (targets for the thesis mast: <= 50 ms)
and "static + 6 s free sway" at the fit tolerance after calibration to
0.02 mm (<= 5 ms), with the number of coordinates.
"""
from __future__ import annotations

import argparse
import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from mastsway.model.library import catalogue  # noqa: E402
from mastsway.model.loader import load_model  # noqa: E402
from mastsway.model.parameters import resolve_parameters  # noqa: E402
from mastsway.model.system import build_system  # noqa: E402
from mastsway.simulation.simulate import Simulation  # noqa: E402
from mastsway.simulation.checkpoint import SwayCheckpoint  # noqa: E402
from timing import median_time  # noqa: E402  (benchmarks/timing.py)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(f"{'mast':<22}{'h [mm]':>8}{'m [kg]':>8}{'ndof':>6}{'script [ms]':>13}{'fit eval [ms]':>15}{'fit rtol':>10}")
    for entry in catalogue():
        name, h, m = entry["name"], max(entry["heights"]), entry["rated_load"]
        model = load_model(None, [], mast=name)
        system = build_system(model, h, m)
        params = resolve_parameters(model, None, h, m)
        full = median_time(lambda: Simulation(system, params).run(), args.repeat)
        test = SwayCheckpoint(system)
        rtol = test.calibrate(params, model.data["solver"]["fit_accuracy"], 6.0)
        fit = median_time(lambda: test.run(params, 6.0), args.repeat)
        print(f"{name:<22}{h:>8g}{m:>8g}{system.ndof:>6}{full * 1e3:>13.1f}{fit * 1e3:>15.2f}{rtol:>10.2g}")


if __name__ == "__main__":
    main()
