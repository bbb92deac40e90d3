"""Benchmark the joint map: the polynomial fitted to all recordings of a campaign at once.

    mastsway campaign run examples/demo_campaign/campaign.toml --out demo-results
    python benchmarks/bench_joint.py demo-results [--campaign examples/demo_campaign/campaign.toml] [--repeat 3]

Times, in this process (one core), on the fits a finished campaign stored: one
evaluation of every configuration with its Jacobian (what each least-squares
iteration costs; median of ``--repeat``), and the whole joint fit over all
configurations from the polynomial through the fitted points (median).  A
campaign run does this fit and one without each configuration (for the
leave-one-out error) as parallel Dask tasks.
"""
from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from mastsway.campaign.joint import joint_fit_task, member_residuals, members_of  # noqa: E402
from mastsway.campaign.maps import build_map, fixed_values  # noqa: E402
from mastsway.campaign.runner import finished_fits, points_of  # noqa: E402
from mastsway.campaign.spec import load_campaign  # noqa: E402

DEMO = Path(__file__).resolve().parents[1] / "examples" / "demo_campaign" / "campaign.toml"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", type=Path, help="a finished campaign's output folder")
    ap.add_argument("--campaign", type=Path, default=DEMO)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    campaign = load_campaign(args.campaign)
    rows = list(finished_fits(campaign, args.results).values())
    points = points_of(rows)
    names = campaign.maps.parameters
    start = build_map(points, "polynomial", names, campaign.maps.degree, fixed_values(points, names))
    members = members_of(campaign, args.results)
    group = tuple(members[p.height, p.load] for p in points)
    values = [start.predict(p.height, p.load) for p in points]
    for m, v in zip(group, values):          # compile and raise once, untimed
        member_residuals(m, v, names)
    evals, fits = [], []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        for m, v in zip(group, values):
            member_residuals(m, v, names)
        evals.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        fit = joint_fit_task(start, group)
        fits.append(time.perf_counter() - t0)
    print(f"{len(points)} configurations, {len(names)} mapped parameters, degree {campaign.maps.degree}")
    print(f"one evaluation of all configurations with Jacobian ({1 + len(names)} simulations each): "
          f"median {statistics.median(evals):.2f} s")
    print(f"joint fit: median {statistics.median(fits):.1f} s, {fit.evaluations} evaluations, "
          f"J {fit.start_criterion:.4g} -> {fit.criterion:.4g} mm^2 ({fit.message})")


if __name__ == "__main__":
    main()
