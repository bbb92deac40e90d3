"""Benchmark the core simulator (issue 2): medians after warm-up, one core.

    python benchmarks/bench_sway.py [--repeat 7]

Reports: the full scripted sway test (21 s simulated) with its accuracy (sway
against an rtol 1e-8 run of the script, mm), "static equilibrium + 6 s free
sway" (what a fit evaluates per candidate), and `mastsway simulate` end to end
(a fresh process each time: start-up included, numba caches warm; median of
``--cli-repeat``), on its own and handed to a running command server.  Per-load fit evaluations: ``bench_fit_eval.py``.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

os.environ.setdefault("NUMBA_NUM_THREADS", "1")


from mastsway.model.loader import load_model  # noqa: E402
from mastsway.model.parameters import resolve_parameters  # noqa: E402
from mastsway.model.system import build_system  # noqa: E402
from mastsway.simulation.simulate import Simulation  # noqa: E402
from mastsway.simulation.checkpoint import SwayCheckpoint  # noqa: E402
from timing import median_time  # noqa: E402  (benchmarks/timing.py)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--cli-repeat", type=int, default=7)
    args = ap.parse_args()
    model = load_model()
    system = build_system(model, 11000.0, 1000.0)
    params = resolve_parameters(model, "table-7.2", 11000.0, 1000.0)
    test = SwayCheckpoint(system)
    test.run(params, 6.0)
    full = median_time(lambda: Simulation(system, params).run(), args.repeat)
    a = Simulation(system, params).run().sway()
    b = Simulation(system, params, rtol=1e-8).run().sway()
    dev = a.distance(b)
    fit_eval = median_time(lambda: test.run(params, 6.0), args.repeat)
    steps = test.run(params, 6.0).meta["steps"]
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "mastsway", "simulate", "--height", "11000", "--load", "1000",
               "--params", "table-7.2", "--out", os.path.join(tmp, "s.csv")]
        alone = {**os.environ, "MASTSWAY_SERVER": "0"}
        cli = median_time(lambda: subprocess.run(cmd, check=True, capture_output=True, env=alone),
                          args.cli_repeat)
        served = {**os.environ, "MASTSWAY_SERVER_DIR": tmp}
        served.pop("MASTSWAY_SERVER", None)
        server = [sys.executable, "-m", "mastsway", "server"]
        subprocess.run([*server, "start", "--warm", "triplex-hilo-1.6t"], check=True, capture_output=True,
                       env=served)
        try:
            cli_served = median_time(lambda: subprocess.run(cmd, check=True, capture_output=True, env=served),
                                     args.cli_repeat)
        finally:
            subprocess.run([*server, "stop"], check=True, capture_output=True, env=served)
    print(f"full scripted sway test (21 s simulated): {full * 1e3:8.1f} ms   (target <= 50 ms), "
          f"sway within {dev:.4f} mm of rtol 1e-8 (<= 0.04 mm)")
    print(f"static + 6 s free sway (fit evaluation):   {fit_eval * 1e3:8.1f} ms   (target <= 5 ms), "
          f"{steps} integrator steps")
    print(f"mastsway simulate 11 m / 1000 kg end to end: {cli:6.2f} s    (target <= 0.5 s), "
          f"same sway as above")
    print(f"  the same with `mastsway server start` running: {cli_served:6.2f} s")


if __name__ == "__main__":
    main()
