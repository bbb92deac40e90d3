"""Calibrate the physical joint model against the six identified configurations of Table 7.2.

For each Table 7.2 configuration (7, 9.5, 11 m x 500, 1000 kg of the thesis
mast) the sway test is run with Table 7.2's parameters and with the physical
joint model (:mod:`mastsway.model.joint_model`); the mast-frame marker's
frequency f (Hz), damping ratio zeta (-) and peak deflection (mm, the largest
|x| after release) are compared.  scipy's ``least_squares`` fits the
calibrated constants (log scale; the damping exponent linear) to the 18
residuals log(f / f_7.2), 0.3 log(zeta / zeta_7.2), log(peak / peak_7.2)
(Table 7.2's damping is weakly identified), starting from the stored constants.
Leave-one-out: the fit repeated without each configuration, that
configuration then predicted.

    python -m mastsway.catalogue.calibrate      # writes mastsway/data/joint_model.toml (~6 min, 2 cores)
"""
from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from mastsway.errors import NoEquilibriumError
from mastsway.measurements.characteristics import characterize_marker
from mastsway.model.joint_model import (
    CALIBRATED,
    FIXED,
    INITIAL,
    default_constants,
    joint_parameters,
)
from mastsway.model.loader import load_model
from mastsway.model.parameters import resolve_parameters
from mastsway.model.system import build_system
from mastsway.simulation.checkpoint import SwayCheckpoint

THESIS_BUILD_NAME = "triplex-hilo-1.6t-11000"
CONFIGURATIONS = [(h, m) for h in (7000.0, 9500.0, 11000.0) for m in (500.0, 1000.0)]
RTOL = 1e-4                 #: integrator tolerance of the calibration's sway tests
WINDOW = 6.0                #: s after release (the criterion's window)
MARKER = "mast_frame"
VERBOSE = False
#: weight of the damping ratio's residuals: Table 7.2's zeta is weakly identified (its c3 spans
#: 8e8 to 2e11 N mm s/rad, and zeta at 11 m, 500 kg is a fifth of its neighbours')
ZETA_WEIGHT = 0.3
MAIN_NFEV = 30              #: evaluations of the fit on all six, from the stored constants
LOO_NFEV = 8                #: evaluations of each leave-one-out fit
LOG_SCALED = ("roller_stiffness", "bending_length", "damping_time", "kappa_tilt")
#: the search box of the constants (units: mastsway.model.joint_model.UNITS)
BOUNDS = ({"roller_stiffness": 1e3, "bending_length": 0.05, "damping_time": 1e-4, "damping_exponent": -2.0,
           "kappa_tilt": 1e9},
          {"roller_stiffness": 1e6, "bending_length": 20.0, "damping_time": 1e2, "damping_exponent": 2.0,
           "kappa_tilt": 2e10})


@dataclass
class Figures:
    """The sway test's mast-frame f (Hz), zeta (-) and peak deflection (mm)."""

    f: float
    zeta: float
    peak: float

    def as_list(self) -> list[float]:
        return [self.f, self.zeta, self.peak]


class Calibration:
    """The six configurations' sway tests, built once (the raise is shared by every run)."""

    def __init__(self, rtol: float = RTOL):
        self.model = load_model(None, [], mast=THESIS_BUILD_NAME)
        self.tests = {}
        for h, m in CONFIGURATIONS:
            self.tests[(h, m)] = SwayCheckpoint(build_system(self.model, h, m), rtol=rtol, method="rosenbrock")

    def figures(self, h: float, m: float, parameters) -> Figures:
        trace = self.tests[(h, m)].run(parameters, WINDOW)
        x = trace.deflection[MARKER]
        c = characterize_marker(trace.time, x, None, MARKER)
        f = c.frequency if math.isfinite(c.frequency) else 0.01
        z = c.damping_ratio if math.isfinite(c.damping_ratio) and c.damping_ratio > 0 else 1e-4
        return Figures(float(f), float(z), float(np.abs(x).max()))

    def table_7_2(self, h: float, m: float) -> Figures:
        return self.figures(h, m, resolve_parameters(self.model, "table-7.2", h, m))

    def physical(self, h: float, m: float, constants: dict) -> Figures:
        return self.figures(h, m, joint_parameters(self.model.data, h, m, constants))


def constants_of(x: np.ndarray) -> dict:
    out = {k: (math.exp(v) if k in LOG_SCALED else float(v)) for k, v in zip(CALIBRATED, x)}
    return {**out, **FIXED}


def vector_of(constants: dict) -> np.ndarray:
    return np.array([math.log(constants[k]) if k in LOG_SCALED else constants[k] for k in CALIBRATED])


