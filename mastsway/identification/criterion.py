"""The fit criterion, thesis eq. 7.1, generalised to weighted markers.

    J = sum_m w_m sum_{i: 0 <= t_i <= T} (yhat_m(t_i - delta) - y_m(t_i))^2      [mm^2]

y_m: measured deflection of marker m (mm), yhat_m: simulated, both with time
t (s) measured from the release of the pull, so that the release aligns them;
T: the window (6 s after release, section 8.4); w_m: marker weights (the thesis
uses the mast frame alone, Table 7.2); delta: an optional time shift (s) within
+-``max_shift``, fitted per candidate, for a release time known only to a
sample or so.  The simulation is evaluated between its samples by a cubic
spline; before the release it stays at its held deflection.

Reference offset (``fit_offset``).  A measured deflection is relative to the
pre-pull equilibrium, the mean of about 1 s of noisy samples (section 5.3), so
its zero carries an error b_m common to every sample of marker m (0.01-0.05 mm
at 0.1 mm noise).  With ``fit_offset`` the criterion treats b_m as a nuisance
parameter and minimises over it:

    J = min_b sum_m w_m sum_i (yhat_m(t_i - delta) + b_m - y_m(t_i))^2
      = sum_m w_m sum_i (e_mi - mean_i e_mi)^2,     e_mi = yhat_m(t_i - delta) - y_m(t_i)

b_m = mean_i (y_m(t_i) - yhat_m(t_i - delta)) (mm) in closed form: the
residuals are the plain ones minus their per-marker mean (variable projection,
Golub and Pereyra 1973).  The projection is linear and fixed, so the Jacobian of
the projected residuals is the projected Jacobian, and the covariance from it
is that of the parameters with the offsets estimated jointly (the Schur
complement); :attr:`Objective.n_nuisance` offsets are taken off the degrees of
freedom.  Without ``fit_offset`` it is eq. 7.1 as the thesis states it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import math

import numpy as np
from scipy import interpolate, optimize

from mastsway.runtime.budget import check_seconds
from mastsway.errors import MastswayInputError
from mastsway.trace import MODEL_MARKERS, SwayTrace

DEFAULT_WINDOW = 6.0          #: s after release (thesis section 8.4)
DEFAULT_MARKERS = {"mast_frame": 1.0}   #: Table 7.2 fits the mast frame
SIM_RATE = 60.0               #: Hz, the model's output rate


def parse_markers(text: str | dict[str, float] | None) -> dict[str, float]:
    """``"mast_frame,inner_guide=0.5"`` (or such a dict) -> {marker: weight};
    empty -> the mast frame."""
    if not text:
        return dict(DEFAULT_MARKERS)
    items = text.split(",") if isinstance(text, str) else [f"{k}={v!r}" for k, v in text.items()]
    weights: dict[str, float] = {}
    for item in items:
        if not item.strip():
            continue
        name, sep, raw = item.partition("=")
        name = name.strip()
        if name not in MODEL_MARKERS:
            raise MastswayInputError(f"--markers: {name!r} is not a model marker "
                                     f"({', '.join(MODEL_MARKERS)})")
        try:
            w = float(raw) if sep else 1.0
        except ValueError:
            raise MastswayInputError(f"--markers: {item.strip()!r}: the weight is not a number") from None
        if not np.isfinite(w) or w <= 0:
            raise MastswayInputError(f"--markers: {item.strip()!r}: the weight must be > 0")
        weights[name] = w
    if not weights:
        raise MastswayInputError("--markers: no marker given")
    return weights


@dataclass(frozen=True)
class Criterion:
    """What J compares: marker weights, window T (s), largest time shift (s), and
    whether a constant reference offset per marker is profiled out (``fit_offset``;
    off: eq. 7.1 as the thesis states it)."""

    weights: tuple[tuple[str, float], ...] = tuple(DEFAULT_MARKERS.items())
    window: float = DEFAULT_WINDOW
    max_shift: float = 0.0
    fit_offset: bool = False

    @classmethod
    def from_options(cls, markers: str | dict | None = None, window: float = DEFAULT_WINDOW,
                     max_shift: float = 0.0, fit_offset: bool = False) -> "Criterion":
        """From a ``--markers`` string (or a dict), window s, max shift s, ``--fit-offset``."""
        weights = parse_markers(markers)
        if not (window > 0 and math.isfinite(window)):
            raise MastswayInputError.of("window", f"{window:g}", 'must be a number of seconds > 0')
        check_seconds(window, f"--window {window:g}")
        if not 0 <= max_shift < window:
            raise MastswayInputError.of("max_shift", f"{max_shift:g}", 'must be >= 0 and below the window')
        return cls(tuple(weights.items()), float(window), float(max_shift), bool(fit_offset))

    @property
    def markers(self) -> list[str]:
        return [m for m, _ in self.weights]

    @property
    def sim_duration(self) -> float:
        """Seconds to simulate after release: the window plus the shift, plus a sample."""
        return self.window + self.max_shift + 1.0 / SIM_RATE

    def bind(self, measurement: SwayTrace) -> "Objective":
        """Check ``measurement`` against the criterion and cut it to the window."""
        common = [m for m in self.markers if m in measurement.deflection]
        if not common:
            raise MastswayInputError(
                f"{measurement.source or 'measurement'}: no marker in common with the criterion "
                f"(criterion: {', '.join(self.markers)}; measurement: "
                f"{', '.join(measurement.markers) or 'none'})")
        missing = [m for m in self.markers if m not in measurement.deflection]
        if missing:
            raise MastswayInputError(f"{measurement.source or 'measurement'}: marker "
                                     f"{missing[0]!r} of --markers is not in the measurement "
                                     f"(it has {', '.join(measurement.markers)})")
        t = np.asarray(measurement.time, float)
        step = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
        if len(t) < 2 or t[-1] < self.window - 0.5 * step:
            length = float(t[-1]) if len(t) else 0.0
            raise MastswayInputError(
                f"{measurement.source or 'measurement'}: only {length:.2f} s after the release, "
                f"shorter than the {self.window:g} s window (--window)")
        sel = (t >= -1e-9) & (t <= self.window + 1e-9)
        return Objective(self, t[sel], {m: np.asarray(measurement.deflection[m], float)[sel]
                                        for m in self.markers}, measurement.source)


@dataclass
class CriterionValue:
    """J (mm^2, eq. 7.1), weighted RMS residual (mm), the fitted shift (s) and,
    with ``fit_offset``, the fitted reference offsets b_m (mm, per marker)."""

    J: float
    rms: float
    shift: float = 0.0
    offsets: dict[str, float] = field(default_factory=dict)


@dataclass
class Objective:
    """A criterion bound to one measurement (cut to the window)."""

    criterion: Criterion
    time: np.ndarray
    targets: dict[str, np.ndarray]
    source: str = ""

    @property
    def n_residuals(self) -> int:
        return len(self.time) * len(self.targets)

    @property
    def n_nuisance(self) -> int:
        """Parameters profiled out of J: one reference offset per marker with ``fit_offset``."""
        return len(self.targets) if self.criterion.fit_offset else 0

    @property
    def total_weight(self) -> float:
        return float(sum(w for _, w in self.criterion.weights) * len(self.time))

    def simulated(self, sim: SwayTrace, shift: float = 0.0, until: float | None = None) -> dict[str, np.ndarray]:
        """yhat_m(t_i - shift) for the measurement times (mm), those up to ``until`` s
        after release if given."""
        t_sim = np.asarray(sim.time, float)
        times = self.time if until is None else self.time[self.time <= until + 1e-9]
        tq = np.clip(times - shift, t_sim[0], t_sim[-1])
        if t_sim[-1] < times[-1] - shift - 1e-6:
            raise MastswayInputError(f"simulation of {t_sim[-1]:.2f} s is shorter than the "
                                     f"{self.criterion.window if until is None else until:g} s window")
        # the simulation's samples are the measurement's times (np.allclose's test, atol 1e-7 s,
        # written out: np.allclose costs ten times as much on these short arrays)
        same = shift == 0.0 and len(t_sim) >= len(tq) and bool(
            np.all(np.abs(t_sim[:len(tq)] - tq) <= 1e-7 + 1e-5 * np.abs(tq)))
        out = {}
        for m in self.targets:
            y = np.asarray(sim.deflection[m], float)
            out[m] = y[:len(tq)].copy() if same else interpolate.CubicSpline(t_sim, y)(tq)
        return out

    def errors(self, sim: SwayTrace, shift: float = 0.0, until: float | None = None) -> dict[str, np.ndarray]:
        """e_m = yhat_m(t_i - shift) - y_m(t_i) per marker (mm), before any offset; only
        the samples up to ``until`` s if given."""
        yhat = self.simulated(sim, shift, until)
        return {m: yhat[m] - self.targets[m][:len(yhat[m])] for m in self.targets}

    def offsets(self, sim: SwayTrace, shift: float = 0.0) -> dict[str, float]:
        """The reference offsets b_m = mean_i (y_m - yhat_m) (mm) that minimise J;
        empty without ``fit_offset``."""
        if not self.criterion.fit_offset:
            return {}
        return {m: -float(np.mean(e)) for m, e in self.errors(sim, shift).items()}

    def residuals(self, sim: SwayTrace, shift: float = 0.0, until: float | None = None) -> np.ndarray:
        """sqrt(w_m) (yhat_m + b_m - y_m), all markers concatenated (mm), b_m the
        fitted offsets (0 without ``fit_offset``); sum of squares = J.  With ``until``
        (s): over the samples up to then, the offsets fitted to those."""
        err = self.errors(sim, shift, until)
        if self.criterion.fit_offset:
            err = {m: e - np.mean(e) for m, e in err.items()}
        return np.concatenate([np.sqrt(w) * err[m] for m, w in self.criterion.weights])

    @property
    def screens(self) -> bool:
        """Whether :meth:`lower_bound` bounds J: with no time shift to fit (J at a shift
        found by a local search bounds nothing)."""
        return self.criterion.max_shift == 0.0

    def lower_bound(self, sim: SwayTrace, until: float) -> float:
        """A lower bound (mm^2) of J from the sway's first ``until`` s: J summed over the
        samples up to ``until``, with ``fit_offset`` each marker's offset fitted to those.
        No continuation of the sway can give less: J adds non-negative terms, and the
        offsets that minimise the whole sum leave at least the minimum over the first
        terms (:meth:`screens` must hold).  ``sim`` should run on past ``until``: a
        simulation integrated to ``until`` alone would end on a shortened step."""
        return float(np.sum(self.residuals(sim, 0.0, until) ** 2))

    def value(self, sim: SwayTrace, shift: float | None = None) -> CriterionValue:
        """J, RMS and shift for one simulated trace; the shift is fitted (bounded
        scalar minimisation) when ``max_shift`` > 0 and ``shift`` is None."""
        if shift is None and self.criterion.max_shift > 0:
            s = self.criterion.max_shift
            res = optimize.minimize_scalar(lambda d: float(np.sum(self.residuals(sim, d) ** 2)),
                                           bounds=(-s, s), method="bounded",
                                           options={"xatol": 1e-5})
            shift = float(res.x)
        shift = 0.0 if shift is None else float(shift)
        J = float(np.sum(self.residuals(sim, shift) ** 2))
        return CriterionValue(J, float(np.sqrt(J / self.total_weight)), shift,
                              self.offsets(sim, shift))
