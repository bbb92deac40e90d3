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
from mastsway.physics.profiles import Profile
from mastsway.simulation.simulate import Simulation


@dataclass(frozen=True)
class Pull:
    """The pull GFORCE: STEP5 from 0 at t_start (s) to magnitude (N) at t_end (s, script time)."""

    magnitude: float
    t_start: float
    t_end: float


@dataclass
class DrivenOutputs:
    """time (n,) s script time; markers: name -> (n,) mm x relative to the reach carriage,
    minus the start; angles (n, n_rot) joint angles minus the start, rad; states (n, 2 ndof) SI."""

    time: np.ndarray
    markers: dict
    angles: np.ndarray
    states: np.ndarray

    def matrix(self, outputs: list[str]) -> np.ndarray:
        """(n, len(outputs)) in the linear model's output order (marker names, theta1..)."""
        return np.column_stack([self.markers[name] if name in self.markers
                                else self.angles[:, int(name.removeprefix("theta")) - 1] for name in outputs])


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
        """Outputs every dtout s for duration s (pull on only when ``pull`` is given).

        With ``motions`` the run is integrated from output time to output time and
        from break to break of the profiles, each stretch with the polynomial piece
        it lies in extended beyond its end (:func:`local_piece`): a trapezoid's
        acceleration jumps, and the integrator's last stage (at the end of its step)
        must not see the next piece's acceleration, or the step size collapses.
        """
        full = with_inputs(self.system, pull, motions)
        sw = self.sw.copy()
        sw[full.km.sw_pull] = 1.0 if pull is not None else 0.0
        start = np.concatenate([self.q0, np.zeros(self.q0.size)]) if y0 is None else y0
        if not motions:
            t, Y, _ = Simulation(full, self.parameters, [], rtol=self.rtol).dynamic(self.t0, start, sw, duration, dtout)
        else:
            t, Y = self._stretches(duration, dtout, pull, motions, start, sw)
        par = self.parameters.si()
        x = relative_marker_x(full, t, Y, sw, par)
        rest = np.concatenate([self.q0, np.zeros(self.q0.size)])[None]
        x0 = relative_marker_x(self.system, np.array([self.t0]), rest, sw, par)
        n_rot = self.system.n_rot
        return DrivenOutputs(t, {m: x[m] - x0[m][0] for m in x}, Y[:, :n_rot] - self.q0[:n_rot], Y)

    def _stretches(self, duration, dtout, pull, motions, start, sw):
        n = max(1, int(round(duration / dtout)))
        grid = self.t0 + np.linspace(0.0, duration, n + 1)
        breaks = np.concatenate([p.breaks for p in motions.values()])
        cuts = np.union1d(grid, breaks[(breaks > grid[0]) & (breaks < grid[-1])])
        on_grid = np.isin(cuts, grid)
        Y = [start]
        y, h = start, 0.0
        for a, b, record in zip(cuts[:-1], cuts[1:], on_grid[1:]):
            local = with_inputs(self.system, pull, {k: local_piece(p, a, b) for k, p in motions.items()})
            _, Yab, (_, _, _, h) = Simulation(local, self.parameters, [], rtol=self.rtol).dynamic(
                a, y, sw, b - a, b - a, h)
            y = Yab[-1].copy()
            if record:
                Y.append(y)
        return grid, np.array(Y)


def local_piece(profile: Profile, a: float, b: float) -> Profile:
    """The polynomial ``profile`` follows on [a, b] (no break inside), valid from a to beyond b."""
    coefs = profile.taylor_at(a, 0.5 * (a + b))
    return Profile(np.array([a, b + max(b - a, 1e-3)]), coefs[:, None])
