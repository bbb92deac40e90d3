"""Parameter maps: model parameters as functions of fork height h (mm) and load m (kg).

Section 8.5 of the thesis: "it would be possible to determine parameters as
functions with respect to load and fork height by interpolation on the acquired
data" (Figure 7.1 plots Table 7.2 over (h, m)).  Two forms, both in
log10-parameter space (the parameters span decades, Table 7.2: c3 from 8e8 to
2e11), on coordinates scaled to the measured range:

* ``interpolation``: a thin-plate-spline RBF through the fitted points with a
  linear polynomial tail (:class:`scipy.interpolate.RBFInterpolator`); exact at
  the points, needs >= 3 configurations not on one line.
* ``polynomial``: per parameter ``log10 p = sum a_ij u^i v^j`` (i + j <= degree)
  by least squares on the fitted points (:func:`numpy.linalg.lstsq`); needs
  degree + 1 distinct heights and loads and at least as many configurations as terms.
* ``joint``: the same polynomial fitted jointly to all measurements at once
  (:func:`fit_joint`, simulations in :mod:`mastsway.campaign.joint`), starting
  from the ``polynomial`` map.

Each map's leave-one-configuration-out error (:func:`leave_one_out`) tells which
map to trust.  Map files are JSON (:meth:`ParameterMap.save`, :func:`load_map`).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from scipy.interpolate import RBFInterpolator
from scipy.optimize import least_squares
from scipy.spatial import Delaunay

from mastsway.errors import MastswayInputError

MAP_FORMAT = "mastsway-parameter-map"
MAP_VERSION = 1


@dataclass(frozen=True)
class FittedPoint:
    """A fitted configuration: height (mm), load (kg), parameters (N mm/rad, N mm s/rad), optional CIs."""

    height: float
    load: float
    values: dict[str, float]
    ci: dict[str, tuple[float, float]] = field(default_factory=dict)

    def as_json(self) -> dict:
        return {"height": self.height, "load": self.load, "values": dict(self.values),
                "ci": {k: list(v) for k, v in self.ci.items()}}

    @classmethod
    def from_json(cls, d: dict) -> "FittedPoint":
        return cls(float(d["height"]), float(d["load"]), {k: float(v) for k, v in d["values"].items()},
                   {k: (float(v[0]), float(v[1])) for k, v in d.get("ci", {}).items()})


@dataclass(frozen=True)
class Scaling:
    """Affine scaling of (h mm, m kg) to the unit square of the measured range."""

    h0: float
    hs: float
    m0: float
    ms: float

    @classmethod
    def of(cls, points: Sequence[FittedPoint]) -> "Scaling":
        h = np.array([p.height for p in points])
        m = np.array([p.load for p in points])
        return cls(float(h.min()), float(np.ptp(h)) or 1.0, float(m.min()), float(np.ptp(m)) or 1.0)

    def __call__(self, height, load) -> np.ndarray:
        """(n, 2) scaled coordinates."""
        h, m = np.atleast_1d(np.asarray(height, float)), np.atleast_1d(np.asarray(load, float))
        return np.column_stack([(h - self.h0) / self.hs, (m - self.m0) / self.ms])


def polynomial_terms(degree: int) -> list[tuple[int, int]]:
    """Exponents (i, j) of u^i v^j with i + j <= degree, constant first."""
    return [(i, d - i) for d in range(degree + 1) for i in range(d, -1, -1)]


def design_matrix(uv: np.ndarray, degree: int) -> np.ndarray:
    """(n, terms) matrix of u^i v^j for :func:`polynomial_terms`."""
    return np.column_stack([uv[:, 0] ** i * uv[:, 1] ** j for i, j in polynomial_terms(degree)])


@dataclass(frozen=True)
class ParameterMap:
    """Mapped parameters over (height mm, load kg); unmapped ones are ``fixed``."""

    form: str
    names: tuple[str, ...]
    points: tuple[FittedPoint, ...]
    fixed: dict[str, float]
    degree: int = 1
    coefficients: dict[str, list[float]] = field(default_factory=dict)
    source: str = "points"

    @property
    def label(self) -> str:
        """The map's name in a campaign: ``interpolation``, ``polynomial`` or ``joint``."""
        return "joint" if self.source == "joint" else self.form

    @property
    def scaling(self) -> Scaling:
        return Scaling.of(self.points)

    def log_predict(self, height, load) -> dict[str, np.ndarray]:
        """log10 of each mapped parameter at the given heights (mm) and loads (kg)."""
        uv = self.scaling(height, load)
        if self.form == "polynomial":
            a = design_matrix(uv, self.degree)
            return {n: a @ np.asarray(self.coefficients[n]) for n in self.names}
        xy = self.scaling([p.height for p in self.points], [p.load for p in self.points])
        y = np.array([[np.log10(p.values[n]) for n in self.names] for p in self.points])
        out = RBFInterpolator(xy, y, kernel="thin_plate_spline", degree=1)(uv)
        return {n: out[:, k] for k, n in enumerate(self.names)}

    def predict(self, height: float, load: float) -> dict[str, float]:
        """All eight parameters (file units) at one configuration: mapped ones and ``fixed``."""
        mapped = {n: float(10.0 ** v[0]) for n, v in self.log_predict(height, load).items()}
        return {**self.fixed, **mapped}

    def outside(self, height: float, load: float) -> str | None:
        """Why (height, load) lies outside the measured configurations, or None when inside."""
        h = [p.height for p in self.points]
        m = [p.load for p in self.points]
        if not min(h) <= height <= max(h):
            return f"height {height:g} mm is outside the measured {min(h):g}-{max(h):g} mm"
        if not min(m) <= load <= max(m):
            return f"load {load:g} kg is outside the measured {min(m):g}-{max(m):g} kg"
        hull = Delaunay(self.scaling(h, m))
        if hull.find_simplex(self.scaling(height, load))[0] < 0:
            return f"(height {height:g} mm, load {load:g} kg) is outside the hull of the measured configurations"
        return None

    def as_json(self) -> dict:
        return {"format": MAP_FORMAT, "version": MAP_VERSION, "form": self.form, "source": self.source,
                "degree": self.degree, "parameters": list(self.names), "fixed": self.fixed,
                "terms": [f"u^{i} v^{j}" for i, j in polynomial_terms(self.degree)] if self.form == "polynomial"
                else None, "scaling": vars(self.scaling), "coefficients": self.coefficients,
                "points": [p.as_json() for p in self.points]}

    @classmethod
    def from_json(cls, d: dict) -> "ParameterMap":
        """The map of :meth:`as_json` (KeyError, TypeError or ValueError when malformed)."""
        return cls(d["form"], tuple(d["parameters"]), tuple(FittedPoint.from_json(p) for p in d["points"]),
                   {k: float(v) for k, v in d["fixed"].items()}, int(d["degree"]),
                   {k: [float(x) for x in v] for k, v in d.get("coefficients", {}).items()},
                   d.get("source", "points"))

    def save(self, path: str | Path) -> None:
        from mastsway.files.outputs import write_text

        write_text(path, json.dumps(self.as_json(), indent=2) + "\n")


