"""Benchmark the grid search of Table 7.1, 11 m / 1000 kg (Theta1 u Theta2, 6820 candidates).

    python benchmarks/bench_grid.py [--limit N] [--workers 2] [--set solver.fit_rtol=1e-4] [--store FILE]

Times the exhaustive grid (the thesis' method, section 7.1) as ``mastsway fit
--method grid`` runs it: batch evaluation with a persistent worker pool, each
result stored in SQLite as it arrives, J of eq. 7.1 (mast frame, 6 s) against
a measurement.  The measurement is the simulation at the Table 7.2 parameters
(the cost does not depend on it).  ``--limit N`` evaluates N candidates spread
evenly over the grid and extrapolates to all of them.  A fresh temporary store
is used unless ``--store`` names one (then stored candidates are not timed
again: the run reports how many were computed).
"""
from __future__ import annotations

import argparse
import itertools
import math
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from mastsway.identification.batch import BatchEvaluator, SimConfig, evaluate_one  # noqa: E402
from mastsway.identification.criterion import Criterion  # noqa: E402
from mastsway.identification.search import evaluate_grid  # noqa: E402
from mastsway.identification.spaces import load_space  # noqa: E402
from mastsway.identification.store import EvaluationStore  # noqa: E402
from mastsway.model.parameters import resolve_parameters  # noqa: E402

H, M = 11000.0, 1000.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=None, help="time N candidates and extrapolate")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--store", default=None, help="SQLite store (default: a fresh temporary one)")
    ap.add_argument("--progress", action="store_true")
    args = ap.parse_args()

    criterion = Criterion.from_options("mast_frame", 6.0)
    config = SimConfig(H, M, criterion.sim_duration, None, tuple(args.sets))
    model = config.model()
    base = resolve_parameters(model, None, H, M)
    space = load_space("table-7.1", model, H, M).resolve(base)
    n_all = space.count()
    stride = max(1, math.ceil(n_all / args.limit)) if args.limit else 1
    chosen = list(itertools.islice(space.candidates(), 0, None, stride))[:args.limit or None]
    truth = resolve_parameters(model, "table-7.2", H, M).as_dict()
    objective = criterion.bind(evaluate_one(config, truth).trace)
    print(f"Table 7.1, {H / 1000:g} m / {M:g} kg: {n_all} candidates; timing {len(chosen)} "
          f"(every {stride}th), {args.workers} workers, solver fit_rtol "
          f"{model.data['solver']['fit_rtol']:g}, window {criterion.window:g} s")

    with tempfile.TemporaryDirectory() as tmp:
        store_path = Path(args.store) if args.store else Path(tmp) / "bench.sqlite"
        with EvaluationStore(store_path) as store, \
                BatchEvaluator(config, store, args.workers, args.progress) as ev:
            t0 = time.perf_counter()
            ev.evaluate(chosen[:1])          # pool start, warm-up: not part of the rate
            t1 = time.perf_counter()
            grid = evaluate_grid(ev, space.free, chosen[1:], objective, len(chosen) - 1,
                                 progress=args.progress)
            t2 = time.perf_counter()
            computed = ev.computed
    rate = (computed - 1) / (t2 - t1) if computed > 1 else float("nan")
    print(f"start-up + first candidate: {t1 - t0:.2f} s")
    print(f"{len(chosen) - 1} candidates ({computed - 1} computed, {len(grid.failures)} failed) "
          f"in {t2 - t1:.2f} s: {rate:.2f} evaluations/s "
          f"({args.workers / rate if rate == rate else float('nan'):.3f} s per evaluation per worker)")
    if stride > 1 or args.limit:
        print(f"extrapolated full grid ({n_all} candidates): {n_all / rate / 60:.1f} min")
    else:
        print(f"full grid wall time: {t2 - t0:.1f} s")
    best = {k: f"{grid.best[k]:.3g}" for k in space.free}
    print(f"best of the timed candidates: {best}, J = {grid.best_value.J:.4g} mm^2")


if __name__ == "__main__":
    main()
