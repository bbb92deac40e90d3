"""Parameter analysis (thesis chapter 6) and global sensitivity (section 8.3).

* :func:`one_at_a_time` -- sweeps of one parameter at a time around a base set
  (Table 6.1, values of Table 6.3 by default): the traces (drawn superposed like
  Appendix B by :func:`mastsway.identification.plots.plot_sweep`) and how the
  frequency, damping ratio and deflection before release change (section 8.2
  characteristics, :mod:`mastsway.measurements.characteristics`);
* :func:`sensitivity` -- Morris elementary effects or Sobol indices (SALib) of
  a chosen scalar output over log-uniform parameter ranges, and the parameters
  that the output cannot see (section 8.3 found c1 to have no effect);
* :func:`stable_ranges` -- stiffness ranges whose every mast stands (Table 6.3's reach
  down to masts too soft to hold themselves at 11 m).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.identification.batch import BatchEvaluator, Evaluation
from mastsway.model.loader import MastModel
from mastsway.trace import MODEL_MARKERS, SwayTrace

CHARACTERISTICS = ("frequency", "damping_ratio", "deflection")
#: a sensitivity analysis that had to leave out more than this fraction of its Morris
#: trajectories / Saltelli blocks draws no conclusion: the failed simulations sit in a
#: part of the space (often where the mast tips over) the survivors no longer sample
MAX_DROPPED_FRACTION = 0.25
OUTPUT_KINDS = ("rms", "deflection", "frequency", "damping", "criterion")


def table_6_3(model: MastModel) -> dict[str, list[float]]:
    """The one-at-a-time values of the model's ``[parameter_analysis]`` (Table 6.3)."""
    table = model.data.get("parameter_analysis") or {}
    for name in table:
        if name not in model.parameter_names:
            raise MastswayInputError(f"{model.source}: parameter_analysis.{name}: unknown parameter")
    return {n: [float(v) for v in table[n]] for n in model.parameter_names if n in table}


def characteristics(trace: SwayTrace, marker: str) -> dict[str, float]:
    """Frequency (Hz, damped), damping ratio (-) and deflection before release (mm)
    of one marker (damped-sinusoid fit, thesis section 8.2)."""
    from mastsway.measurements.characteristics import characterize_marker

    x = trace.deflection[marker]
    c = characterize_marker(trace.time, x, float(x[0]), marker)
    return {"frequency": float(c.frequency), "damping_ratio": float(c.damping_ratio),
            "deflection": float(x[0]), "oscillates": bool(c.oscillates)}


# -------------------------------------------------------------- OAT sweep --
@dataclass
class Sweep:
    """One parameter varied: its values (file units), the evaluations and the
    characteristics per value (marker -> {frequency, damping_ratio, deflection};
    None where the simulation failed)."""

    parameter: str
    values: list[float]
    evaluations: list[Evaluation]
    characteristics: list[dict[str, dict[str, float]] | None]


@dataclass
class SweepAnalysis:
    """All sweeps around ``base`` (8 parameters) with the base run itself."""

    base: dict[str, float]
    base_evaluation: Evaluation
    base_characteristics: dict[str, dict[str, float]]
    sweeps: list[Sweep]
    markers: list[str]

    def rows(self) -> list[dict]:
        """One row per (parameter, value, marker): the characteristics and their
        relative change (%) against the base run; failures carry the reason."""
        out = []
        for s in self.sweeps:
            for v, ev, ch in zip(s.values, s.evaluations, s.characteristics):
                for m in self.markers:
                    row = {"parameter": s.parameter, "value": v, "marker": m,
                           "ok": ev.ok, "message": ev.message,
                           "oscillates": ch[m]["oscillates"] if ch else None}
                    for key in CHARACTERISTICS:
                        val = ch[m][key] if ch else math.nan
                        ref = self.base_characteristics[m][key]
                        row[key] = val
                        row[f"change_{key}_pct"] = 100.0 * (val - ref) / abs(ref) if ref else math.nan
                    out.append(row)
        return out

    def summary(self) -> list[dict]:
        """Per (parameter, marker): the range of each characteristic over the sweep
        and the largest relative change (%) from the base run (f and zeta over the
        traces that oscillate); ``failed``: simulations that failed, with
        ``failures`` [(value, reason)]; ``no_oscillation``: values whose trace does not
        oscillate (overdamped), whose f and zeta are left out."""
        out = []
        for s in self.sweeps:
            for m in self.markers:
                row = {"parameter": s.parameter, "marker": m,
                       "failed": sum(not e.ok for e in s.evaluations),
                       "failures": [(v, e.message) for v, e in zip(s.values, s.evaluations) if not e.ok],
                       "no_oscillation": [v for v, c in zip(s.values, s.characteristics)
                                          if c and not c[m]["oscillates"]]}
                for key in CHARACTERISTICS:
                    vals = np.array([c[m][key] for c in s.characteristics if c], float)
                    vals = vals[np.isfinite(vals)]
                    ref = self.base_characteristics[m][key]
                    known = bool(vals.size) and math.isfinite(ref)
                    row[f"{key}_min"] = float(np.min(vals)) if vals.size else math.nan
                    row[f"{key}_max"] = float(np.max(vals)) if vals.size else math.nan
                    row[f"{key}_max_change_pct"] = (float(np.max(np.abs(vals - ref))) / abs(ref) * 100
                                                    if known and ref else math.nan)
                out.append(row)
        return out


