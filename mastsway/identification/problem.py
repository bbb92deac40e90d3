"""One fit, set up once: the object ``mastsway fit``, the campaign and Python users run.

Like pvlib's ``ModelChain``, the pieces a fit needs are assembled in one place
instead of in every caller:

* :class:`FitSetup` -- everything except the measurement: the mast model and
  the configuration (fork height mm, load kg) as a picklable
  :class:`~mastsway.identification.batch.SimConfig`, the base parameter set
  (the start of a refinement), the parameter space (section 7.2) and the
  criterion (eq. 7.1).  :meth:`FitSetup.calibrate` fixes the integrator
  tolerance once at the middle of the space (:func:`~.batch.calibrated`), so
  that every evaluation of every search uses the same, written-down tolerance;
* :class:`FitProblem` -- a set-up bound to one measured sway trace; its
  :meth:`~FitProblem.run` runs a grid, refine, grid+refine or global search and
  returns the :class:`~mastsway.identification.search.FitResult`.

``mastsway tune`` builds the same objects, so a refinement started in the
browser and ``mastsway fit --method refine`` from the same start evaluate the
same candidates with the same tolerance and end at the same parameters.

Example::

    setup = FitSetup.create(11000.0, 1000.0, criterion=model_criterion(None))
    problem = setup.load_recording("m11.tsv")
    result = problem.run("grid+refine", store=EvaluationStore("fit11/evaluations.sqlite"))

Units: heights mm, loads kg, parameters in file units (kappa N mm/rad,
c N mm s/rad), J in mm^2.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Mapping

from mastsway.case import SolverSettings
from mastsway.errors import MastswayInputError, MastswaySolverError
from mastsway.identification.batch import BatchEvaluator, SimConfig, calibrated, reference_sway
from mastsway.identification.criterion import DEFAULT_WINDOW, Criterion, Objective
from mastsway.identification.search import FitResult, fit, integration_bias
from mastsway.identification.spaces import ParameterSpace, ResolvedSpace, load_space
from mastsway.model.loader import MastModel
from mastsway.model.parameters import Parameters, parameter_set_label
from mastsway.trace import SwayTrace


def default_fit_offset(fit_offset: bool | None, sway_csv: bool) -> bool:
    """``--fit-offset``: as given, else on for a recording (its zero is the pre-pull
    equilibrium averaged over about 1 s of noisy samples, uncertain by a few
    hundredths of a mm) and off for a sway-trace CSV (a given zero)."""
    return (not sway_csv) if fit_offset is None else bool(fit_offset)


def model_criterion(model: MastModel | None, markers: str | dict | None = None,
                    window: float | None = None, max_shift: float = 0.0,
                    fit_offset: bool = False) -> Criterion:
    """The criterion of eq. 7.1 with the model file's ``[criterion]`` defaults
    (``marker``, ``window_s``) for what is not given (window s, max shift s)."""
    defaults = (model.data.get("criterion", {}) if model is not None else {})
    return Criterion.from_options(markers or defaults.get("marker"),
                                  window if window is not None else defaults.get("window_s",
                                                                                 DEFAULT_WINDOW),
                                  max_shift, fit_offset)


@dataclass(frozen=True)
class FitSetup:
    """A fit without its measurement (see the module docstring).

    config: the simulation configuration (height mm, load kg, seconds simulated
    after release = the criterion's window plus shift); model: the mast model
    (``--set`` applied); base: the start parameters (file units);
    parameter_space: the space as written; criterion: eq. 7.1's settings;
    calibrated: whether ``config`` carries the calibrated ``fit_rtol``.
    """

    config: SimConfig
    model: MastModel
    base: Parameters
    parameter_space: ParameterSpace
    criterion: Criterion
    calibrated: bool = False

    @classmethod
    def create(cls, height: float, load: float, *, criterion: Criterion,
               model_file: str | Path | None = None, sets: tuple[str, ...] | list[str] = (),
               params: str | None = None, space: str | Path = "default") -> "FitSetup":
        """Check and assemble the set-up for (``height`` mm, ``load`` kg): the model
        file (None: the built-in mast) with ``sets`` (``NAME=VALUE``), the named
        base parameter set ``params``, the space (``"default"``, ``"derived"``, ``"table-7.1"``
        or a file; :func:`~mastsway.identification.spaces.load_space`).
        Every problem is a :class:`MastswayInputError` before any simulation."""
        from mastsway.case import Case

        case = Case.from_files(None if model_file is None else str(model_file), height=height, load=load,
                               sets=tuple(sets), params=params, sway_seconds=criterion.sim_duration)
        config = SimConfig(float(height), float(load), float(criterion.sim_duration),
                           None if model_file is None else str(model_file), tuple(sets), solver=case.solver)
        model = case.model()
        base = case.resolved_parameters()
        parameter_space = load_space(space, model, height, load, base, parameter_set_label(model, params))
        setup = cls(config, model, base, parameter_space, criterion)
        if not setup.space.free:
            raise MastswayInputError.of("space", f"{space}", 'no parameter takes more than one value')
        return setup

    @property
    def height(self) -> float:
        """Fork height, mm."""
        return self.config.height

    @property
    def load(self) -> float:
        """Load mass, kg."""
        return self.config.load

    @property
    def solver(self) -> SolverSettings:
        """The solver settings of the configuration (after calibration, if calibrated)."""
        return self.config.solver or SolverSettings.from_table(self.model.data["solver"])

    @property
    def space(self) -> ResolvedSpace:
        """The space completed with the base parameters (its start point)."""
        return self.parameter_space.resolve(self.base)

    def start_at(self, values: Mapping[str, float]) -> ResolvedSpace:
        """The space with its start point moved to ``values`` (file units; names not
        given keep the base; the space's fixed values win, as with ``--set``)."""
        return self.parameter_space.resolve(Parameters.from_dict(dict(values), self.base))

    def calibrate(self) -> "FitSetup":
        """This set-up with the integrator tolerance calibrated at the middle of the
        space (several simulations, once; a calibrated set-up returns itself)."""
        if self.calibrated:
            return self
        return replace(self, config=calibrated(self.config, self.space.centre()), calibrated=True)

    def bind(self, measurement: SwayTrace) -> "FitProblem":
        """The problem of fitting ``measurement`` (checked against the criterion)."""
        return FitProblem(self, measurement, self.criterion.bind(measurement))

    def load_recording(self, path: str | Path, marker_map: str | dict | None = None, axis: str = "x",
             release_time: float | None = None, sway_csv: bool = False) -> "FitProblem":
        """Read a recording (or a sway CSV) through the measurement pipeline and bind it
        (see :func:`mastsway.identification.measurement.load_measurement`)."""
        from mastsway.identification.measurement import load_measurement

        return self.bind(load_measurement(path, marker_map, axis, release_time, sway_csv))


@dataclass(frozen=True)
class FitProblem:
    """A :class:`FitSetup` bound to one measured sway trace (its :class:`Objective`)."""

    setup: FitSetup
    measurement: SwayTrace
    objective: Objective

    def calibrate(self) -> "FitProblem":
        """This problem with a calibrated set-up (see :meth:`FitSetup.calibrate`)."""
        return self if self.setup.calibrated else replace(self, setup=self.setup.calibrate())

    def evaluator(self, store=None, workers: int = 2, progress: bool = False,
                  scheduler: str | None = None) -> BatchEvaluator:
        """A :class:`BatchEvaluator` on the calibrated configuration (close it, or use
        it as a context manager); ``store``: an EvaluationStore or None."""
        return BatchEvaluator(self.calibrate().setup.config, store, workers, progress,
                              scheduler=scheduler)

    def fit(self, evaluator, method: str = "grid+refine", space: ResolvedSpace | None = None,
            **options) -> FitResult:
        """:func:`mastsway.identification.search.fit` with this problem's objective on
        ``space`` (default: the set-up's, started at the base parameters); ``options``
        go to it (jac_step, max_nfev, max_evals, ci_factor, confidence, seed, progress, screen).

        The calibration bounds the integration error where it was made, the middle of the
        space; the result's sway is checked again against an rtol 1e-8 integration
        (:func:`~mastsway.identification.batch.reference_sway`, one more simulation) and
        the result carries that error beside ``[solver].fit_accuracy``, and how far the
        estimate would move with the exact sway
        (:func:`~mastsway.identification.search.integration_bias`)."""
        result = fit(evaluator, self.objective, space or self.setup.space, method, **options)
        accuracy = float(self.setup.solver.fit_accuracy)
        error, bias = None, {}
        try:
            if result.trace is not None:
                reference = reference_sway(evaluator.config, result.parameters)
                error = result.trace.distance(reference)
                bias = integration_bias(result.identifiability, self.objective, result.trace, reference,
                                        result.shift)
        except MastswaySolverError:    # the reference integration failed: left unchecked
            pass
        return replace(result, integration_error=error, fit_accuracy=accuracy, config=evaluator.config,
                       integration_bias=bias)

    def recalibrated_at(self, parameters: Mapping[str, float]) -> "FitProblem":
        """This problem with its integrator's tolerance calibrated again, at ``parameters``
        (file units): tightened from the current one until the sway there is within
        ``[solver].fit_accuracy`` of an rtol 1e-8 integration (the integrator is kept)."""
        setup = self.calibrate().setup
        return replace(self, setup=replace(setup, config=calibrated(setup.config, parameters)))

    def run(self, method: str = "grid+refine", *, store=None, workers: int = 2,
            progress: bool = False, scheduler: str | None = None,
            space: ResolvedSpace | None = None, watch: Callable | None = None, **options) -> FitResult:
        """Calibrate, open an evaluator, fit, close: the whole fit in one call.  ``watch``
        wraps each evaluator the fit uses (the tuner's progress and cancelling).

        When the integration check fails at the result (see :meth:`fit`), the tolerance is
        calibrated again at the result (:meth:`recalibrated_at`) and the fit is redone at it:
        a method that refines runs the least squares once more from the result (the grid or
        global search it followed is kept), a grid alone is run again (screened, it costs
        about a third of an exhaustive one).  The result is the redone fit's, and its
        ``recalibration`` says what the first result was.  A result whose check still fails
        carries the ``suggested_sets`` that would bound it (:meth:`with_suggestion`)."""
        watch = watch or (lambda evaluator: evaluator)
        problem = self.calibrate()
        with problem.evaluator(store, workers, progress, scheduler) as evaluator:
            first = problem.fit(watch(evaluator), method, space, progress=progress, **options)
        if first.integration_holds:
            return first
        return problem._fitted_again(first, space or problem.setup.space, store, workers, progress,
                                     scheduler, watch, options)

    def _fitted_again(self, first: FitResult, space: ResolvedSpace, store, workers: int, progress: bool,
                      scheduler: str | None, watch: Callable, options: dict) -> FitResult:
        """``first`` (a result whose integration check failed) redone at the tolerance
        calibrated at it: the grid again for a grid alone, else the least squares from it;
        the work of both counted and ``first`` recorded."""
        again = self.recalibrated_at(first.parameters)
        redone = "grid" if first.method == "grid" else "refine"
        where = space if redone == "grid" else replace(space, start={**space.start, **first.parameters})
        with again.evaluator(store, workers, progress, scheduler) as evaluator:
            second = again.fit(watch(evaluator), redone, where, progress=progress,
                               start_shift=first.shift, **options)
        result = replace(second, method=first.method, grid=second.grid if redone == "grid" else first.grid,
                         global_=first.global_, failures=[*first.failures, *second.failures],
                         evaluations=first.evaluations + second.evaluations,
                         computed=first.computed + second.computed, cached=first.cached + second.cached,
                         failed=first.failed + second.failed, wall_time=first.wall_time + second.wall_time,
                         recalibration={"parameters": first.parameters, "criterion": first.criterion,
                                        "error_mm": first.integration_error, "sets": list(first.config.as_sets()),
                                        "fit_rtol": self.fit_rtol, "refit_rtol": again.fit_rtol,
                                        "redone": redone})
        return result if result.integration_holds else again.with_suggestion(result)

    def with_suggestion(self, result: FitResult) -> FitResult:
        """``result`` with ``suggested_sets``: this problem's integrator and the tolerance
        calibrated at the result's parameters (a few simulations), as ``--set`` strings."""
        solver = self.recalibrated_at(result.parameters).setup.solver
        return replace(result, suggested_sets=[f"solver.fit_method={solver.fit_method}",
                                               f"solver.fit_rtol={solver.fit_rtol:.3g}"])

    @property
    def fit_rtol(self) -> float:
        """The fit integrator's relative tolerance (after calibration, if calibrated)."""
        return float(self.setup.solver.fit_rtol)


__all__ = ["FitSetup", "FitProblem", "model_criterion", "default_fit_offset"]
