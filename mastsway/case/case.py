"""A case: one mast in one configuration, with its parameter values, solver settings and experiment.

Like PyBaMM's simulation (model, parameter values, experiment, solver) and pvlib's objects,
a :class:`Case` is assembled and validated once, when it is built, and is then a frozen,
hashable value: every command and Python entry point starts from one, and a worker gets it
pickled.  Units: height mm, load kg (the thesis' file units).

Example::

    case = Case.from_files(height=11000.0, load=1000.0, params="table-7.2")
    result = case.simulation().run()          # the sway test of section 4.6
"""
from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from mastsway.case.experiment import Experiment
from mastsway.case.mast import Mast
from mastsway.case.parameter_values import ParameterValues
from mastsway.case.solver_settings import SolverSettings
from mastsway.errors import MastswayInputError, MastswayWarning
from mastsway.model.lift import LiftScheme
from mastsway.model.loader import MastModel, load_model

if TYPE_CHECKING:
    from mastsway.model.system import MastSystem
    from mastsway.model.torsion import Parameters
    from mastsway.simulation.simulate import Simulation

#: bytes a scripted run holds per output sample (time, state, marker positions, joint
#: torques, chain tensions: ~50 doubles), for the up-front memory bound
BYTES_PER_SAMPLE = 400


@dataclass(frozen=True)
class Case:
    """One mast (:class:`Mast`) at fork height ``height`` (mm) with load ``load`` (kg), its
    :class:`ParameterValues`, :class:`SolverSettings` and :class:`Experiment`.

    Building one checks what the model file's own validation cannot: the height and load,
    that the parameter values resolve for them, and that the model's script can run within
    memory (not for a scenario, whose script is checked where it is built).
    """

    mast: Mast
    height: float
    load: float
    parameters: ParameterValues
    solver: SolverSettings
    experiment: Experiment

    def __post_init__(self) -> None:
        self._check()

    # ------------------------------------------------------------ building --
    @classmethod
    def of(cls, mast: Mast, height: float, load: float, parameters: ParameterValues | None = None,
           solver: SolverSettings | None = None, experiment: Experiment | None = None) -> "Case":
        """A case of ``mast`` at (``height`` mm, ``load`` kg); what is not given is the mast's
        (its default parameter set, its ``[solver]`` settings, its script)."""
        return cls(mast, float(height), float(load), parameters or ParameterValues(),
                   solver or SolverSettings.from_table(mast.model.data["solver"]), experiment or Experiment())

    @classmethod
    def from_files(cls, model: str | Path | None = None, *, height: float, load: float,
                   sets: tuple[str, ...] | list[str] = (), params: str | None = None,
                   mast: str | None = None, scenario: str | None = None,
                   scenario_settings: tuple[str, ...] | list[str] = (),
                   sway_seconds: float | None = None) -> "Case":
        """The case of a model file (None: the built-in mast ``mast``, default the thesis mast)
        at (``height`` mm, ``load`` kg).

        sets: ``NAME=VALUE`` strings: a model field (``clearance.alpha=0.3``), a solver setting
        (``solver.rtol=1e-5``) or a single parameter (``kappa3=2e9``); params: the parameter set
        (``"table-7.2"``, a parameter-set file; None: the mast's default); scenario,
        scenario_settings: the experiment, a scenario and its ``scenario.NAME=VALUE`` settings
        (None: the model's script); sway_seconds: a fit's seconds of sway after release.
        Solver settings looser than the stated accuracy allows are a :class:`MastswayWarning`
        (``rtol`` for a run, ``fit_accuracy`` for a fit).
        """
        loaded = load_model(model, list(sets), mast=mast)
        case = cls(Mast.of(loaded), float(height), float(load),
                   ParameterValues(params, tuple(loaded.parameter_overrides.items())),
                   SolverSettings.from_table(loaded.data["solver"]),
                   Experiment(scenario, tuple(scenario_settings),
                              None if sway_seconds is None else float(sway_seconds)))
        for text in case.solver.looser_than_limits(case.experiment.solver_limits):
            warnings.warn(text, MastswayWarning, stacklevel=2)
        return case

    def with_solver(self, solver: SolverSettings) -> "Case":
        """This case with other solver settings (e.g. a calibration's)."""
        return dataclasses.replace(self, solver=solver)

    def at(self, height: float, load: float) -> "Case":
        """This case at another operating point (``height`` mm, ``load`` kg), checked there."""
        return dataclasses.replace(self, height=float(height), load=float(load))

    def with_parameters(self, parameters: ParameterValues) -> "Case":
        """This case with other parameter values."""
        return dataclasses.replace(self, parameters=parameters)

    # ----------------------------------------------------------- using it --
    def model(self) -> MastModel:
        """The model as :func:`~mastsway.model.loader.load_model` gives it: the mast's data with
        these solver settings and the single parameter values as overrides."""
        data = {**self.mast.model.data, "solver": self.solver.as_dict()}
        return MastModel(data, self.mast.source, dict(self.parameters.values))

    def system(self) -> "MastSystem":
        """The compiled configuration (SI kernel arrays) the solvers run."""
        from mastsway.model.system import build_system

        return build_system(self.model(), self.height, self.load)

    def resolved_parameters(self) -> "Parameters":
        """kappa_i (N mm/rad) and c_i (N mm s/rad) of every joint for this configuration."""
        return self.parameters.resolve(self.mast.model, self.height, self.load)

    def simulation(self, rtol: float | None = None) -> "Simulation":
        """The scripted simulation of this case (``rtol``: another relative tolerance)."""
        from mastsway.simulation.simulate import Simulation

        return Simulation(self.system(), self.resolved_parameters(), rtol=rtol)

    @property
    def window(self) -> float:
        """The criterion's window after release, s (the file's ``[criterion].window_s``, default 6)."""
        return float(self.mast.criterion.get("window_s", 6.0))

    # -------------------------------------------------------------- checks --
    def _check(self) -> None:
        from mastsway.model.system import check_operating_point

        height, load = self.height, self.load
        check_operating_point(height, load)
        LiftScheme.from_data(self.mast.model.data).check_height(height)
        if self.experiment.kind != "scenario":
            check_script(self.mast.model)
        self.resolved_parameters()


def check_script(model: MastModel, steps=None) -> None:
    """Refuse a script without a dynamic step, or whose dynamic steps are not finite or would
    produce more output samples than fit in memory (``DTOUT=1e-9`` over 10 s is 1e10
    samples); ``steps``: parsed :class:`~mastsway.simulation.script.Step` list (default: the
    model's script)."""
    from mastsway.runtime.budget import check_memory
    from mastsway.simulation.script import parse_script

    if steps is None:
        steps = parse_script(model.data["script"]["steps"], model.source, model)
    if not any(step.kind == "dynamic" for step in steps):
        raise MastswayInputError(f"{model.source}: script.steps has no SIMULATE/DYNAMIC step: there is no "
                                 f"sway to simulate")
    samples = 0.0
    for step in steps:
        if step.kind != "dynamic":
            continue
        if not (math.isfinite(step.duration) and math.isfinite(step.dtout)):
            raise MastswayInputError(f"{model.source}: script step {step}: DURATION and DTOUT must be finite")
        samples += step.duration / step.dtout + 1
    check_memory(samples * BYTES_PER_SAMPLE, f"{model.source}: script.steps ({samples:.3g} output samples)")
