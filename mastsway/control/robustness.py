"""``mastsway control check``: the controller over the schedule's configurations and the
parameters identification leaves uncertain.

For each configuration (the schedule's heights x its loads and any extra loads)
and each parameter set -- the nominal one (the map's prediction, or the
parameters the point was designed with), every kappa_j and c_j alone at
(1 +- vary) of it, all kappa and c together at (1 +- vary), and the stiff-soft
crossings (kappa up, c down; kappa down, c up) -- the mast is linearised
there and the controller point nearest the configuration closes the sampled
loop (:func:`mastsway.control.design.loop_matrices`, no limits):

* stability: the spectral radius of the closed loop (< 1), and where not;
* the inner guide's settling into +-band after the scenario's command (its base
  x acceleration sampled), closed loop, against the open loop of the same
  plant (its own settling over ``horizon`` s): the ratio open / closed.

The worst case is an unstable one, else one whose closed loop never settles, else the least
ratio (a case whose open loop never settles within the horizon counts as the best).
The ends are the identification's 95 % intervals where a fit's result.json gives them
(:func:`fit_intervals`), else (1 +- vary) (default 0.3: +-30 %).  :func:`check_nonlinear` runs
chosen cases (e.g. the worst, :func:`worst_cases`) again in the nonlinear mast with the limits.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mastsway.control.controller_file import ControllerFile
from mastsway.control.design import loop_matrices
from mastsway.control.plant import plant
from mastsway.model.parameters import Parameters
from mastsway.model.system import build_system


@dataclass
class CheckCase:
    """One configuration and parameter set: height mm, load kg, label, spectral radius, settling
    open / closed (s after the command, None if never within the horizon), ratio."""

    height: float
    load: float
    label: str
    spectral_radius: float
    settling_open: float | None
    settling_closed: float | None

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    @property
    def ratio(self) -> float | None:
        if self.settling_open is None or self.settling_closed is None or not self.stable \
                or self.settling_open == 0.0:            # open loop never leaves the band: nothing to gain
            return None
        return self.settling_open / max(self.settling_closed, 1.0 / 100.0)

    def as_dict(self) -> dict:
        return {"height": self.height, "load": self.load, "parameters": self.label, "stable": self.stable,
                "spectral_radius": self.spectral_radius, "settling_open": self.settling_open,
                "settling_closed": self.settling_closed, "ratio": self.ratio}


def parameter_sets(nominal: Parameters, vary: float, intervals: dict | None = None) -> list[tuple[str, Parameters]]:
    """(label, Parameters): nominal, each kappa_j / c_j at the ends of its interval -- the
    identification's 95 % interval as factors of the fitted value, ``intervals[name] = (low / fit,
    high / fit)``, where given, else (1 -+ vary) -- all at their upper / lower ends together, and
    the crossings (kappa up with c down, and the reverse)."""
    base = nominal.as_dict()
    intervals = intervals or {}
    kappas = [k for k in base if k.startswith("kappa")]
    cs = [k for k in base if k.startswith("c")]

    def end(name: str, sign: int) -> float:
        if name in intervals:
            return base[name] * float(intervals[name][1] if sign > 0 else intervals[name][0])
        return base[name] * (1 + sign * vary)

    def tag(name: str, sign: int) -> str:
        return (f"{name} {'high' if sign > 0 else 'low'} (95 %)" if name in intervals
                else f"{name} {'+' if sign > 0 else '-'}{vary:.0%}")

    sets = [("nominal", {})]
    for name in base:
        for sign in (1, -1):
            sets.append((tag(name, sign), {name: end(name, sign)}))
    for ks, cs_, label in ((1, 1, "all +"), (-1, -1, "all -"), (1, -1, "kappa +, c -"), (-1, 1, "kappa -, c +")):
        change = {k: end(k, ks) for k in kappas}
        change.update({k: end(k, cs_) for k in cs})
        sets.append((label + (" (95 % ends)" if intervals else f"{vary:.0%}"), change))
    return [(label, Parameters.from_dict(change, nominal)) for label, change in sets]


def fit_intervals(path, names) -> dict[str, tuple[float, float]]:
    """The 95 % intervals of a fit's ``result.json`` (``mastsway fit``: ``parameters``,
    ``confidence_intervals`` name -> [low, high], file units) as factors of the fitted values,
    for the model parameters ``names`` the fit determined (an undetermined one is left out: +-vary)."""
    import json
    import math

    from mastsway.errors import MastswayInputError
    from mastsway.files.inputs import read_text

    src = str(path)
    try:
        data = json.loads(read_text(path, what="fit result"))
    except json.JSONDecodeError as exc:
        raise MastswayInputError(f"{src}: not a fit result.json (line {exc.lineno}: {exc.msg})") from None
    if not isinstance(data, dict) or not isinstance(data.get("confidence_intervals"), dict):
        raise MastswayInputError(f"{src}: confidence_intervals: missing (not a mastsway fit result.json)")
    intervals = {}
    for name, v in data["confidence_intervals"].items():
        ok = isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                         and math.isfinite(x) for x in v) and v[0] <= v[1]
        if not ok:
            raise MastswayInputError(f"{src}: confidence_intervals.{name} = {v!r}: expected [low, high] numbers")
        intervals[name] = (float(v[0]), float(v[1]))
    pars = data.get("parameters", {})
    if not isinstance(pars, dict):
        raise MastswayInputError(f"{src}: parameters = {pars!r}: expected a table of numbers")
    undetermined = set(data.get("undetermined", []) or [])
    factors = {}
    for name, (lo, hi) in intervals.items():
        value = pars.get(name)
        if name not in names or name in undetermined:
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise MastswayInputError(f"{src}: parameters.{name} = {value!r}: expected a number > 0")
        factors[name] = (lo / value, hi / value)
    if not factors:
        raise MastswayInputError(f"{src}: confidence_intervals: no determined interval of a kappa or c "
                                 f"(names {', '.join(sorted(intervals)) or 'none'})")
    return factors


def _settling(x: np.ndarray, t: np.ndarray, t_end: float, band: float) -> float | None:
    after = t >= t_end - 1e-9
    xa, ta = x[after], t[after]
    out = np.flatnonzero(np.abs(xa) > band)
    if not out.size:
        return 0.0
    if out[-1] == xa.size - 1:
        return None
    return float(ta[out[-1] + 1] - t_end)


def check_case(system, parameters: Parameters, ctrl: ControllerFile, a_cmd: np.ndarray, t: np.ndarray,
               t_end: float, band: float, label: str) -> CheckCase:
    """One case of the check (module doc); a_cmd (N,) mm/s^2 at times t (N,) s, command ends at t_end."""
    point = ctrl.at(system.height, system.load)
    p = plant(system, parameters, ctrl.sensor)
    Acl, Bcl, n_p = loop_matrices(p, point.A, point.B, point.C, ctrl.sample_rate, ctrl.delay_samples)
    radius = float(np.abs(np.linalg.eigvals(Acl)).max())
    ig = np.zeros(Acl.shape[0])
    n = p.A.shape[0]
    ig[:n] = p.performance[p.markers.index("inner_guide")] if "inner_guide" in p.markers else p.performance[-1]
    closed = _response(Acl, Bcl, ig, a_cmd) if radius < 1.0 else None
    A_open = Acl.copy()
    A_open[:n_p, n_p:] = 0.0                       # the loop broken: the plant alone
    opened = _response(A_open, Bcl, ig, a_cmd)
    return CheckCase(float(system.height), float(system.load), label, radius,
                     _settling(opened, t, t_end, band), _settling(closed, t, t_end, band) if closed is not None
                     else None)


def _response(A: np.ndarray, B: np.ndarray, row: np.ndarray, a_cmd: np.ndarray) -> np.ndarray:
    z = np.zeros(A.shape[0])
    out = np.empty(a_cmd.size)
    b = B[:, 0]
    for k, a in enumerate(a_cmd):
        out[k] = row @ z
        z = A @ z + b * a
    return out


def check(model, ctrl: ControllerFile, scenario, nominal_at, loads=(), vary: float = 0.3, band: float = 10.0,
          horizon: float = 120.0, intervals: dict | None = None) -> list[CheckCase]:
    """Every case over the schedule's heights x (its loads and ``loads``) and the parameter sets
    (:func:`parameter_sets`, ``intervals`` from :func:`fit_intervals`); ``nominal_at(height, load)``
    gives the nominal Parameters there."""
    heights = ctrl.heights
    all_loads = sorted(set(ctrl.loads) | {float(m) for m in loads})
    cases = []
    for h in heights:
        for m in all_loads:
            system = build_system(model, h, m)
            motions = scenario.motions(system)
            span = motions.active
            if span is None or motions.base_x is None:
                from mastsway.errors import MastswayInputError

                raise MastswayInputError(f"{scenario.source}: control check needs a scenario that moves the "
                                         f"reach carriage (base x), e.g. reach-out or brake")
            t = span[0] - 0.5 + np.arange(int(round((horizon + span[1] - span[0] + 0.5) * ctrl.sample_rate))) \
                / ctrl.sample_rate
            a_cmd = motions.base_x.evaluate(t)[2]
            for label, par in parameter_sets(nominal_at(h, m), vary, intervals):
                cases.append(check_case(system, par, ctrl, a_cmd, t, span[1], band, label))
    return cases


def worst(cases: list[CheckCase]) -> CheckCase:
    """An unstable case if there is one (the largest spectral radius), else the least ratio."""
    unstable = [c for c in cases if not c.stable]
    if unstable:
        return max(unstable, key=lambda c: c.spectral_radius)
    def key(c: CheckCase) -> float:
        if c.ratio is not None:
            return c.ratio
        if c.settling_closed is None:
            return -1.0                          # the closed loop never settles: worst
        return np.inf                            # the open loop never settles (or never leaves the band)

    return min(cases, key=key)


@dataclass
class NonlinearCase:
    """A linear case run in the nonlinear mast (:func:`mastsway.control.closed_loop.compare`): the
    inner guide's settling open / closed (s after the motion, None if never), the correction's
    summary (mm, mm/s^2, mm/s^3) and its limits."""

    case: CheckCase
    settling_open: float | None
    settling_closed: float | None
    actuator: dict

    @property
    def ratio(self) -> float | None:
        if self.settling_open is None or self.settling_closed is None or self.settling_open == 0.0:
            return None
        return self.settling_open / max(self.settling_closed, 1.0 / 100.0)

    def as_dict(self) -> dict:
        return {**self.case.as_dict(), "nonlinear": {"settling_open": self.settling_open,
                                                      "settling_closed": self.settling_closed,
                                                      "ratio": self.ratio, "actuator": self.actuator}}


def worst_cases(cases: list[CheckCase], n: int) -> list[CheckCase]:
    """The ``n`` worst cases in the order of :func:`worst` (unstable, never settling, least ratio)."""
    rest, out = list(cases), []
    while rest and len(out) < n:
        w = worst(rest)
        out.append(w)
        rest.remove(w)
    return out


def check_nonlinear(model, ctrl: ControllerFile, scenario, cases: list[CheckCase], nominal_at, vary: float,
                    band: float = 10.0, intervals: dict | None = None, seed: int | None = 0) -> list[NonlinearCase]:
    """``cases`` (linear) run again in the nonlinear mast with the limits, the sensor's noise (``seed``)
    and the nearest schedule point, beside the same scenario open loop."""
    from mastsway.control.closed_loop import compare

    out = []
    for c in cases:
        system = build_system(model, c.height, c.load)
        par = dict(parameter_sets(nominal_at(c.height, c.load), vary, intervals))[c.label]
        runs = compare(scenario, system, par, ctrl, seed=seed, band=band)
        o, cl = runs["open_loop"].summary(), runs["closed_loop"].summary()
        marker = "inner_guide" if "inner_guide" in o["markers"] else next(iter(o["markers"]))
        out.append(NonlinearCase(c, o["markers"][marker]["settling_time"], cl["markers"][marker]["settling_time"],
                                 cl["actuator"]))
    return out
