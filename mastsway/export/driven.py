"""The nonlinear mast driven by inputs from an equilibrium: what the linear model, the
FMU and the shaped commands are compared with.

A :class:`DrivenRun` integrates the kernel's equations with mastsway's own
integrator (:meth:`~mastsway.simulation.simulate.Simulation.dynamic`) from a
state at rest, with

* a pull force: the model's pull GFORCE, STEP5 from 0 at ``t_start`` to
  ``magnitude`` N at ``t_end`` (a constant pull when ``t_end`` lies before the run);
* prescribed motions (base x, lift, ...): :class:`~mastsway.physics.profiles.Profile` s of
  script time in file units, through ``system.with_motions`` (the core's motion API).

Outputs are those of the linear model: marker x relative to the reach carriage
minus its value at the start (mm), and the joint angles (rad).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from mastsway.model.parameters import Parameters
from mastsway.model.system import MM, MastSystem
from mastsway.physics import kernel as K
from mastsway.simulation.simulate import Simulation
from mastsway.solvers.linear import COORDINATES

JOINTS = [k for k, c in enumerate(COORDINATES) if c.startswith("theta")]


@dataclass(frozen=True)
class Pull:
    """The pull GFORCE: STEP5 from 0 at t_start (s) to magnitude (N) at t_end (s, script time)."""

    magnitude: float
    t_start: float
    t_end: float


@dataclass
class DrivenOutputs:
    """time (n,) s script time; markers: name -> (n,) mm x relative to the reach carriage,
    minus the start; angles (n, joints) joint angles minus the start, rad; states (n, 10) SI."""

    time: np.ndarray
    markers: dict
    angles: np.ndarray
    states: np.ndarray

    def matrix(self, outputs: list[str]) -> np.ndarray:
        """(n, len(outputs)) in the linear model's output order (marker names, theta1..)."""
        cols = []
        for name in outputs:
            cols.append(self.markers[name] if name in self.markers else self.angles[:, JOINTS.index(
                COORDINATES.index(name))])
        return np.column_stack(cols)


def with_inputs(system: MastSystem, pull: Pull | None = None, motions: dict | None = None) -> MastSystem:
    """``system`` with the pull's magnitude and ramp replaced and the prescribed ``motions`` added."""
    if motions:
        system = system.with_motions(**motions)
    if pull is not None:
        km = system.km._replace(pull_mag=float(pull.magnitude), pull_prof=np.array([pull.t_start, pull.t_end]))
        system = dataclasses.replace(system, km=km)
    return system


def relative_marker_x(system: MastSystem, time: np.ndarray, states: np.ndarray, sw: np.ndarray,
                      par: np.ndarray) -> dict:
    """Marker x minus the reach carriage's x (frame 0), mm, per sample."""
    sws = np.repeat(sw[None], time.size, 0)
    pos, _, _, origins, _ = K.output_series(time, states, sws, system.km, par)
    return {m: (pos[:, row, 0] - origins[:, 0, 0]) / MM for m, row in system.markers.items()}


class DrivenRun:
    """Integrate ``system`` from the rest state ``q0`` (SI) at script time ``t0`` with switches ``sw``."""

    def __init__(self, system: MastSystem, parameters: Parameters, q0: np.ndarray, t0: float,
                 sw: np.ndarray, rtol: float | None = None):
        self.system, self.parameters = system, parameters
        self.q0, self.t0, self.sw = np.asarray(q0, float), float(t0), sw.copy()
        self.rtol = rtol

    def run(self, duration: float, dtout: float, pull: Pull | None = None, motions: dict | None = None,
            y0: np.ndarray | None = None) -> DrivenOutputs:
        """Outputs every dtout s for duration s (pull on only when ``pull`` is given)."""
        system = with_inputs(self.system, pull, motions)
        sw = self.sw.copy()
        sw[K.SW_PULL] = 1.0 if pull is not None else 0.0
        start = np.concatenate([self.q0, np.zeros(self.q0.size)]) if y0 is None else y0
        sim = Simulation(system, self.parameters, [], rtol=self.rtol)
        t, Y, _ = sim.dynamic(self.t0, start, sw, duration, dtout)
        par = self.parameters.si()
        x = relative_marker_x(system, t, Y, sw, par)
        rest = np.concatenate([self.q0, np.zeros(self.q0.size)])[None]
        x0 = relative_marker_x(self.system, np.array([self.t0]), rest, sw, par)
        return DrivenOutputs(t, {m: x[m] - x0[m][0] for m in x}, Y[:, JOINTS] - self.q0[JOINTS], Y)
