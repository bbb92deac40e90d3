"""Benchmark the grid search of Table 7.1, 11 m / 1000 kg (Theta1 u Theta2, 6820 candidates).

    python benchmarks/bench_grid.py [--limit N] [--workers 2] [--set solver.fit_rtol=1e-4] [--store FILE] [--sample 12]
                                    [--resume] [--screen 1.0] [--off-grid]

Times the grid (the thesis' method, section 7.1) as ``mastsway fit --method grid``
runs it: the fit integrator and tolerance calibrated at the space's centre, batch
evaluation with a persistent worker pool, each result stored in SQLite as it
arrives, J of eq. 7.1 (mast frame, 6 s) against a measurement: the simulation at
the Table 7.2 parameters with c3 = 1.2e9 (the README's ``m11.tsv``, on the grid) or,
with ``--off-grid``, at kappa1 4.2e9, kappa2 1.7e9, kappa3 2.25e9, c3 1.5e9 (between
grid points), plus 0.1 mm of white noise.  The grid runs screened (``--screen`` s,
``mastsway fit``'s default; the time depends on the measurement, as the screening
stops the candidates whose J over the first second exceeds the lowest J) and then
exhaustively (``--screen 0``: every candidate in full; ``--no-exhaustive`` skips it),
and their best candidates and J are checked to be equal.  Prints the wall time and rate, the accuracy
the candidates are computed to (the sway against an rtol 1e-8 integration, mm:
at the centre, where the calibration holds, at ``--sample`` candidates
spread over the grid, at the space's corners and at the best candidate), the work per candidate there (right-hand sides: compare
these, not the seconds, between runs on a busy machine) and the size of the
store (``evaluations.sqlite`` of the run).  ``--limit N`` evaluates N candidates spread evenly over the grid and
extrapolates to all of them.  A fresh temporary store is used unless
``--store`` names one (then stored candidates are not timed again: the run
reports how many were computed).
``--resume``: afterwards, time the same grid once more into a new store that
already holds its first half (a run killed halfway, started again), and print
its rate of computed candidates beside the fresh run's (issue 9).
"""
from __future__ import annotations

import argparse
import itertools
import math
import os
import tempfile
import time
from functools import lru_cache
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from mastsway.errors import MastswaySolverError  # noqa: E402
from mastsway.identification.batch import BatchEvaluator, SimConfig, calibrated, evaluate_one  # noqa: E402
from mastsway.identification.criterion import Criterion  # noqa: E402
from mastsway.identification.search import evaluate_grid  # noqa: E402
from mastsway.identification.spaces import load_space  # noqa: E402
from mastsway.identification.store import EvaluationStore  # noqa: E402
from mastsway.model.parameters import resolve_parameters  # noqa: E402
from mastsway.model.system import build_system  # noqa: E402
from mastsway.simulation.checkpoint import SwayCheckpoint  # noqa: E402
from mastsway.trace import SwayTrace  # noqa: E402

H, M = 11000.0, 1000.0
ON_GRID = {"c3": 1.2e9}                                   #: the README's m11.tsv (Table 7.2 otherwise)
OFF_GRID = {"kappa1": 4.2e9, "kappa2": 1.7e9, "kappa3": 2.25e9, "c3": 1.5e9}


def store_size(path: Path) -> int:
    """Bytes of an SQLite store with its WAL files."""
    return sum(p.stat().st_size for p in (path, Path(f"{path}-wal"), Path(f"{path}-shm")) if p.exists())


@lru_cache(maxsize=2)
def fit_and_tight(config: SimConfig) -> tuple[SwayCheckpoint, SwayCheckpoint]:
    """The sway test at ``config``'s fit integrator and tolerance and an rtol 1e-8 one, built (and
    raised) once for all the accuracy measurements of a run."""
    system = build_system(config.model(), config.height, config.load)
    return SwayCheckpoint(system), SwayCheckpoint(system, rtol=1e-8, method="rosenbrock")