def residuals(cal: Calibration, targets: dict, constants: dict, configurations) -> np.ndarray:
    out = []
    if VERBOSE:
        print({k: f"{constants[k]:.4g}" for k in CALIBRATED}, flush=True)
    for hm in configurations:
        try:
            got, want = cal.physical(*hm, constants), targets[hm]
        except NoEquilibriumError:          # a constant too soft for the mast to stand: far off
            out += [5.0, 5.0, 5.0]
            continue
        out += [math.log(got.f / want.f), ZETA_WEIGHT * math.log(got.zeta / want.zeta),
                math.log(got.peak / want.peak)]
    return np.array(out)


def fit(cal: Calibration, targets: dict, configurations, start: dict | None = None,
        max_nfev: int = 15) -> tuple[dict, object]:
    x0 = vector_of(start or {**INITIAL, **FIXED})
    lo = vector_of({**BOUNDS[0], **FIXED})
    hi = vector_of({**BOUNDS[1], **FIXED})
    res = least_squares(lambda x: residuals(cal, targets, constants_of(x), configurations), x0,
                        bounds=(lo, hi), diff_step=1e-3, x_scale=1.0, max_nfev=max_nfev)
    return constants_of(res.x), res


def _leave_out(hm, targets: dict, constants: dict) -> dict:
    """The constants fitted without configuration ``hm`` (from the full fit's)."""
    rest = [c for c in CONFIGURATIONS if c != hm]
    return fit(Calibration(), targets, rest, constants, max_nfev=LOO_NFEV)[0]


def calibrate() -> dict:
    """Fit on all six configurations and leave each out once; the figures of every configuration."""
    cal = Calibration()
    targets = {hm: cal.table_7_2(*hm) for hm in CONFIGURATIONS}
    constants, res = fit(cal, targets, CONFIGURATIONS, default_constants(), max_nfev=MAIN_NFEV)
    rows = []
    with ProcessPoolExecutor(max_workers=2) as pool:    # the six leave-one-out fits, in parallel
        loos = list(pool.map(_leave_out, CONFIGURATIONS, [targets] * 6, [constants] * 6))
    for hm, loo in zip(CONFIGURATIONS, loos):
        rows.append({"height": hm[0], "load": hm[1], "table_7_2": targets[hm].as_list(),
                     "physical": cal.physical(*hm, constants).as_list(),
                     "leave_one_out": cal.physical(*hm, loo).as_list(),
                     "leave_one_out_constants": {k: loo[k] for k in CALIBRATED}})
    return {"constants": {k: constants[k] for k in CALIBRATED}, "cost": float(res.cost),
            "nfev": int(res.nfev), "rows": rows}


def _toml(result: dict) -> str:
    lines = ["# mastsway joint model: constants calibrated by `python -m mastsway.catalogue.calibrate`",
             "# against the sway tests of Table 7.2 (mast frame f, zeta, peak; docs/catalogue.md).",
             f"# figures are [f Hz, zeta -, peak mm] of the sway test, rtol {RTOL:g}, {WINDOW:g} s after release.",
             "[constants]"]
    lines += [f"{k} = {v!r}" for k, v in result["constants"].items()]
    lines += ["", "[fit]", f"cost = {result['cost']!r}", f"nfev = {result['nfev']}"]
    for r in result["rows"]:
        lines += ["", "[[calibration]]", f"height = {r['height']!r}", f"load = {r['load']!r}"]
        for key in ("table_7_2", "physical", "leave_one_out"):
            lines.append(f"{key} = [{', '.join(repr(float(v)) for v in r[key])}]")
        lines.append("leave_one_out_constants = { " + ", ".join(
            f"{k} = {v!r}" for k, v in r["leave_one_out_constants"].items()) + " }")
    return "\n".join(lines) + "\n"


def main() -> None:
    global VERBOSE
    VERBOSE = True
    result = calibrate()
    path = Path(str(resources.files("mastsway").joinpath("data/joint_model.toml")))
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(_toml(result))
    tmp.replace(path)
    print(_toml(result))


if __name__ == "__main__":
    main()


def markdown_table(stored: dict) -> str:
    """The calibration report of docs/catalogue.md from the stored data file's tables."""
    lines = ["| h [m] | load [kg] | f 7.2 / phys / LOO [Hz] | zeta 7.2 / phys / LOO | peak 7.2 / phys / LOO [mm] |",
             "|---|---|---|---|---|"]
    for r in stored["calibration"]:
        t, p, o = r["table_7_2"], r["physical"], r["leave_one_out"]
        lines.append(f"| {r['height'] / 1000:g} | {r['load']:g} | {t[0]:.3f} / {p[0]:.3f} / {o[0]:.3f} | "
                     f"{t[1]:.4f} / {p[1]:.4f} / {o[1]:.4f} | {t[2]:.2f} / {p[2]:.2f} / {o[2]:.2f} |")
    return "\n".join(lines)
