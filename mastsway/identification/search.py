"""Parametric optimisation (thesis chapter 7): grid, local refinement, global search.

* :func:`grid_search` -- every candidate of a space, J of eq. 7.1 for each, the
  arg-min (the thesis' method, section 7.1); screened: a candidate whose J over its
  first second already exceeds the lowest J found is not simulated further, which
  leaves the arg-min and its J exact (:func:`evaluate_grid`);
* :func:`refine` -- bounded least squares (:func:`scipy.optimize.least_squares`,
  trust-region reflective) in log-parameters from a start point (the best grid
  point), with the Jacobian by central finite differences computed as one
  parallel batch (forward differences of a 1 % step bias the gradient enough to
  stop the iteration short of the minimum in the flat valleys of weakly
  determined parameters);
* :func:`global_search` -- CMA-ES (:mod:`cma`) over the log-parameter box of a
  space, for spaces without a grid, followed by :func:`refine`;
* :func:`identify` -- covariance, 95 % confidence intervals and correlations of
  the fitted log-parameters from the Jacobian at the solution, and the
  parameters the data cannot determine (interval wider than a factor
  ``ci_factor`` either way; their interval then spans at least the search box).

All parameters in file units (kappa N mm/rad, c N mm s/rad); J in mm^2.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np
from scipy import optimize, stats

from mastsway.files.jsonsafe import json_safe
from mastsway.errors import MastswayInputError
from mastsway.identification.batch import BatchEvaluator, Evaluation, SimConfig
from mastsway.identification.criterion import CriterionValue, Objective
from mastsway.identification.spaces import ResolvedSpace
from mastsway.trace import SwayTrace

METHODS = ("grid", "refine", "grid+refine", "global")
FAILED_RESIDUAL = 1.0e3   #: mm, residual of a candidate whose simulation failed (refine)
SHIFT_STEP = 1.0e-4       #: s, finite-difference step of the time shift
JAC_STEP = 1.0e-2         #: finite-difference step in log-parameters (1 %): well above the
                          #: integrator's noise, small enough for central differences


# ------------------------------------------------------------------ grid --
SCREEN = 1.0              #: s, the screening window of a grid search (0: every candidate in full)
SCREEN_MARGIN = 0.1       #: s simulated past the screening window (the integrators' last, shortened
                          #: step and the end of an interpolating spline stay out of the bound)
SCREEN_FIRST = 4          #: candidates simulated in full in a screened grid's first round (no bound yet)
SCREEN_BLOCK = 32         #: and in each later round (fixed sizes: the result does not depend on the workers)
SCREEN_SLACK = 1.0e-6     #: relative: a bound must exceed the lowest J by this much to stop a candidate
COUNTERS = ("evaluations", "computed", "cached", "failed")   #: a BatchEvaluator's counters


def is_screened(objective: Objective, screen: float) -> bool:
    """Whether a grid with screening window ``screen`` (s) against ``objective`` is screened
    (:func:`evaluate_grid`): a window > 0 and shorter than the criterion's, and no time shift."""
    return screen > 0 and objective.screens and screen < objective.criterion.window


def screen_duration(screen: float) -> float:
    """Seconds after release a grid's screening simulates for a screening window of ``screen`` s:
    the window and :data:`SCREEN_MARGIN`, rounded up to whole output samples (so that its steps
    are the full simulation's)."""
    from mastsway.identification.criterion import SIM_RATE

    return math.ceil((screen + SCREEN_MARGIN) * SIM_RATE) / SIM_RATE


@dataclass
class GridResult:
    """Every candidate of a grid search.

    names: the free parameters; values (n, k): their values per candidate
    (file units); J (n,): eq. 7.1 in mm^2 (inf where the simulation failed), for a
    candidate stopped by the screening a lower bound of it (``screened``); shift (n,):
    fitted time shifts (s); best_index: arg-min of J (the first on a tie); best: the 8
    parameters there; failures: (parameters, reason); screen: the screening window (s; 0:
    none); screened (n,): True where J is the bound from the first ``screen`` s only;
    screening: the screening evaluator's counters (``evaluations``, ``computed``,
    ``cached``, ``failed``; see :class:`~mastsway.identification.batch.BatchEvaluator`).
    """

    names: list[str]
    values: np.ndarray
    J: np.ndarray
    shift: np.ndarray
    best_index: int
    best: dict[str, float]
    best_value: CriterionValue
    failures: list[tuple[dict, str]]
    screen: float = 0.0
    screened: np.ndarray | None = None
    screening: dict[str, int] = field(default_factory=lambda: dict.fromkeys(COUNTERS, 0))

    @property
    def n(self) -> int:
        return len(self.J)

    @property
    def simulated(self) -> int:
        """Candidates whose J is exact (simulated in full, or failed)."""
        return self.n - int(self.screened.sum()) if self.screened is not None else self.n


