"""Benchmark one fit evaluation (static equilibria + 6 s free sway) per load, 11 m.

    python benchmarks/bench_fit_eval.py [--loads 0,500,1000] [--repeat 15] [--methods rosenbrock,bdf]
                                        [--set solver.fit_max_step=0.02]

For each load, as a fit does it: the integrator and fit tolerance are
calibrated at the parameters (``SwayCheckpoint.calibrate``: the integrator and
loosest rtol whose sway is within ``[solver].fit_accuracy`` = 0.02 mm of an
rtol 1e-8 integration at the fewest right-hand sides), then one
evaluation is timed (median of ``--repeat``, one core) and its sway compared
with an rtol 1e-8 integration (largest marker deviation, mm).  Parameters:
Table 7.2 for 500 and 1000 kg; the table has no 0 kg entry, so 0 kg uses the
500 kg values.  Issue 12's target is <= 5 ms at <= 0.02 mm for every load.
RODAS4 (on request): ``--methods rodas --set solver.fit_max_step=0.02``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")


from mastsway.model.loader import load_model  # noqa: E402
from mastsway.model.parameters import resolve_parameters  # noqa: E402
from mastsway.model.system import build_system  # noqa: E402
from mastsway.simulation.checkpoint import SwayCheckpoint  # noqa: E402

H = 11000.0
TABLE_LOADS = (500.0, 1000.0)   # the loads Table 7.2 has at 11 m


def table_load(load: float) -> float:
    """The Table 7.2 load (kg) whose parameters stand for ``load`` (kg): the nearest (0 kg: 500)."""
    return min(TABLE_LOADS, key=lambda m: abs(m - load))


def evaluation(load: float, repeat: int, method: str, sets=()) -> dict:
    model = load_model(None, sets)
    system = build_system(model, H, load)
    params = resolve_parameters(model, "table-7.2", H, table_load(load))
    test = SwayCheckpoint(system, method=method)
    rtol = test.calibrate(params, model.data["solver"]["fit_accuracy"], 6.0)
    trace = test.run(params, 6.0)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        test.run(params, 6.0)
        times.append(time.perf_counter() - t0)
    tight = SwayCheckpoint(system, rtol=1e-8, method="rosenbrock").run(params, 6.0)
    dev = trace.distance(tight)
    return {"load": load, "table_load": table_load(load), "rtol": rtol, "ms": statistics.median(times) * 1e3,
            "steps": trace.meta["steps"], "fev": trace.meta["fev"], "method": test.method, "deviation": dev}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loads", default="0,500,1000", help="kg, comma-separated")
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--methods", default="rosenbrock,bdf,auto",
                    help="integrators ([solver].fit_method), comma-separated")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                    help="model override, e.g. solver.fit_max_step=0.02 (RODAS4's longer steps)")
    args = ap.parse_args()
    print(f"one fit evaluation, h = {H / 1000:g} m (target <= 5 ms, sway within 0.02 mm of rtol 1e-8)")
    print(f"{'load [kg]':>10}{'params':>14}{'method':>12}{'fit rtol':>10}{'time [ms]':>11}{'steps':>8}"
          f"{'rhs':>8}{'accuracy [mm]':>15}")
    for load, method in ((float(x), m) for x in args.loads.split(",") for m in args.methods.split(",")):
        r = evaluation(load, args.repeat, method, args.sets)
        print(f"{r['load']:>10g}{'7.2@' + format(r['table_load'], 'g') + ' kg':>14}{r['method']:>12}"
              f"{r['rtol']:>10.3g}{r['ms']:>11.2f}{r['steps']:>8d}{r['fev']:>8d}{r['deviation']:>15.4f}")


if __name__ == "__main__":
    main()