def accuracy_and_work(config: SimConfig, points: list[dict]) -> list[tuple[float, int]]:
    """For each parameter set of ``points`` that has an equilibrium: the largest marker deviation
    (mm) of the sway at ``config``'s fit integrator and tolerance from an rtol 1e-8 integration,
    and the right-hand sides that sway took (the work, which unlike the time does not depend on
    how busy the machine is)."""
    from mastsway.identification.batch import to_parameters

    fit, tight = fit_and_tight(config)
    out = []
    for p in map(to_parameters, points):
        try:
            trace = fit.run(p, config.duration)
        except MastswaySolverError:      # no equilibrium (a corner too soft to hold the load)
            continue
        out.append((trace.distance(tight.run(p, config.duration)), trace.meta["fev"]))
    return out


def corners(space) -> list[dict]:
    """The space's 2^k corners: every free parameter at one of its bounds, the rest at the centre."""
    bounds, centre = space.bounds(), space.centre()
    return [dict(centre, **dict(zip(space.free, c)))
            for c in itertools.product(*(bounds[n] for n in space.free))]


def run_grid(config, space, chosen, objective, workers, progress, store_path: Path, screen: float):
    """(seconds for all but the first candidate, simulations computed (screenings included),
    grid result, store bytes)."""
    with EvaluationStore(store_path) as store, BatchEvaluator(config, store, workers, progress) as ev:
        ev.evaluate(chosen[:1])          # pool start, warm-up: not part of the rate
        start_computed = ev.computed
        t1 = time.perf_counter()
        grid = evaluate_grid(ev, space.free, chosen[1:], objective, len(chosen) - 1, progress=progress,
                             screen=screen)
        t2 = time.perf_counter()
        computed = ev.computed - start_computed + grid.screening["computed"]
    return t2 - t1, computed, grid, store_size(store_path)


