"""Sway controller targets (issue 30) on the thesis mast, Table 7.2 at 11 m / 1000 kg.

    python benchmarks/bench_control.py [--scenarios reach-out,brake,lift-stop] [--seed 0] [--json]
        [--sensor deflection:inner_guide] [--load 0]

Designs the default controller (accelerometer at the mast frame, 100 Hz, one
sample of delay, limits 1 m/s^2, 20 m/s^3, +-50 mm) and runs each scenario
open loop (as ``mastsway simulate --scenario`` does, its last step 120 s so
that the open loop's settling is seen) and closed loop (the nonlinear mast
with the controller in the loop, sensor noise seeded).  Reports, per scenario,
the inner guide's and the load's settling time into +-10 mm after the motion
ends, open and closed, their ratio (target >= 5), the correction's peak
acceleration, jerk and travel against the limits, and the carriage's final
position error (target <= 5 mm).  ``lift-stop`` rises from 10 m to 11 m (the mast's
h_max: a lift stop that ends at the design height); the controller designed at 11 m runs there as
its nearest (only) point.  ``--load`` runs the truck with another load (kg) under the same
controller, designed at 1000 kg with Table 7.2 (those parameters at every load).  ``--shaper zvd`` adds
reach-out with its command shaped (ZV/ZVD on the linear first mode; the shaped motion ends
later, by the shaper's duration, and settling counts from its end: see ``motion_end_s``).
"""
from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from mastsway.control.closed_loop import compare  # noqa: E402
from mastsway.control.design import default_weights  # noqa: E402
from mastsway.control.feedforward import shaped  # noqa: E402
from mastsway.control.schedule import design_schedule  # noqa: E402
from mastsway.model.loader import load_model  # noqa: E402
from mastsway.model.parameters import resolve_parameters  # noqa: E402
from mastsway.model.system import build_system  # noqa: E402
from mastsway.scenarios import load_scenario  # noqa: E402

SETTINGS = {"lift-stop": []}
#: mm: the fork height a scenario starts from (lift-stop: 10 m, rising 1000 mm to 11 m)
START_HEIGHT = {"lift-stop": 10000.0}
CHANNELS = ("inner_guide", "load")


def ratio(v: dict) -> str:
    return f"{v['ratio']:.0f}x" if v["ratio"] else "-"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", default="reach-out,brake,lift-stop")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--sensor", default="accel:mast_frame")
    ap.add_argument("--filter-hz", type=float, default=None, help="the design's measurement low-pass (0: none)")
    ap.add_argument("--load", type=float, default=1000.0, help="the truck's load, kg (the design: 1000 kg)")
    ap.add_argument("--shaper", choices=["zv", "zvd"], default=None,
                    help="Also run each reach-carriage scenario with its command shaped (feedforward), "
                         "open loop and with the controller")
    args = ap.parse_args()
    model = load_model()
    h, m = 11000.0, 1000.0
    params = resolve_parameters(model, "table-7.2", h, m)
    weights = default_weights(args.sensor.partition(":")[0], filter_hz=args.filter_hz)
    ctrl = design_schedule(model, [(h, m, params)], args.sensor, weights=weights)
    system = build_system(model, h, args.load)
    rows = []
    runs_to_do = [(name, load_scenario(name).with_settings(SETTINGS.get(name, []))) for name in args.scenarios.split(",")]
    if args.shaper:
        runs_to_do += [(f"{name}+{args.shaper}", shaped(sc, system, params, args.shaper)) for name, sc in runs_to_do
                       if sc.motions(system).base_x is not None and name != "brake"]
    for name, sc in runs_to_do:
        start = time.perf_counter()
        base = name.split("+")[0]
        at = build_system(model, START_HEIGHT[base], args.load) if base in START_HEIGHT else system
        runs = compare(sc, at, params, ctrl, seed=args.seed)
        wall = time.perf_counter() - start
        o, c = runs["open_loop"].summary(), runs["closed_loop"].summary()
        row = {"scenario": name, "settings": SETTINGS.get(base, []), "start_height_mm": at.height,
               "load_kg": args.load, "wall_s": round(wall, 1),
               "motion_end_s": runs["closed_loop"].result.window[1],
               "actuator": c["actuator"], "limits": vars(ctrl.limits)}
        for ch in CHANNELS:
            so, scl = o["markers"][ch]["settling_time"], c["markers"][ch]["settling_time"]
            row[ch] = {"peak_open": o["markers"][ch]["peak"], "peak_closed": c["markers"][ch]["peak"],
                       "settling_open": so, "settling_closed": scl,
                       "ratio": (so / max(scl, 1e-9)) if (so is not None and scl is not None) else None}
        rows.append(row)
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(f"thesis mast, Table 7.2, 11 m, load {args.load:g} kg; controller designed at 11 m / 1000 kg: "
          f"{args.sensor}, filter {weights.filter_hz:g} Hz, washout {weights.washout_hz:g} Hz, observer "
          f"{weights.disturbance:g} N, 100 Hz, delay 1 sample; lift-stop from 10 m to 11 m")
    print(f"{'scenario':<11}{'channel':<13}{'peak open':>10}{'closed':>8}{'settle open':>13}{'closed':>8}"
          f"{'ratio':>8}   correction: accel / jerk / travel / final error")
    for r in rows:
        a = r["actuator"]
        for i, ch in enumerate(CHANNELS):
            v = r[ch]
            fmt = lambda x: "never" if x is None else f"{x:.2f}"          # noqa: E731
            tail = (f"   {a['peak_acceleration']:.0f} mm/s^2 / {a['peak_jerk']:.0f} mm/s^3 / {a['travel']:.1f} mm / "
                    f"{a['final_position_error']:.2f} mm  ({r['wall_s']:.0f} s)") if i == 0 else ""
            print(f"{r['scenario'] if i == 0 else '':<11}{ch:<13}{v['peak_open']:>10.1f}{v['peak_closed']:>8.1f}"
                  f"{fmt(v['settling_open']):>13}{fmt(v['settling_closed']):>8}"
                  f"{ratio(v):>8}{tail}")


if __name__ == "__main__":
    main()