def grid_search(evaluator: BatchEvaluator, space: ResolvedSpace, objective: Objective,
                chunk: int = 512, progress: bool = False, screen: float = SCREEN) -> GridResult:
    """J for every candidate of ``space`` (eq. 7.1); the arg-min over the union
    (screened, see :func:`evaluate_grid`)."""
    n = space.count()
    return evaluate_grid(evaluator, space.free, space.candidates(), objective, n, chunk,
                         progress, space.source, screen)


def evaluate_grid(evaluator: BatchEvaluator, names: list[str], candidates: Iterable[dict],
                  objective: Objective, total: int | None = None, chunk: int = 512,
                  progress: bool = False, source: str = "grid", screen: float = SCREEN) -> GridResult:
    """J of eq. 7.1 for each candidate (8-parameter dicts), streamed through the
    evaluator (store look-ups by blocks of ``chunk``, each result stored as it
    completes, J computed while the workers go on); ``names``: the free parameters
    recorded per candidate; ``total``: the count, for the progress bar.

    Screening (``screen`` s > 0, shorter than the window, a criterion without a time
    shift): every candidate is first simulated for its first ``screen`` s only (plus
    :data:`SCREEN_MARGIN`), which bounds its J from below (:meth:`Objective.lower_bound`).
    Then candidates are simulated in full in the order of their bounds, in rounds of
    :data:`SCREEN_FIRST`, then :data:`SCREEN_BLOCK`, until the next bound exceeds the
    lowest J found: no candidate left can have a lower J.  The arg-min and its J are those
    of the exhaustive grid, and so is every J not marked ``screened``; the others carry
    their bound (and a simulation that would fail after their first second is not seen:
    it could not be the best, its bound exceeding the best J).  The screening's sway is
    the full simulation's own first samples, bit for bit (the integrators take the same
    steps up to its margin).  On the Table 7.1 grid at 11 m / 1000 kg with 0.1 mm of
    noise, 4-1027 of the 6820 candidates are simulated in full (the more, the further
    the measured sway is from every grid point) and the grid takes a third to a half of
    the exhaustive one's time (``benchmarks/bench_grid.py``)."""
    if not is_screened(objective, screen):
        return _every_candidate(evaluator, names, candidates, objective, total, chunk, progress, source)
    cands = list(candidates)
    short = evaluator.for_duration(screen_duration(screen))
    bounds, failures = _screening_bounds(short, cands, objective, screen, chunk, progress)
    J, shifts, exact, best = _in_full_by_bound(evaluator, cands, objective, bounds, failures)
    if best is None:
        raise _all_failed(source, len(cands), failures)
    values = np.array([[c[k] for k in names] for c in cands], float).reshape(len(cands), len(names))
    return GridResult(names, values, J, shifts, best[1], dict(best[2]), best[3], failures,
                      float(screen), ~exact, {k: getattr(short, k) for k in COUNTERS})


def _all_failed(source: str, n: int, failures: list[tuple[dict, str]]) -> MastswayInputError:
    """The error of a grid whose ``n`` candidates all failed, with the first reason."""
    return MastswayInputError(f"{source}: every one of the {n} candidates failed "
                              f"(first: {failures[0][1] if failures else '?'})")


def _screening_bounds(short: BatchEvaluator, cands: list[dict], objective: Objective, screen: float,
                      chunk: int, progress: bool) -> tuple[np.ndarray, list[tuple[dict, str]]]:
    """The screening pass of :func:`evaluate_grid`: each candidate's lower bound of J (mm^2; inf
    where its simulation failed) from ``short`` (an evaluator of the screening's duration), and
    the failures."""
    from tqdm import tqdm

    bounds = np.full(len(cands), math.inf)
    failures: list[tuple[dict, str]] = []
    bar = tqdm(total=len(cands), desc=f"grid: first {screen:g} s", unit="cand", file=sys.stderr,
               smoothing=0.05, disable=not progress or len(cands) < 2, dynamic_ncols=True)
    try:
        for i, ev in enumerate(short.stream(cands, bar=bar, block=chunk)):
            if ev.ok:
                bounds[i] = objective.lower_bound(ev.trace, screen)
            else:
                failures.append((ev.parameters, ev.message))
    finally:
        bar.close()
    return bounds, failures