def load_map(path: str | Path) -> ParameterMap:
    """Read a map file written by :meth:`ParameterMap.save`."""
    path = Path(path)
    from mastsway.files.inputs import read_text

    if not path.exists():
        raise MastswayInputError.of("map", f"{path}", "file does not exist")
    try:
        d = json.loads(read_text(path, what="map file"))
    except (json.JSONDecodeError, RecursionError) as exc:
        raise MastswayInputError.of("map", f"{path}", f"not a JSON map file ({type(exc).__name__})") from None
    if not isinstance(d, dict) or d.get("format") != MAP_FORMAT:
        raise MastswayInputError.of("map", f"{path}", f"format is not {MAP_FORMAT!r}")
    if d.get("version") != MAP_VERSION:
        raise MastswayInputError.of("map", f"{path}", f"version = {d.get('version')!r}: this mastsway reads {MAP_VERSION}")
    try:
        return ParameterMap.from_json(d)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError) as exc:
        raise MastswayInputError.of("map", f"{path}", f"malformed map file ({type(exc).__name__}: {exc})") from None


def _levels(values) -> str:
    return ", ".join(f"{v:g}" for v in sorted(set(values)))


def check_support(points: Sequence[FittedPoint], form: str, degree: int = 1) -> None:
    """Raise a one-line MastswayInputError saying what the points lack for ``form``."""
    h = [p.height for p in points]
    m = [p.load for p in points]
    if form == "interpolation":
        need_h, need_m, need_n = 2, 2, 3
    elif form in ("polynomial", "joint"):
        need_h = need_m = degree + 1
        need_n = len(polynomial_terms(degree))
    else:
        raise MastswayInputError(f"map form {form!r}: unknown (known: interpolation, polynomial, joint)")
    what = f"{form} map" + (f" of degree {degree}" if form != "interpolation" else "")
    if len(set(h)) < need_h:
        raise MastswayInputError(f"{what} needs configurations at >= {need_h} heights; have {_levels(h)} mm")
    if len(set(m)) < need_m:
        raise MastswayInputError(f"{what} needs configurations at >= {need_m} loads; have {_levels(m)} kg")
    if len(points) < need_n:
        raise MastswayInputError(f"{what} needs >= {need_n} configurations; have {len(points)}")
    uv = Scaling.of(points)(h, m)
    a = design_matrix(uv, 1 if form == "interpolation" else degree)
    if np.linalg.matrix_rank(a) < a.shape[1]:
        raise MastswayInputError(f"{what}: the configurations do not span a surface in (height, load) "
                                 f"(they lie on one line); add one off that line")


