"""Benchmark the catalogue (issue 29): one sway test per build, and a fleet chart's wall time.

    python benchmarks/bench_catalogue.py [--repeat 3] [--workers 2] [--fleet-type duplex-tele] [--fleet-class '2.0t HD']

Per build of the catalogue, at its h_max with its capacity chart's load there and its
default (physical) parameters: the median time of the sway test's free sway after the
shared raise (SwayCheckpoint.run, fit tolerance, 10 s) and the first frequency.  Then the wall
time of ``mastsway chart`` over the builds of one type and class (default heights and loads) on a
local pool of ``--workers`` processes, from an empty folder.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from timing import median_time

from mastsway.catalogue import fleet
from mastsway.model.catalogue import allowed_load, catalogue_builds, entry
from mastsway.model.loader import load_model
from mastsway.model.parameters import resolve_parameters
from mastsway.model.system import build_system
from mastsway.simulation.modes import natural_modes
from mastsway.simulation.checkpoint import SwayCheckpoint


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--fleet-type", default="duplex-tele")
    ap.add_argument("--fleet-class", default="2.0t HD")
    args = ap.parse_args()
    print(f"{'build':<28}{'h [mm]':>8}{'m [kg]':>8}{'ndof':>6}{'sway [ms]':>11}{'f1 [Hz]':>9}")
    times = []
    for name in catalogue_builds():
        e = entry(name)
        h = e["h_max"]
        m = allowed_load(e["capacity"], h)
        model = load_model(None, [], mast=name)
        system = build_system(model, h, m)
        params = resolve_parameters(model, None, h, m)
        test = SwayCheckpoint(system)
        test.run(params)                       # the shared raise, once
        t = median_time(lambda test=test, params=params: test.run(params), args.repeat)
        times.append(t)
        f1 = natural_modes(system, params).frequencies[0]
        print(f"{name:<28}{h:>8g}{m:>8g}{system.ndof:>6}{t * 1e3:>11.1f}{f1:>9.3f}")
    times.sort()
    print(f"{len(times)} builds: median sway test {times[len(times) // 2] * 1e3:.1f} ms, "
          f"slowest {times[-1] * 1e3:.1f} ms")
    names = [n for n, b in catalogue_builds().items()
             if b["type"] == args.fleet_type and b["class"] == args.fleet_class]
    cells = fleet.plan(names)
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        fleet.run_chart(cells, out, args.workers)
        wall = time.perf_counter() - start
    print(f"fleet chart {args.fleet_type} {args.fleet_class}: {len(names)} builds, {len(cells)} cells, {args.workers} workers: "
          f"{wall:.1f} s wall ({wall / len(cells) * 1e3:.0f} ms a cell)")


if __name__ == "__main__":
    main()