def _in_full_by_bound(evaluator: BatchEvaluator, cands: list[dict], objective: Objective, bounds: np.ndarray,
                      failures: list[tuple[dict, str]]):
    """The second pass of :func:`evaluate_grid`: candidates simulated in full in the order of their
    ``bounds``, round by round, while a bound is below the lowest J found.  Returns (J (n,):
    the exact J or the bound, shifts (n,) s, exact (n,) bool, best: (J, index, parameters,
    CriterionValue) or None); appends to ``failures``."""
    J, shifts, exact = bounds.copy(), np.zeros(len(cands)), ~np.isfinite(bounds)
    best: tuple[float, int, dict, CriterionValue] | None = None
    order = [int(i) for i in np.argsort(bounds, kind="stable") if np.isfinite(bounds[i])]
    pos = 0
    while pos < len(order):
        lowest = best[0] * (1.0 + SCREEN_SLACK) if best is not None else math.inf
        block = [i for i in order[pos:pos + (SCREEN_BLOCK if pos else SCREEN_FIRST)] if bounds[i] <= lowest]
        if not block:
            break
        pos += len(block)
        for i, ev in zip(block, evaluator.evaluate([cands[i] for i in block], desc="grid: in full")):
            exact[i] = True
            if not ev.ok:
                failures.append((ev.parameters, ev.message))
                J[i] = math.inf
                continue
            cv = objective.value(ev.trace)
            J[i], shifts[i] = cv.J, cv.shift
            if best is None or (cv.J, i) < (best[0], best[1]):
                best = (cv.J, i, ev.parameters, cv)
    return J, shifts, exact, best


def _every_candidate(evaluator: BatchEvaluator, names: list[str], candidates: Iterable[dict],
                     objective: Objective, total: int | None, chunk: int, progress: bool,
                     source: str) -> GridResult:
    """The exhaustive grid of :func:`evaluate_grid`: every candidate simulated in full."""
    from tqdm import tqdm

    values, Js, shifts, failures = [], [], [], []
    best: tuple[float, int, dict, CriterionValue] | None = None
    bar = tqdm(total=total, desc="grid", unit="cand", file=sys.stderr, smoothing=0.05,
               disable=not progress or (total or 0) < 2, dynamic_ncols=True)
    try:
        for ev in evaluator.stream(candidates, bar=bar, block=chunk):
            values.append([ev.parameters[k] for k in names])
            if not ev.ok:
                failures.append((ev.parameters, ev.message))
                Js.append(math.inf)
                shifts.append(0.0)
                continue
            cv = objective.value(ev.trace)
            Js.append(cv.J)
            shifts.append(cv.shift)
            if best is None or cv.J < best[0]:
                best = (cv.J, len(Js) - 1, ev.parameters, cv)
    finally:
        bar.close()
    if best is None:
        raise _all_failed(source, len(Js), failures)
    return GridResult(names, np.array(values, float).reshape(len(Js), len(names)),
                      np.array(Js), np.array(shifts), best[1], dict(best[2]), best[3], failures)


# ------------------------------------------------------- identifiability --
@dataclass
class Identifiability:
    """Local statistics of a fit from the Jacobian of the weighted residuals.

    names: fitted quantities (free parameters, then "shift" if fitted); std_log:
    standard errors of the log-parameters (the shift: of the shift, s);
    intervals: confidence intervals (file units; s for the shift), level ``confidence``;
    correlation (k, k); singular_values of the Jacobian (scaled to the largest);
    undetermined: parameters whose interval is wider than ``ci_factor`` either way;
    jacobian (n, k): the Jacobian of the weighted residuals (mm) in the names (log-parameters,
    the shift in s) the statistics were taken from.
    """

    names: list[str]
    std_log: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    correlation: np.ndarray
    singular_values: np.ndarray
    undetermined: list[str]
    dof: int
    sigma: float
    confidence: float = 0.95
    jacobian: np.ndarray | None = field(default=None, repr=False)