def one_at_a_time(evaluator: BatchEvaluator, base: dict[str, float],
                  values: dict[str, list[float]], markers: list[str] | None = None) -> SweepAnalysis:
    """Vary each parameter of ``values`` alone around ``base`` (file units); every
    simulation of all sweeps in one batch."""
    if not values:
        raise MastswayInputError("sweep: no parameter to vary")
    for name in values:
        if name not in base:
            raise MastswayInputError(f"sweep: unknown parameter {name!r} "
                                     f"(known: {', '.join(base)})")
    candidates = [dict(base)] + [{**base, n: float(v)} for n, vs in values.items() for v in vs]
    evs = evaluator.evaluate(candidates, desc="sweep")
    if not evs[0].ok:
        raise MastswayInputError(f"sweep: the base parameter set fails: {evs[0].message}")
    markers = markers or [m for m in MODEL_MARKERS if m in evs[0].trace.deflection]
    base_ch = {m: characteristics(evs[0].trace, m) for m in markers}
    sweeps, i = [], 1
    for name, vs in values.items():
        chunk = evs[i:i + len(vs)]
        i += len(vs)
        chars = [{m: characteristics(e.trace, m) for m in markers} if e.ok else None for e in chunk]
        sweeps.append(Sweep(name, [float(v) for v in vs], chunk, chars))
    return SweepAnalysis(dict(base), evs[0], base_ch, sweeps, markers)


# ------------------------------------------------------------- sensitivity --
def parse_output(spec: str, has_measurement: bool = False) -> tuple[str, str]:
    """(kind, marker) of an output spec (see :func:`output_function`); checks it."""
    kind, _, marker = spec.partition(":")
    if kind not in OUTPUT_KINDS:
        raise MastswayInputError(f"--output {spec!r}: expected one of "
                                 f"{', '.join(k + (':MARKER' if k != 'criterion' else '') for k in OUTPUT_KINDS)}")
    if kind == "criterion":
        if not has_measurement:
            raise MastswayInputError("--output criterion needs --measurement")
    elif marker not in MODEL_MARKERS:
        raise MastswayInputError(f"--output {spec!r}: {marker!r} is not a model marker "
                                 f"({', '.join(MODEL_MARKERS)})")
    return kind, marker


def output_function(spec: str, reference: SwayTrace | None = None,
                    objective=None) -> Callable[[SwayTrace], float]:
    """The scalar output of a trace named by ``spec``:

    ``rms:MARKER`` -- RMS difference (mm) from ``reference`` (the base run);
    ``deflection:MARKER`` -- deflection before release (mm);
    ``frequency:MARKER`` (Hz), ``damping:MARKER`` (damping ratio);
    ``criterion`` -- J of eq. 7.1 against a measurement (``objective``).
    """
    kind, marker = parse_output(spec, objective is not None)
    if kind == "criterion":
        return lambda tr: objective.value(tr).J
    if kind == "rms":
        if reference is None:
            raise MastswayInputError.of("output", f"{spec}", 'needs a reference trace')
        ref = reference.deflection[marker]

        def rms(tr: SwayTrace) -> float:
            n = min(len(ref), len(tr.time))
            return float(np.sqrt(np.mean((tr.deflection[marker][:n] - ref[:n]) ** 2)))
        return rms
    key = {"deflection": "deflection", "frequency": "frequency", "damping": "damping_ratio"}[kind]
    if key == "deflection":
        return lambda tr: float(tr.deflection[marker][0])
    return lambda tr: characteristics(tr, marker)[key]