def _log_values(points: Sequence[FittedPoint], names: Sequence[str]) -> np.ndarray:
    y = np.array([[p.values.get(n, np.nan) for n in names] for p in points], float)
    if not np.all(np.isfinite(y) & (y > 0)):
        i, k = np.argwhere(~(np.isfinite(y) & (y > 0)))[0]
        raise MastswayInputError(f"map: {names[k]} = {float(y[i, k])!r} at h = {points[i].height:g} mm, "
                                 f"m = {points[i].load:g} kg: must be a positive number (maps are in log10)")
    return np.log10(y)


def build_map(points: Sequence[FittedPoint], form: str, names: Sequence[str], degree: int = 1,
              fixed: dict[str, float] | None = None) -> ParameterMap:
    """The ``form`` map of ``names`` over the fitted ``points`` (least squares for polynomials)."""
    if form == "joint":
        raise ValueError("build_map: a joint map is fitted to the measurements (mastsway.campaign.joint)")
    points = tuple(points)
    check_support(points, form, degree)
    names = tuple(names)
    y = _log_values(points, names)
    coefficients = {}
    if form == "polynomial":
        a = design_matrix(Scaling.of(points)([p.height for p in points], [p.load for p in points]), degree)
        coef = np.linalg.lstsq(a, y, rcond=None)[0]
        coefficients = {n: [float(x) for x in coef[:, k]] for k, n in enumerate(names)}
    return ParameterMap(form, names, points, dict(fixed or {}), degree, coefficients)


def fixed_values(points: Sequence[FittedPoint], names: Sequence[str]) -> dict[str, float]:
    """The unmapped parameters (those not in ``names``), taken as their median over the points."""
    every = list(points[0].values) if points else []
    return {n: float(np.median([p.values[n] for p in points])) for n in every
            if n not in names and all(n in p.values for p in points)}


#: ``evaluate([(point, parameters), ...], jacobian) -> [(r, dr/dlog10 p) or None, ...]``: per
#: configuration the residuals r (mm, sum of squares = J of eq. 7.1) at all eight parameters (file
#: units) and, if ``jacobian``, their Jacobian with respect to log10 of the mapped parameters
#: (columns in map order; None when not asked for); None if the simulation failed.
Evaluate = Callable[[Sequence[tuple[FittedPoint, dict[str, float]]], bool],
                    list[tuple[np.ndarray, np.ndarray | None] | None]]