def identify(jac: np.ndarray, residuals: np.ndarray, names: list[str], x: np.ndarray,
             ci_factor: float = 2.0, shift: bool = False, confidence: float = 0.95,
             box: tuple[np.ndarray, np.ndarray] | None = None, nuisance: int = 0
             ) -> Identifiability:
    """Covariance s^2 (J^T J)^-1 (via the SVD; directions of zero singular value get
    an effectively infinite variance), s^2 = sum r^2 / (N - k - q), q = ``nuisance``:
    parameters already profiled out of the residuals (the reference offsets of
    the criterion; ``jac`` is then the projected Jacobian, so (J^T J)^-1 is their
    marginal covariance with the offsets estimated jointly); ``confidence``
    intervals with Student's t; ``x``: log-parameters (then the shift, s) at the
    solution.  A parameter whose interval is wider than ``ci_factor`` either way
    is undetermined: the linearisation no longer describes it, and its interval
    is widened to cover at least the search ``box`` (lower, upper log-parameters),
    none of which the data can exclude."""
    n, k = jac.shape
    dof = max(n - k - nuisance, 1)
    s2 = float(residuals @ residuals) / dof
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    floor = max(sv[0], 1e-300) * 1e-12 if sv.size else 1.0
    inv = (vt.T / np.maximum(sv, floor) ** 2) @ vt
    cov = s2 * inv
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    t = float(stats.t.ppf(0.5 + confidence / 2, dof))
    intervals, undetermined = {}, []
    for i, name in enumerate(names):
        half = t * std[i]
        if shift and i == k - 1:
            intervals[name] = (float(x[i] - half), float(x[i] + half))
            continue
        lo, hi = x[i] - half, x[i] + half
        if half > math.log(ci_factor):
            undetermined.append(name)
            if box is not None:
                lo, hi = min(lo, box[0][i]), max(hi, box[1][i])
        intervals[name] = (math.exp(min(lo, 700.0)), math.exp(min(hi, 700.0)))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    corr[~np.isfinite(corr)] = 0.0
    np.fill_diagonal(corr, 1.0)
    return Identifiability(list(names), dict(zip(names, std.tolist())), intervals,
                           np.clip(corr, -1.0, 1.0), sv / sv[0] if sv.size and sv[0] > 0 else sv,
                           undetermined, dof, math.sqrt(s2), confidence, jac)


def integration_bias(idf: Identifiability, objective: Objective, trace: SwayTrace,
                     reference: SwayTrace, shift: float = 0.0) -> dict[str, float]:
    """How far the estimate would move if the sway were integrated exactly: the
    linearised (Gauss-Newton) step -(J^T J)^+ J^T dr, dr the change of the weighted
    residuals (mm) when ``reference`` (the rtol 1e-8 sway at the estimate) replaces
    ``trace`` (the fit integrator's), J the Jacobian the statistics ``idf`` were taken
    from.  Per free parameter, in log-parameters (0.01 is +1 %); empty without a Jacobian."""
    jac = idf.jacobian
    if jac is None or jac.shape[1] == 0:
        return {}
    dr = objective.residuals(reference, shift) - objective.residuals(trace, shift)
    step = -np.linalg.lstsq(jac, dr, rcond=1e-12)[0]
    return {n: float(step[i]) for i, n in enumerate(idf.names) if n != "shift"}


# ----------------------------------------------------------------- local --
@dataclass
class LocalResult:
    """Result of :func:`refine`: the 8 parameters, J, the shift, counters of
    :func:`scipy.optimize.least_squares` and the statistics at the solution."""

    start: dict[str, float]
    parameters: dict[str, float]
    value: CriterionValue
    nfev: int
    njev: int
    status: int
    message: str
    identifiability: Identifiability
    at_bound: list[str]


class _Residuals:
    """r(x) and its Jacobian for x = [log p_free..., shift?] (batched, cached)."""

    def __init__(self, evaluator: BatchEvaluator, objective: Objective, start: dict,
                 free: list[str], fit_shift: bool, shift0: float, step: float):
        self.evaluator, self.objective, self.start = evaluator, objective, dict(start)
        self.free, self.fit_shift, self.shift0, self.step = list(free), fit_shift, shift0, step

    def params(self, x: np.ndarray) -> dict[str, float]:
        out = dict(self.start)
        out.update({n: float(np.exp(x[i])) for i, n in enumerate(self.free)})
        return out

    def shift(self, x: np.ndarray) -> float:
        return float(x[-1]) if self.fit_shift else self.shift0

    def of(self, ev: Evaluation, shift: float) -> np.ndarray:
        if not ev.ok:
            return np.full(self.objective.n_residuals, FAILED_RESIDUAL)
        return self.objective.residuals(ev.trace, shift)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.of(self.evaluator.evaluate([self.params(x)])[0], self.shift(x))

    def jacobian(self, x: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 central: bool = False) -> np.ndarray:
        """Finite differences in the log-parameters (step ``self.step``; backwards at
        an upper bound), all simulations in one batch; the shift column analytically
        from the same trace."""
        k = len(self.free)
        points, steps = [x], []
        for j in range(k):
            h = self.step if (central or x[j] + self.step <= upper[j]) else -self.step
            steps.append(h)
            for sgn in ((1, -1) if central else (1,)):
                xp = x.copy()
                xp[j] += sgn * h
                points.append(xp)
        evs = self.evaluator.evaluate([self.params(p) for p in points], desc="jacobian")
        base = self.of(evs[0], self.shift(x))
        cols = []
        for j in range(k):
            if central:
                cols.append((self.of(evs[1 + 2 * j], self.shift(x))
                             - self.of(evs[2 + 2 * j], self.shift(x))) / (2 * steps[j]))
            else:
                cols.append((self.of(evs[1 + j], self.shift(x)) - base) / steps[j])
        if self.fit_shift and evs[0].ok:
            d = SHIFT_STEP
            cols.append((self.objective.residuals(evs[0].trace, self.shift(x) + d)
                         - self.objective.residuals(evs[0].trace, self.shift(x) - d)) / (2 * d))
        elif self.fit_shift:
            cols.append(np.zeros_like(base))
        return np.column_stack(cols) if cols else np.zeros((len(base), 0))