@dataclass
class SensitivityResult:
    """Global sensitivity of one output.

    method: "morris" (indices: mu_star, mu_star_conf, sigma, mu; mu_star
    normalised by the largest as ``relative``) or "sobol" (S1, S1_conf, ST,
    ST_conf); names, bounds (file units, sampled log-uniformly); no_effect: the
    parameters whose index is below ``threshold`` (Morris: relative mu_star;
    Sobol: ST); evaluations; X (n, k) log10 samples and Y (n,) outputs that were
    analysed; failed: samples whose simulation (or output) failed; dropped: the
    Morris trajectories / Saltelli blocks left out because of them, of ``groups``.
    ``conclusive`` is False when more than :data:`MAX_DROPPED_FRACTION` of the groups
    were dropped: then ``no_effect`` is empty (no parameter is declared without
    effect on evidence the surviving runs cannot give) and ``note`` says why.
    """

    method: str
    output: str
    names: list[str]
    bounds: dict[str, tuple[float, float]]
    indices: dict[str, dict[str, float]]
    no_effect: list[str]
    threshold: float
    evaluations: int
    X: np.ndarray = field(repr=False)
    Y: np.ndarray = field(repr=False)
    failed: int = 0
    dropped: int = 0
    failures: list[tuple[dict, str]] = field(default_factory=list)
    groups: int = 0
    conclusive: bool = True

    @property
    def group_name(self) -> str:
        return "trajectories" if self.method == "morris" else "sample blocks"

    @property
    def note(self) -> str:
        """What failed and what that means for the conclusion ('' when nothing failed)."""
        if not self.failed:
            return ""
        text = (f"{self.failed} of {self.evaluations} simulations failed (first: {self.failures[0][1]}); "
                f"{self.dropped} of {self.groups} {self.group_name} dropped")
        if not self.conclusive:
            text += (f": no conclusion on which parameters have no effect (more than "
                     f"{MAX_DROPPED_FRACTION:.0%} of the {self.group_name} lost; narrow the --range)")
        return text

    def to_dict(self) -> dict:
        return {"method": self.method, "output": self.output, "names": self.names,
                "bounds": {n: list(b) for n, b in self.bounds.items()},
                "indices": self.indices, "no_effect": self.no_effect,
                "conclusive": self.conclusive, "note": self.note,
                "threshold": self.threshold, "evaluations": self.evaluations,
                "failed": self.failed, "dropped_groups": self.dropped, "groups": self.groups,
                "failures": [{"parameters": p, "reason": m} for p, m in self.failures]}


STABILITY_STEPS = 7       #: bisection steps of :func:`stable_ranges` (1/128 of each log-range)
STABILITY_MARGIN = 0.05   #: share of each log-range added above the lowest stable corner


def stable_ranges(system, base, bounds: dict[str, tuple[float, float]], adjustable) -> tuple[dict, str]:
    """``bounds`` with the lower bounds of the stiffness parameters in ``adjustable`` raised,
    all by the same share of their log-range, until the softest corner of the box (every
    kappa at its lower bound) has a stable equilibrium before and under the pull, plus
    :data:`STABILITY_MARGIN`; and a one-line note of what was raised ('' if nothing).

    Softer joints only lower the tangent stiffness, so a box whose softest corner stands
    stands everywhere (the analysis still counts and reports any sample that fails).
    ``system``: the configuration; ``base``: :class:`Parameters` for the rest (file units).
    Bounds stay as given when the softest corner stands, or when even the upper bounds of
    ``adjustable`` leave it unstable (then the samples fail and are reported)."""
    from mastsway.errors import NoEquilibriumError
    from mastsway.model.parameters import Parameters
    from mastsway.simulation.checkpoint import SwayCheckpoint

    soft = [n for n in adjustable if n.startswith("kappa") and n in bounds]
    if not soft or not all(0 < lo < hi for lo, hi in bounds.values()):   # (sensitivity refuses those)
        return dict(bounds), ""
    test = SwayCheckpoint(system)
    fixed = {n: lo for n, (lo, _) in bounds.items() if n.startswith("kappa") and n not in soft}

    def corner(f: float) -> dict[str, float]:
        return {**fixed, **{n: bounds[n][0] ** (1 - f) * bounds[n][1] ** f for n in soft}}

    def stands(f: float) -> bool:
        try:
            test.equilibria(Parameters.from_dict(corner(f), base))
            return True
        except NoEquilibriumError:
            return False

    if stands(0.0) or not stands(1.0):
        return dict(bounds), ""
    lo, hi = 0.0, 1.0
    for _ in range(STABILITY_STEPS):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if stands(mid) else (mid, hi)
    f = min(1.0, hi + STABILITY_MARGIN)
    raised = {n: (float(f"{v:.3g}"), bounds[n][1]) for n, v in corner(f).items() if n in soft}
    note = (f"at {system.height:g} mm, {system.load:g} kg the mast is unstable with every kappa at the "
            f"lower bound ({', '.join(f'{n} {bounds[n][0]:.3g}' for n in soft)}): lower bounds raised to "
            f"{', '.join(f'{n} {raised[n][0]:.3g}' for n in soft)} (the softest stable corner "
            f"+{STABILITY_MARGIN:.0%} of each log-range; --range sets them)")
    return {**bounds, **raised}, note