FAILED_RESIDUAL = 1.0e3   #: mm, residual of a configuration whose simulation failed (rejects the step)
#: log10, the joint fit's first trust region (0.05: 12 % in the parameters).  An unscaled one spans
#: the coefficients' size (~10 decades): a first Gauss-Newton step then jumps into another valley,
#: e.g. a kappa3 so stiff that the sway no longer depends on it
JOINT_FIRST_STEP = 0.05


@dataclass(frozen=True)
class JointFit:
    """A polynomial map fitted jointly to all measurements: the map, J summed over the
    configurations at the start and at the end (mm^2), J per configuration (mm^2, in
    point order), how many times all configurations were evaluated, and the solver's message."""

    map: ParameterMap
    start_criterion: float
    criterion: float
    per_configuration: tuple[float, ...]
    evaluations: int
    message: str

    def as_json(self) -> dict:
        return {"map": self.map.as_json(), "start_criterion": self.start_criterion, "criterion": self.criterion,
                "per_configuration": list(self.per_configuration), "evaluations": self.evaluations,
                "message": self.message}

    @classmethod
    def from_json(cls, d: dict) -> "JointFit":
        return cls(ParameterMap.from_json(d["map"]), float(d["start_criterion"]), float(d["criterion"]),
                   tuple(float(x) for x in d["per_configuration"]), int(d["evaluations"]), str(d["message"]))