def refine(evaluator: BatchEvaluator, objective: Objective, start: dict[str, float],
           free: list[str], bounds: dict[str, tuple[float, float]], shift0: float = 0.0,
           jac_step: float = JAC_STEP, max_nfev: int = 100, ci_factor: float = 2.0,
           confidence: float = 0.95, central: bool = True) -> LocalResult:
    """Bounded least squares (trust-region reflective) in log-parameters from
    ``start`` (8 parameters), within ``bounds`` (file units) of the ``free`` ones;
    the time shift is fitted too when the criterion allows one.  The iteration's
    Jacobian is by central differences (2k simulations) unless ``central`` is
    False (forward: k); the statistics come from a central-difference Jacobian
    at the solution."""
    fit_shift = objective.criterion.max_shift > 0
    r = _Residuals(evaluator, objective, start, free, fit_shift, shift0, jac_step)
    lo, hi = _box(objective, free, bounds)
    x0 = np.array([math.log(start[n]) for n in free] + ([shift0] if fit_shift else []))
    x0 = np.clip(x0, lo, hi)
    first = evaluator.evaluate([r.params(x0)])[0]
    if not first.ok:
        raise MastswayInputError(f"the start point of the refinement fails: {first.message}")
    if x0.size:
        sol = optimize.least_squares(r, x0, jac=lambda x: r.jacobian(x, lo, hi, central),
                                     bounds=(lo, hi),
                                     method="trf", x_scale=1.0, ftol=1e-8, xtol=1e-6, gtol=1e-8,
                                     max_nfev=max_nfev)
        x, nfev, njev, status, message = sol.x, sol.nfev, sol.njev or 0, sol.status, sol.message
    else:
        x, nfev, njev, status, message = x0, 0, 0, 0, "nothing to fit"
    params = r.params(x)
    ev = evaluator.evaluate([params])[0]
    if not ev.ok:
        raise MastswayInputError(f"the refined candidate failed: {ev.message}")
    value = objective.value(ev.trace, shift=r.shift(x))
    stats_, at_bound = _statistics(r, x, lo, hi, ci_factor, confidence)
    return LocalResult(dict(start), params, value, int(nfev), int(njev), int(status),
                       str(message), stats_, at_bound)


def _box(objective: Objective, free: list[str], bounds: dict[str, tuple[float, float]]):
    """(lower, upper) of x = [log p_free..., shift?]."""
    s = objective.criterion.max_shift
    lo = np.array([math.log(bounds[n][0]) for n in free] + ([-s] if s > 0 else []))
    hi = np.array([math.log(bounds[n][1]) for n in free] + ([s] if s > 0 else []))
    return lo, hi


def _statistics(r: _Residuals, x, lo, hi, ci_factor, confidence) -> tuple[Identifiability, list[str]]:
    names = list(r.free) + (["shift"] if r.fit_shift else [])
    at_bound = [n for i, n in enumerate(r.free) if x[i] <= lo[i] + 1e-6 or x[i] >= hi[i] - 1e-6]
    if not names:
        return identify(np.zeros((1, 0)), np.zeros(1), [], x, ci_factor), at_bound
    jac = r.jacobian(x, lo, hi, central=True)
    return identify(jac, r(x), names, x, ci_factor, r.fit_shift, confidence, (lo, hi),
                    r.objective.n_nuisance), at_bound


def statistics_at(evaluator: BatchEvaluator, objective: Objective, params: dict[str, float],
                  free: list[str], bounds: dict[str, tuple[float, float]], shift: float = 0.0,
                  jac_step: float = JAC_STEP, ci_factor: float = 2.0, confidence: float = 0.95
                  ) -> tuple[Identifiability, list[str]]:
    """:func:`identify` at ``params`` (e.g. the best grid point): intervals,
    correlations and undetermined parameters, and the free parameters at a bound."""
    fit_shift = objective.criterion.max_shift > 0
    r = _Residuals(evaluator, objective, params, free, fit_shift, shift, jac_step)
    lo, hi = _box(objective, free, bounds)
    x = np.array([math.log(params[n]) for n in free] + ([shift] if fit_shift else []))
    return _statistics(r, x, lo, hi, ci_factor, confidence)