def measurement(config: SimConfig, model, off_grid: bool) -> SwayTrace:
    """The sway at the benchmark's truth (see the module docstring) with 0.1 mm of noise."""
    truth = resolve_parameters(model, "table-7.2", H, M).as_dict()
    truth.update(OFF_GRID if off_grid else ON_GRID)
    sim = evaluate_one(config, truth).trace
    rng = np.random.default_rng(12)
    return SwayTrace(sim.time, {m: v + rng.normal(0.0, 0.1, v.size) for m, v in sim.deflection.items()})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=None, help="time N candidates and extrapolate")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--store", default=None, help="SQLite store (default: a fresh temporary one)")
    ap.add_argument("--resume", action="store_true", help="also time a resumed run (first half stored)")
    ap.add_argument("--progress", action="store_true")
    ap.add_argument("--sample", type=int, default=12, help="candidates whose accuracy is measured")
    ap.add_argument("--screen", type=float, default=1.0, help="screening window, s (0: exhaustive only)")
    ap.add_argument("--no-exhaustive", action="store_true", help="skip the exhaustive run")
    ap.add_argument("--off-grid", action="store_true", help="a measurement between grid points")
    args = ap.parse_args()

    criterion = Criterion.from_options("mast_frame", 6.0)
    config = SimConfig(H, M, criterion.sim_duration, None, tuple(args.sets))
    model = config.model()
    base = resolve_parameters(model, None, H, M)
    space = load_space("table-7.1", model, H, M).resolve(base)
    t0 = time.perf_counter()
    config = calibrated(config, space.centre())
    t_cal = time.perf_counter() - t0
    fit_rtol = config.model().data["solver"]["fit_rtol"]
    fit_method = config.model().data["solver"]["fit_method"]
    n_all = space.count()
    stride = max(1, math.ceil(n_all / args.limit)) if args.limit else 1
    chosen = list(itertools.islice(space.candidates(), 0, None, stride))[:args.limit or None]
    objective = criterion.bind(measurement(config, model, args.off_grid))
    print(f"Table 7.1, {H / 1000:g} m / {M:g} kg: {n_all} candidates; timing {len(chosen)} "
          f"(every {stride}th), {args.workers} workers, {fit_method} at fit_rtol {fit_rtol:g} (calibrated in "
          f"{t_cal:.2f} s), window {criterion.window:g} s")
    n_sample = max(0, args.sample)
    (dev, fev), *sample = accuracy_and_work(
        config, [space.centre(), *chosen[::max(1, len(chosen) // max(1, n_sample))][:n_sample]])
    spread, work = zip(*sample) if sample else ((), ())
    print(f"accuracy against an rtol 1e-8 integration (fits: <= 0.02 mm): the centre's sway (where it "
          f"is calibrated) {dev:.4f} mm" + (f"; of {len(sample)} candidates spread over the grid: median "
                                            f"{np.median(spread):.4f} mm, largest {max(spread):.4f} mm"
                                            if sample else ""))
    print(f"work per candidate (right-hand sides of the free sway): the centre {fev}"
          + (f", median of the {len(sample)} {int(np.median(work))}" if sample else ""))
    edge = [d for d, _ in accuracy_and_work(config, corners(space))]
    print(f"  at the space's {2 ** len(space.free)} corners ({len(edge)} of them with an equilibrium): "
          f"median {np.median(edge):.4f} mm, largest {max(edge):.4f} mm")

    screens = [args.screen] + ([0.0] if args.screen > 0 and not args.no_exhaustive else [])
    with tempfile.TemporaryDirectory() as tmp:
        grids = {}
        for screen in screens:
            store_path = Path(args.store) if args.store else Path(tmp) / f"bench-{screen:g}.sqlite"
            seconds, computed, grid, size = run_grid(config, space, chosen, objective, args.workers,
                                                     args.progress, store_path, screen)
            grids[screen] = grid
            how = (f"screened for {screen:g} s, {grid.simulated} of them in full" if grid.screen
                   else "exhaustive: every candidate in full")
            print(f"{len(chosen) - 1} candidates ({how}; {computed} simulations computed, "
                  f"{len(grid.failures)} failed) in {seconds:.2f} s")
            if stride > 1 or args.limit:
                print(f"  extrapolated full grid ({n_all} candidates): {seconds * n_all / len(chosen):.1f} s")
            else:
                print(f"  full grid wall time: {seconds:.1f} s (target <= 10 s)")
            per = size / max(1, len(chosen))
            print(f"  evaluations.sqlite: {size / 1e6:.1f} MB, {per / 1e3:.2f} kB per candidate "
                  f"(a {n_all}-candidate grid: {n_all * per / 1e6:.1f} MB, target <= 20 MB)")
            best = {k: f"{grid.best[k]:.3g}" for k in space.free}
            print(f"  best candidate: {best}, J = {grid.best_value.J:.6g} mm^2")
        if len(grids) == 2:
            a, b = grids.values()
            assert a.best == b.best and a.best_value.J == b.best_value.J, "screening changed the best"
            print("screened and exhaustive grids: the same best candidate and J")
        (at_best, _), = accuracy_and_work(config, [grid.best])
        print(f"the best candidate's sway within {at_best:.4f} mm of an rtol 1e-8 integration")
        if args.resume:
            resumed = Path(tmp) / "resumed.sqlite"
            with EvaluationStore(resumed) as store, BatchEvaluator(config, store, args.workers) as ev:
                ev.evaluate(chosen[:len(chosen) // 2])   # what the killed run had stored
            seconds, computed, grid2, _ = run_grid(config, space, chosen, objective, args.workers,
                                                   args.progress, resumed, 0.0)
            fresh = grids[0.0] if 0.0 in grids else None
            assert fresh is None or np.array_equal(grid2.J, fresh.J), "a resumed grid must give the fresh grid's J"
            print(f"resumed exhaustive grid (first half stored): {computed} computed in {seconds:.2f} s"
                  + ("; J identical to the fresh run" if fresh is not None else ""))


if __name__ == "__main__":
    main()