def fit_joint(start: ParameterMap, evaluate: Evaluate, max_nfev: int = 40,
              ftol: float = 1e-4, xtol: float = 1e-4) -> JointFit:
    """Polynomial map fitted jointly to all measurements at once.

    Minimises ``sum_k J_k`` (eq. 7.1 of every configuration k, each simulated with
    the parameters the map gives it) over the polynomial coefficients a_ij, by
    trust-region least squares, starting from ``start`` (the polynomial fitted to
    the per-configuration points).  With log10 p_k = A_k a (A_k: the design row of
    configuration k), the Jacobian is the chain rule dr_k/da = dr_k/dlog10 p * A_k.
    Unlike the pointwise polynomial, it weights every parameter by what the
    recordings say about it: a poorly determined one (c3 at full load) cannot
    pull the map away from well-determined ones.  It stops when a step lowers the
    sum by less than ``ftol`` of it or changes the coefficients by less than ``xtol``
    relative to their change from the start.
    """
    if start.form != "polynomial":
        raise MastswayInputError("joint fit: the start map must be a polynomial map")
    names, points = start.names, start.points
    n_terms = len(polynomial_terms(start.degree))
    a = design_matrix(start.scaling([p.height for p in points], [p.load for p in points]), start.degree)
    lengths: list[int] = []
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def parameters(x: np.ndarray) -> list[tuple[FittedPoint, dict[str, float]]]:
        logs = a @ x.reshape(len(names), n_terms).T
        return [(p, {**start.fixed, **{n: float(10.0 ** logs[k, j]) for j, n in enumerate(names)}})
                for k, p in enumerate(points)]

    def evaluated(x: np.ndarray, jacobian: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """(residuals, their Jacobian in the coefficients or None if not asked for yet) at x:
        the least squares asks for the Jacobian only at the steps it accepts, so a rejected
        trial costs one simulation per configuration instead of 1 + len(names)."""
        key = x.tobytes()
        hit = cache.get(key)
        if hit is None or (jacobian and hit[1] is None):
            outs = evaluate(parameters(x), jacobian)
            if not lengths:
                failed = [p for p, o in zip(points, outs) if o is None]
                if failed:
                    raise MastswayInputError(f"joint fit: the start map's parameters fail to simulate at "
                                             f"h = {failed[0].height:g} mm, m = {failed[0].load:g} kg")
                lengths.extend(len(o[0]) for o in outs)
            rs, jacs = [], []
            for k, (o, n_k) in enumerate(zip(outs, lengths)):
                r, jl = (np.full(n_k, FAILED_RESIDUAL), np.zeros((n_k, len(names)))) if o is None else o
                rs.append(r)
                jacs.append(None if jl is None else (jl[:, :, None] * a[k][None, None, :]).reshape(n_k, -1))
            while len(cache) > 1:      # keep the last accepted point and the trial
                cache.pop(next(iter(cache)))
            cache[key] = (np.concatenate(rs), None if any(j is None for j in jacs) else np.vstack(jacs))
        return cache[key]

    c0 = np.concatenate([start.coefficients[n] for n in names])
    r0 = evaluated(c0, False)[0]
    # unknowns: the change of the coefficients, scaled so that the first trust region moves the
    # parameters by about JOINT_FIRST_STEP decades (the least squares widens it as steps succeed)
    sol = least_squares(lambda d: evaluated(c0 + d, False)[0], np.zeros_like(c0),
                        jac=lambda d: evaluated(c0 + d, True)[1],
                        method="trf", x_scale=JOINT_FIRST_STEP, max_nfev=max_nfev, ftol=ftol, xtol=xtol)
    coef = (c0 + sol.x).reshape(len(names), n_terms)
    per = np.cumsum([0, *lengths])
    r = evaluated(c0 + sol.x, False)[0]
    fitted = ParameterMap("polynomial", names, points, start.fixed, start.degree,
                          {n: [float(v) for v in coef[k]] for k, n in enumerate(names)}, "joint")
    return JointFit(fitted, float(r0 @ r0), float(r @ r),
                    tuple(float(r[per[k]:per[k + 1]] @ r[per[k]:per[k + 1]]) for k in range(len(points))),
                    int(sol.nfev), str(sol.message))


@dataclass(frozen=True)
class LooPrediction:
    """One configuration predicted by a map built without it."""

    height: float
    load: float
    predicted: dict[str, float]
    actual: dict[str, float]

    @property
    def log_error(self) -> dict[str, float]:
        """log10(predicted / actual) per mapped parameter (0.1 is a factor 1.26)."""
        return {n: float(np.log10(self.predicted[n] / self.actual[n])) for n in self.predicted}


@dataclass(frozen=True)
class LooSummary:
    """Leave-one-configuration-out errors of one map form."""

    form: str
    predictions: tuple[LooPrediction, ...]
    skipped: tuple[str, ...]

    def rms_log_error(self) -> dict[str, float]:
        """Root-mean-square log10 error per parameter over the predicted configurations."""
        if not self.predictions:
            return {}
        names = self.predictions[0].predicted
        return {n: float(np.sqrt(np.mean([p.log_error[n] ** 2 for p in self.predictions]))) for n in names}


def leave_one_out(points: Sequence[FittedPoint], builder: Callable[[Sequence[FittedPoint]], ParameterMap],
                  form: str = "") -> LooSummary:
    """Build a map without each configuration in turn and predict that configuration.

    A configuration whose removal leaves points that cannot support the form is
    listed in ``skipped`` with the reason.
    """
    maps: list[ParameterMap | str] = []
    for k in range(len(points)):
        try:
            maps.append(builder([q for i, q in enumerate(points) if i != k]))
        except MastswayInputError as exc:
            maps.append(str(exc))
    return loo_summary(points, maps, form)


def loo_summary(points: Sequence[FittedPoint], maps: Sequence[ParameterMap | str], form: str = "") -> LooSummary:
    """The :class:`LooSummary` of maps built without each point in turn (``maps[k]``: the map
    without ``points[k]``, or the reason it could not be built)."""
    predictions, skipped = [], []
    for p, m in zip(points, maps):
        if isinstance(m, str):
            skipped.append(f"h = {p.height:g} mm, m = {p.load:g} kg: {m}")
            continue
        pred = {n: float(10.0 ** v[0]) for n, v in m.log_predict(p.height, p.load).items()}
        predictions.append(LooPrediction(p.height, p.load, pred, {n: p.values[n] for n in pred}))
    return LooSummary(form, tuple(predictions), tuple(skipped))