# ---------------------------------------------------------------- global --
@dataclass
class GlobalResult:
    """CMA-ES outcome: the best candidate (8 parameters), its J, evaluations,
    iterations and the stopping reason."""

    parameters: dict[str, float]
    value: CriterionValue
    nfev: int
    iterations: int
    message: str


def global_search(evaluator: BatchEvaluator, objective: Objective, start: dict[str, float],
                  free: list[str], bounds: dict[str, tuple[float, float]], max_evals: int = 2000,
                  popsize: int | None = None, seed: int = 1, sigma0: float = 0.3) -> GlobalResult:
    """CMA-ES over the box ``bounds`` of the ``free`` parameters, in log-parameters
    scaled to [0, 1]; each generation is one parallel batch.  Deterministic for a
    given ``seed`` (so a rerun replays the stored candidates)."""
    import cma

    lo = np.array([math.log(bounds[n][0]) for n in free])
    hi = np.array([math.log(bounds[n][1]) for n in free])
    if not free:
        raise MastswayInputError("--method global: the space has no free parameter")

    def params(u) -> dict[str, float]:
        out = dict(start)
        out.update({n: float(np.exp(lo[i] + (hi[i] - lo[i]) * u[i])) for i, n in enumerate(free)})
        return out

    u0 = np.clip([(math.log(start[n]) - lo[i]) / (hi[i] - lo[i]) for i, n in enumerate(free)], 0, 1)
    opts = {"bounds": [0.0, 1.0], "seed": seed, "maxfevals": max_evals, "verbose": -9,
            "tolfun": 1e-9, "tolx": 1e-6}
    if popsize:
        opts["popsize"] = popsize
    es = cma.CMAEvolutionStrategy(list(u0), sigma0, opts)
    best: tuple[float, dict, CriterionValue] | None = None
    nfev = 0
    while not es.stop():
        U = es.ask()
        evs = evaluator.evaluate([params(u) for u in U], desc=f"CMA-ES gen {es.countiter + 1}")
        f = []
        for ev in evs:
            cv = objective.value(ev.trace) if ev.ok else None
            f.append(cv.J if cv else 1e300)
            if cv and (best is None or cv.J < best[0]):
                best = (cv.J, ev.parameters, cv)
        nfev += len(U)
        es.tell(U, f)
    if best is None:
        raise MastswayInputError("--method global: every candidate failed")
    return GlobalResult(dict(best[1]), best[2], nfev, int(es.countiter),
                        ", ".join(f"{k}={v}" for k, v in es.stop().items()))


