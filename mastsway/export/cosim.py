"""The mast as a co-simulation slave: mastsway's own integrator stepped between communication points.

What the FMU (:mod:`mastsway.export.fmu`) runs inside.  Time 0 of the slave is
the sway test's pre-pull equilibrium (script time ``t_unlock``: mast raised to
the height, locks released, pull off), clearance as in the model.  Inputs are
held constant over each communication step at the value the master set at its
start (zero-order hold; the FMU does not interpolate inputs):

* ``pull`` (N): the model's pull force, along its direction at the load point;
* ``base_x_accel`` (mm/s^2): the reach carriage's x acceleration; the carriage
  position is its exact double integral, a C1 piecewise quadratic (a
  :class:`~mastsway.physics.profiles.Profile` through ``system.with_motions``).

Outputs: every marker's x relative to the reach carriage minus its value at
time 0 (mm), the joint angles theta1.. (rad), the carriage position ``base_x`` (mm).
"""
from __future__ import annotations

import numpy as np

from mastsway.export.driven import Pull, relative_marker_x, with_inputs
from mastsway.model.parameters import Parameters
from mastsway.model.system import MastSystem
from mastsway.physics.profiles import NCOEF, Profile
from mastsway.simulation.simulate import Simulation
from mastsway.simulation.checkpoint import SwayCheckpoint


class CarriageMotion:
    """The reach carriage's x (mm) from piecewise-constant accelerations (mm/s^2), exactly."""

    def __init__(self, t0: float):
        self.t, self.x, self.v, self.a = t0, 0.0, 0.0, 0.0
        self.previous = (t0 - 1.0, 0.0, 0.0, 0.0)
        self.moved = False

    def profile(self, t: float, accel: float, dt: float) -> Profile:
        """The position profile for a step [t, t + dt] with ``accel``: the previous piece, then this one
        (extended past t + dt so that the integrator's last stage sees the same polynomial)."""
        self.a = float(accel)
        self.moved = self.moved or accel != 0.0
        pieces = [self.previous, (t, self.x, self.v, self.a)]
        coefs = np.zeros((NCOEF, 2))
        for i, (_, x, v, a) in enumerate(pieces):
            coefs[-3:, i] = [0.5 * a, v, x]
        return Profile(np.array([pieces[0][0], t, t + 2.0 * dt]), coefs)

    def advance(self, t: float, dt: float) -> None:
        """Carry position and velocity to t + dt."""
        self.previous = (t, self.x, self.v, self.a)
        self.x += self.v * dt + 0.5 * self.a * dt * dt
        self.v += self.a * dt
        self.t = t + dt


class MastCoSimulation:
    """The nonlinear mast of ``system`` with ``parameters``, integrated at ``rtol``, from the pre-pull equilibrium."""

    def __init__(self, system: MastSystem, parameters: Parameters, rtol: float | None = None):
        self.system, self.parameters = system, parameters
        self.rtol = rtol if rtol is not None else system.solver["rtol"]
        test = SwayCheckpoint(system, rtol=self.rtol)
        pre, _ = test.equilibria(parameters)
        self.t0 = test.t_unlock
        self.sw = test.switches
        self.sw[system.km.sw_pull] = 1.0      # the pull input sets the magnitude, 0 N included
        self.y = pre.copy()
        self.h = 0.0
        self.carriage = CarriageMotion(self.t0)
        self._ref = relative_marker_x(system, np.array([self.t0]), pre[None], self.sw, parameters.si())
        self.time = 0.0

    def step(self, current_time: float, step_size: float, pull: float, base_x_accel: float) -> None:
        """Advance from slave time ``current_time`` by ``step_size`` s with the inputs held."""
        t = self.t0 + current_time
        profile = self.carriage.profile(t, base_x_accel, step_size)
        motions = {"base_x": profile} if self.carriage.moved else None
        system = with_inputs(self.system, Pull(pull, t - 2.0, t - 1.0), motions)
        sim = Simulation(system, self.parameters, [], rtol=self.rtol)
        _, Y, (_, _, _, h) = sim.dynamic(t, self.y, self.sw, step_size, step_size, self.h)
        self.y, self.h = Y[-1].copy(), h
        self.carriage.advance(t, step_size)
        self.time = current_time + step_size
        self._system = system

    def outputs(self) -> dict[str, float]:
        """Marker deflections (mm), joint angles (rad) and the carriage position base_x (mm) now."""
        system = getattr(self, "_system", self.system)
        x = relative_marker_x(system, np.array([self.t0 + self.time]), self.y[None], self.sw, self.parameters.si())
        out = {m: float(x[m][0] - self._ref[m][0]) for m in self.system.markers}
        out.update({f"theta{j + 1}": float(self.y[j]) for j in range(self.system.n_rot)})
        out["base_x"] = float(self.carriage.x)
        return out
