"""How smooth the fit criterion J is in the parameters at the fit's integrator (trust, issue 12).

    python benchmarks/bench_smoothness.py [--height 11000] [--loads 500,1000] [--window 3]
                                          [--names kappa1,kappa2,kappa3,c3] [--span 0.01]
                                          [--set solver.fit_rtol=3.16e-4]

A fit's finite-difference Jacobian (1 % steps) and its stopping point see J as
the integrator computes it. An adaptive integrator's error changes in jumps
from one parameter set to the next (another step or order sequence), so J is
a smooth function plus scatter.  For each load and parameter this scans J
(eq. 7.1, mast frame, ``--window`` s, against the rtol 1e-8 sway at Table 7.2's
values: J = 0 there for an exact integrator) over +-``--span`` of the parameter
in 41 points.  It fits a quadratic and prints J's span, the scatter about the
quadratic (mm^2), and the quadratic's minimum (where a fit would stop; the
truth is 1).  A change to the integrators that makes the scatter larger makes
fits less accurate even when its error at one parameter set is no larger.
In session 12, a renewal of the joints' Jacobian share did just that: 13-30 %
fewer right-hand sides, 24-34 % more scatter, and a joint fit's kappa3 1.8 %
off instead of 0.6 % (reverted).
"""
from __future__ import annotations

import argparse
import os

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from mastsway.identification.batch import SimConfig, calibrated, evaluate_one  # noqa: E402
from mastsway.identification.criterion import Criterion  # noqa: E402
from mastsway.model.parameters import resolve_parameters  # noqa: E402
from bench_fit_eval import table_load  # noqa: E402  (benchmarks/bench_fit_eval.py)


def scan(config: SimConfig, objective, values: dict, name: str, span: float) -> tuple[float, float, float]:
    """(span of J, scatter of J about its quadratic fit, the quadratic's minimum as a factor of
    the parameter) over 41 values of ``name`` within +-``span`` (relative)."""
    factors = np.linspace(1.0 - span, 1.0 + span, 41)
    j = []
    for f in factors:
        r = objective.residuals(evaluate_one(config, {**values, name: values[name] * f}).trace)
        j.append(float(r @ r))
    j = np.array(j)
    c = np.polyfit(factors - 1.0, j, 2)
    minimum = 1.0 - c[1] / (2.0 * c[0]) if c[0] > 0 else float("nan")
    return float(np.ptp(j)), float(np.std(j - np.polyval(c, factors - 1.0))), minimum


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--height", type=float, default=11000.0, help="mm")
    ap.add_argument("--loads", default="500,1000", help="kg, comma-separated")
    ap.add_argument("--window", type=float, default=3.0, help="s after release")
    ap.add_argument("--names", default="kappa1,kappa2,kappa3,c3")
    ap.add_argument("--span", type=float, default=0.01, help="relative half width of the scan")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                    help="model override, e.g. solver.fit_rtol=3.16e-4 (the calibration starts there)")
    args = ap.parse_args()
    criterion = Criterion.from_options("mast_frame", args.window)
    print(f"J over +-{args.span:g} of each parameter, h = {args.height:g} mm, {args.window:g} s window "
          f"(J in mm^2; scatter about a quadratic; the quadratic's minimum, truth 1)")
    print(f"{'load [kg]':>10}{'integrator':>24}{'parameter':>11}{'J span':>11}{'scatter':>11}"
          f"{'scatter/span':>14}{'minimum':>10}")
    for load in (float(x) for x in args.loads.split(",")):
        base = SimConfig(args.height, load, criterion.sim_duration, None, ("solver.rtol=1e-4", *args.sets))
        values = resolve_parameters(base.model(), "table-7.2", args.height, table_load(load)).as_dict()
        tight = SimConfig(args.height, load, criterion.sim_duration, None,
                          (*base.sets, "solver.fit_rtol=1e-8", "solver.fit_method=rosenbrock"))
        objective = criterion.bind(evaluate_one(tight, values).trace)
        config = calibrated(base, values)
        solver = config.model().data["solver"]
        label = f"{solver['fit_method']} {solver['fit_rtol']:.3g}"
        for name in args.names.split(","):
            width, scatter, minimum = scan(config, objective, values, name, args.span)
            print(f"{load:>10g}{label:>24}{name:>11}{width:>11.4g}{scatter:>11.3g}"
                  f"{scatter / width if width else float('nan'):>14.3f}{minimum:>10.4f}")


if __name__ == "__main__":
    main()