# ------------------------------------------------------------------- fit --
@dataclass
class FitResult:
    """Outcome of :func:`fit` (like :class:`scipy.optimize.OptimizeResult`).

    parameters: the 8 best parameters (file units); free: the fitted ones;
    criterion: J (mm^2, eq. 7.1); rms: weighted RMS residual (mm); shift (s);
    offsets: the fitted reference offsets b_m (mm, per marker, added to the
    simulation; empty unless ``fit_offset``, the criterion's option);
    evaluations: distinct simulations the fit used (computed here or read from the
    store; a grid's screening adds one of its first seconds per candidate),
    computed / cached / failed: of those; wall_time (s);
    identifiability: intervals, correlations, undetermined parameters (for
    method "grid" taken at the best grid point, which is not a stationary point
    of J: indicative only);
    grid, local, global_: the stages run; trace: the best simulated trace;
    integration_error: the largest marker deviation (mm) of that trace from an rtol 1e-8
    integration, and fit_accuracy (mm) what the calibration promised (``[solver].fit_accuracy``),
    both set by :meth:`~mastsway.identification.problem.FitProblem.fit` (None if unchecked);
    config: the configuration the result was simulated with (calibrated integrator and
    tolerance in its sets); recalibration: when
    :meth:`~mastsway.identification.problem.FitProblem.run` refined again at a tolerance
    calibrated at the first result, what that first result was (its parameters, J mm^2,
    integration error mm and sets), else None; suggested_sets: where the check still fails,
    the ``--set`` strings (fit_method, fit_rtol) calibrated at the result, which bound it there;
    integration_bias: how far the estimate would move if integrated exactly
    (:func:`integration_bias`, log-parameters).
    """

    method: str
    parameters: dict[str, float]
    free: list[str]
    criterion: float
    rms: float
    shift: float
    evaluations: int
    computed: int
    cached: int
    failed: int
    wall_time: float
    identifiability: Identifiability
    trace: SwayTrace
    grid: GridResult | None = None
    local: LocalResult | None = None
    global_: GlobalResult | None = None
    failures: list[tuple[dict, str]] = field(default_factory=list)
    at_bound: list[str] = field(default_factory=list)
    offsets: dict[str, float] = field(default_factory=dict)
    fit_offset: bool = False
    integration_error: float | None = None
    fit_accuracy: float | None = None
    config: SimConfig | None = None
    recalibration: dict | None = None
    suggested_sets: list[str] | None = None
    integration_bias: dict[str, float] = field(default_factory=dict)

    @property
    def integration_holds(self) -> bool:
        """Whether the sway at the result is as accurate as the calibration promised (True
        when it was not checked)."""
        return self.integration_error is None or self.integration_error <= self.fit_accuracy

    def bias_shares(self) -> dict[str, float]:
        """|integration_bias| of each free parameter as a share of its confidence interval's
        half-width in log-parameters (the interval as reported: widened if undetermined)."""
        out = {}
        for n, b in self.integration_bias.items():
            lo, hi = self.identifiability.intervals.get(n, (math.nan, math.nan))
            half = 0.5 * math.log(hi / lo) if lo > 0 and hi > lo else math.nan
            out[n] = abs(b) / half if half > 0 else math.inf
        return out

    def bias_note(self) -> str | None:
        """One line: the largest :meth:`bias_shares`, or None without them."""
        shares = self.bias_shares()
        if not shares:
            return None
        n = max(shares, key=lambda k: shares[k])
        return (f"integrated exactly, the estimate would move by at most {shares[n]:.2g} of a "
                f"{self.identifiability.confidence:.0%} interval's half-width "
                f"({n} {math.expm1(self.integration_bias[n]):+.2%}"
                + (", at a bound of the space: linearised roughly" if n in self.at_bound else "") + ")")

    def bias_warning(self) -> str | None:
        """One line when the integration error moves some estimate by more than its interval's
        half-width (the intervals, which take the residuals for noise, then understate the
        uncertainty), or None."""
        beyond = {n: share for n, share in self.bias_shares().items() if share > 1.0}
        if not beyond:
            return None
        return ("the integration error moves " + ", ".join(f"{n} by {v:.2g}" for n, v in beyond.items())
                + f" times the half-width of {'its' if len(beyond) == 1 else 'their'} "
                f"{self.identifiability.confidence:.0%} interval: the intervals understate the "
                f"uncertainty; a tighter solver.fit_rtol shrinks it")

    def refit_note(self) -> str | None:
        """One line on what :meth:`~mastsway.identification.problem.FitProblem.run` redid
        because the integration check failed at the first result, or None."""
        first = self.recalibration
        if not first:
            return None
        return (f"the first result's sway was {first['error_mm']:.2g} mm from an rtol 1e-8 integration "
                f"(J = {first['criterion']:.6g} mm²), beyond fit_accuracy {self.fit_accuracy:g} mm: "
                f"fit_rtol recalibrated there, {first['fit_rtol']:.3g} -> {first['refit_rtol']:.3g}, "
                + ("and the grid run again" if first.get("redone") == "grid" else "and refined again"))

    def accuracy_warning(self) -> str | None:
        """One line when the sway at the result is less accurate than the calibration promised
        (with the settings calibrated at the result, when known), or None."""
        if self.integration_holds:
            return None
        where = "at the first result" if self.recalibration else "at the middle of the space"
        advice = ("; calibrated at the result: refit with " + " ".join(f"--set {s}" for s in self.suggested_sets)
                  if self.suggested_sets else "")
        return (f"the sway at the result is {self.integration_error:.3g} mm from an rtol 1e-8 integration, "
                f"beyond fit_accuracy {self.fit_accuracy:g} mm (the tolerance was calibrated {where}): "
                f"J, the parameters and their intervals carry that error" + advice)

    def integration_warnings(self) -> list[str]:
        """:meth:`accuracy_warning` and :meth:`bias_warning`, those that apply."""
        return [w for w in (self.accuracy_warning(), self.bias_warning()) if w]

    def integration_notes(self) -> list[str]:
        """Everything the integration check has to say beyond a plain pass, one line each: the
        refit (:meth:`refit_note`) and the warnings, marked ``warning:``."""
        note = self.refit_note()
        return [*([note] if note else []), *(f"warning: {w}" for w in self.integration_warnings())]

    @property
    def undetermined(self) -> list[str]:
        return self.identifiability.undetermined

    def flags(self, name: str) -> list[str]:
        """Why the value of ``name`` is not an ordinary estimate: "at bound" (of the space),
        "undetermined" (interval wider than the fit's factor), both or none."""
        return [text for text, names in (("at bound", self.at_bound), ("undetermined", self.undetermined))
                if name in names]

    def to_dict(self) -> dict:
        """JSON-ready summary (``result.json``)."""
        idf = self.identifiability
        out = {
            "method": self.method, "parameters": self.parameters, "free": self.free,
            "criterion": self.criterion, "rms": self.rms, "shift": self.shift,
            "fit_offset": self.fit_offset, "offsets": self.offsets,
            "evaluations": self.evaluations, "computed": self.computed,
            "cached": self.cached, "failed": self.failed, "wall_time_s": self.wall_time,
            "confidence_intervals": {n: list(v) for n, v in idf.intervals.items()},
            "confidence": idf.confidence, "std_log": idf.std_log,
            "undetermined": idf.undetermined,
            "correlation": {"names": idf.names, "matrix": idf.correlation.tolist()},
            "singular_values": idf.singular_values.tolist(), "sigma": idf.sigma,
            "at_bound": self.at_bound,
            "integration": {"error_mm": self.integration_error, "fit_accuracy_mm": self.fit_accuracy,
                            "holds": self.integration_holds, "recalibrated": self.recalibration,
                            "suggested_sets": self.suggested_sets, "bias_log": self.integration_bias,
                            "bias_share_of_interval": self.bias_shares()},
            "failures": [{"parameters": p, "reason": m} for p, m in self.failures[:100]],
        }
        if self.grid is not None:
            out["grid"] = {"candidates": self.grid.n, "best": self.grid.best,
                           "criterion": self.grid.best_value.J,
                           "failed": len(self.grid.failures), "screen_s": self.grid.screen,
                           "simulated_in_full": self.grid.simulated,
                           "stopped_by_screening": self.grid.n - self.grid.simulated,
                           "screening": self.grid.screening}
        if self.local is not None:
            out["refine"] = {"start": None, "nfev": self.local.nfev, "njev": self.local.njev,
                             "status": self.local.status, "message": self.local.message}
        if self.global_ is not None:
            out["global"] = {"nfev": self.global_.nfev, "iterations": self.global_.iterations,
                             "best": self.global_.parameters, "criterion": self.global_.value.J,
                             "message": self.global_.message}
        return json_safe(out)