def sample_count(method: str, k: int, samples: int) -> int:
    """Simulations needed: Morris r (k + 1), Sobol (Saltelli, first and total order) N (k + 2)."""
    return samples * (k + 1) if method == "morris" else samples * (k + 2)


def sensitivity(evaluator: BatchEvaluator, base: dict[str, float],
                bounds: dict[str, tuple[float, float]], output: Callable[[SwayTrace], float],
                output_name: str = "output", method: str = "morris", samples: int = 10,
                seed: int = 1, threshold: float = 0.01, num_levels: int = 4) -> SensitivityResult:
    """Morris (``samples`` = trajectories r) or Sobol (``samples`` = N, a power of
    2) indices of ``output`` over log10-uniform ``bounds`` (file units) around
    ``base``; parameters below ``threshold`` are reported as having no effect."""
    from SALib.analyze import morris as morris_analyze, sobol as sobol_analyze
    from SALib.sample import morris as morris_sample, sobol as sobol_sample

    if method not in ("morris", "sobol"):
        raise MastswayInputError.of("method", f"{method!r}", 'expected morris or sobol')
    names = list(bounds)
    if len(names) < 2:
        raise MastswayInputError("sensitivity: give at least two parameters to compare")
    for n in names:
        lo, hi = bounds[n]
        if n not in base:
            raise MastswayInputError.of("range", f"{n}", f"unknown parameter (known: {', '.join(base)})")
        if not 0 < lo < hi:
            raise MastswayInputError(f"--range {n}={lo:g}..{hi:g}: need 0 < low < high")
    problem = {"num_vars": len(names), "names": names,
               "bounds": [[math.log10(bounds[n][0]), math.log10(bounds[n][1])] for n in names]}
    if method == "morris":
        X = morris_sample.sample(problem, samples, num_levels=num_levels, seed=seed)
    else:
        X = sobol_sample.sample(problem, samples, calc_second_order=False, seed=seed)
    evs = evaluator.evaluate([{**base, **{n: float(10 ** x[i]) for i, n in enumerate(names)}}
                              for x in X], desc=f"{method}")
    Y = np.array([output(e.trace) if e.ok else math.nan for e in evs], float)
    size = len(names) + (1 if method == "morris" else 2)
    groups = len(evs) // size
    X, Y, failures, dropped = _drop_failed_groups(X, Y, evs, size)
    if len(Y) == 0:
        e = failures[0]
        raise MastswayInputError(
            f"sensitivity: every {'trajectory' if method == 'morris' else 'sample block'} has a "
            f"failed simulation ({len(failures)} of {len(evs)} samples, first: "
            f"{e.message or 'no ' + output_name} at "
            f"{', '.join(f'{n}={e.parameters[n]:.3g}' for n in names)}); narrow the --range")
    if method == "morris":
        si = morris_analyze.analyze(problem, X, Y, num_levels=num_levels, seed=seed)
        top = max(float(np.max(si["mu_star"])), 1e-300)
        indices = {n: {"mu_star": float(si["mu_star"][i]), "mu_star_conf": float(si["mu_star_conf"][i]),
                       "sigma": float(si["sigma"][i]), "mu": float(si["mu"][i]),
                       "relative": float(si["mu_star"][i]) / top} for i, n in enumerate(names)}
        no_effect = [n for n in names if indices[n]["relative"] < threshold]
    else:
        si = sobol_analyze.analyze(problem, Y, calc_second_order=False, seed=seed)
        indices = {n: {"S1": float(si["S1"][i]), "S1_conf": float(si["S1_conf"][i]),
                       "ST": float(si["ST"][i]), "ST_conf": float(si["ST_conf"][i])}
                   for i, n in enumerate(names)}
        no_effect = [n for n in names if indices[n]["ST"] < threshold]
    conclusive = dropped <= MAX_DROPPED_FRACTION * groups
    return SensitivityResult(method, output_name, names, dict(bounds), indices,
                             no_effect if conclusive else [], threshold, len(evs), X, Y, len(failures),
                             dropped, [(e.parameters, e.message or f"no {output_name}") for e in failures[:20]],
                             groups, conclusive)


def _drop_failed_groups(X: np.ndarray, Y: np.ndarray, evs: list[Evaluation], size: int):
    """Leave out every Morris trajectory (k + 1 rows) or Saltelli block (k + 2 rows)
    that holds a failed sample, so that the rest can still be analysed.
    Returns (X, Y, failed evaluations, groups dropped)."""
    bad = ~np.isfinite(Y)
    failures = [e for e, b in zip(evs, bad) if b]
    groups = bad.reshape(-1, size).any(axis=1)
    keep = np.repeat(~groups, size)
    return X[keep], Y[keep], failures, int(groups.sum())