def fit(evaluator: BatchEvaluator, objective: Objective, space: ResolvedSpace,
        method: str = "grid+refine", *, jac_step: float = JAC_STEP, max_nfev: int = 100,
        max_evals: int = 2000, ci_factor: float = 2.0, confidence: float = 0.95,
        seed: int = 1, progress: bool = False, start_shift: float = 0.0,
        screen: float = SCREEN) -> FitResult:
    """Fit the free parameters of ``space`` to the measurement in ``objective``.

    method: "grid" (every candidate of the space, the thesis' method; screened, see
    :func:`evaluate_grid`), "refine" (least squares from the
    space's start point, i.e. fixed values and the base set, clipped into the
    box, and from the time shift ``start_shift`` s), "grid+refine" (least
    squares from the best grid point), "global" (CMA-ES over the box, then
    least squares).  ``screen``: the grid's screening window, s (:func:`evaluate_grid`;
    0: every candidate simulated in full)."""
    if method not in METHODS:
        raise MastswayInputError.of("method", f"{method!r}", f"expected one of {', '.join(METHODS)}")
    t0 = time.perf_counter()
    free, bounds = space.free, space.bounds()
    grid = local = glob = None
    if method in ("grid", "grid+refine"):
        grid = grid_search(evaluator, space, objective, progress=progress, screen=screen)
        start, shift0 = grid.best, grid.best_value.shift
    elif method == "global":
        glob = global_search(evaluator, objective, space.start, free, bounds, max_evals, seed=seed)
        start, shift0 = glob.parameters, glob.value.shift
    else:
        start, shift0 = dict(space.start), start_shift
    if method == "grid":
        params, value = grid.best, grid.best_value
        idf, at_bound = statistics_at(evaluator, objective, params, free, bounds, value.shift,
                                      jac_step, ci_factor, confidence)
    else:
        local = refine(evaluator, objective, start, free, bounds, shift0, jac_step,
                       max_nfev=max_nfev, ci_factor=ci_factor, confidence=confidence)
        params, value, idf, at_bound = (local.parameters, local.value, local.identifiability,
                                        local.at_bound)
    ev = evaluator.evaluate([params])[0]
    failures = list(grid.failures) if grid else []
    # simulations of either length: a grid's screening adds its own (another duration's rows)
    counts = {k: getattr(evaluator, k) + (grid.screening[k] if grid else 0) for k in COUNTERS}
    return FitResult(method, params, free, value.J, value.rms, value.shift,
                     counts["evaluations"], counts["computed"], counts["cached"],
                     counts["failed"], time.perf_counter() - t0, idf, ev.trace, grid, local,
                     glob, failures, at_bound, dict(value.offsets),
                     objective.criterion.fit_offset)
