"""Run a test script on a mast: the *simulation* of the PyBaMM-style split.

``Simulation(system, parameters, steps).run()`` executes the steps in order,
carrying time, state and the on/off switches of locks, pull and chains from
one step to the next, like an Adams script.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mastsway.errors import IntegrationError, NoEquilibriumError
from mastsway.model.parameters import Parameters
from mastsway.model.system import MastSystem
from mastsway.physics import kernel as K
from mastsway.simulation.script import Step, parse_script
from mastsway.solvers import bdf, rosenbrock
from mastsway.solvers.static import STATIC_SINGULAR, STATIC_TIPS_OVER, solve_static, stiffness

STATUS_TEXT = {1: "too many steps", 2: "step size too small", 3: "state not finite"}
#: the integrators by name ([solver].fit_method): the Rosenbrock-W of order 3 (scripted runs, loaded
#: masts), RODAS4 with dense output (on request) and the variable-order BDF (orders 1-5; light
#: masts' fits, about twice as fast there)
INTEGRATORS = {"rosenbrock": rosenbrock.integrate, "rodas": rosenbrock.integrate_rodas, "bdf": bdf.integrate}
#: those that go on with the last step of the segment before (the BDF restarts at order 1, for
#: which that step is too long)
KEEPS_LAST_STEP = {"rosenbrock", "rodas"}
#: those whose steps end on every output time (no dense output): their largest step is an even
#: share of the output interval (:func:`landing_step`)
LANDS_ON_OUTPUTS = {"rosenbrock"}


def landing_step(max_step: float, interval: float) -> float:
    """The largest step (s) of at most ``max_step`` (s) that divides the output ``interval`` (s)
    evenly.  An integrator whose steps end on every output time takes ceil(interval / max_step)
    steps per interval whatever it is allowed; equal ones are more accurate than full steps
    followed by a sliver (10 + 6.7 ms for outputs at 60 Hz and ``max_step`` 10 ms), and while
    the step stays the same the Rosenbrock keeps its LU factors."""
    return interval / math.ceil(interval / max_step - 1e-9)


@dataclass
class StaticPoint:
    """One SIMULATE/STATIC result: script time (s), coordinates q (SI), pull force (N)."""

    time: float
    q: np.ndarray
    pull: float
    step: int


@dataclass
class RawRun:
    """What a script run produced, in SI, before post-processing."""

    time: list = field(default_factory=list)       # arrays of output times, s
    states: list = field(default_factory=list)     # arrays (n, 10)
    step_index: list = field(default_factory=list)
    switches: list = field(default_factory=list)   # sw vector per dynamic block
    statics: list = field(default_factory=list)
    release_time: float | None = None
    stats: dict = field(default_factory=lambda: {"steps": 0, "rejected": 0, "fev": 0})


def initial_switches(system: MastSystem) -> np.ndarray:
    """Locks of [motions].locks on, pull on, motions on, chains on (:meth:`MastSystem.initial_switches`)."""
    return system.initial_switches()


class Simulation:
    """A mast configuration, its parameters and a script of steps; ``method`` names the
    integrator of the dynamic steps (:data:`INTEGRATORS`), ``max_step`` its largest step (s;
    default ``[solver].max_step``)."""

    def __init__(self, system: MastSystem, parameters: Parameters, steps: list[Step] | None = None,
                 rtol: float | None = None, method: str = "rosenbrock", max_step: float | None = None):
        self.system = system
        self.parameters = parameters
        self.steps = steps if steps is not None else parse_script(
            system.model.data["script"]["steps"], system.model.source, system.model)
        self.rtol = rtol if rtol is not None else system.solver["rtol"]
        self.max_step = max_step if max_step is not None else system.solver["max_step"]   # s
        self.integrate = INTEGRATORS[method]
        self.keeps_last_step = method in KEEPS_LAST_STEP
        self.lands_on_outputs = method in LANDS_ON_OUTPUTS

    def static(self, t: float, y: np.ndarray, sw: np.ndarray) -> np.ndarray:
        """SIMULATE/STATIC at time t from state y; returns the new state (qd = 0)."""
        s = self.system
        q, status, _, res = solve_static(t, y[:s.ndof].copy(), s.km, self.parameters.si(), sw,
                                         s.solver["static_tol"], 500)
        if status != 0:
            why = {STATIC_TIPS_OVER: "the mast tips over: the joint stiffness cannot carry this load",
                   STATIC_SINGULAR: "the tangent stiffness is singular where Newton started (a coordinate "
                                    "nothing holds there, such as forks on a slack chain, or a load "
                                    "far beyond what the joints and chains are made for)"}.get(
                       status, f"Newton did not converge (residual {res:.3g})")
            raise NoEquilibriumError(f"no static equilibrium at t={t:g} s for height={s.height:g} mm, "
                                     f"load={s.load:g} kg: {why}")
        self._check_stable(t, q, sw)
        return np.concatenate([q, np.zeros(s.ndof)])

    def _check_stable(self, t: float, q: np.ndarray, sw: np.ndarray) -> None:
        """Refuse an equilibrium whose tangent stiffness on the free coordinates is not positive
        definite (e.g. a mast leaning back on a joint too soft to hold it upright: a balance
        point, not a state the mast rests in)."""
        s = self.system
        free = K.free_mask(s.km, sw)
        stiff = stiffness(t, q, s.km, self.parameters.si(), sw, 1e-7)[np.ix_(free, free)]
        lam = np.linalg.eigvalsh(0.5 * (stiff + stiff.T))
        if lam[0] <= 0.0:
            names = [n for n, f in zip(s.coordinate_names, free) if f]
            raise NoEquilibriumError(f"the equilibrium is unstable (tangent stiffness eigenvalue {lam[0]:.3g} "
                                     f"on {', '.join(names)}) at t={t:g} s for height={s.height:g} mm, "
                                     f"load={s.load:g} kg: the joints are too soft to hold the mast")

    def dynamic(self, t: float, y: np.ndarray, sw: np.ndarray, duration: float, dtout: float,
                h0: float = 0.0):
        """Integrate for ``duration`` s with output every ``dtout`` s."""
        s = self.system
        n = max(1, int(round(duration / dtout)))
        t_out = t + np.linspace(0.0, duration, n + 1)
        h_max = landing_step(self.max_step, duration / n) if self.lands_on_outputs else self.max_step
        # integrate segment by segment between the times where a prescribed motion's rate or
        # acceleration jumps (a trapezoid command): each segment sees its own pieces, also at
        # its ends, so no step straddles a jump
        edges = np.concatenate([[t], s.motion_jumps(t, t_out[-1]), [t_out[-1]]])
        Y = np.empty((t_out.size, y.size))
        counts = np.zeros(3, dtype=np.int64)
        par, ws = self.parameters.si(), K.make_workspace(s.km)
        for a, b in zip(edges[:-1], edges[1:]):
            inside = (t_out > a) & (t_out < b)
            times = np.concatenate([[a], t_out[inside], [b]])
            km = s.km if edges.size == 2 else s.km._replace(seg_lo=a, seg_hi=b)
            Ys, status, ns, nr, nf, h = self.integrate((km, par, sw, ws), y, a, times, self.rtol, s.atol,
                                                       h0, h_max, 2_000_000)
            if status != 0:
                raise IntegrationError(f"integration failed at t={a:g} s, height={s.height:g} mm, "
                                       f"load={s.load:g} kg: {STATUS_TEXT.get(status, status)}")
            Y[np.nonzero(inside)[0]] = Ys[1:-1]
            Y[np.abs(t_out - a) <= 1e-12] = Ys[0]      # (np.isclose's mask, at a tenth of its cost)
            Y[np.abs(t_out - b) <= 1e-12] = Ys[-1]
            counts += (ns, nr, nf)
            y, h0 = Ys[-1].copy(), (h if self.keeps_last_step else 0.0)
        return t_out, Y, (int(counts[0]), int(counts[1]), int(counts[2]), h)

    def run(self) -> "SimulationResult":  # noqa: F821 (imported in the body)
        from mastsway.simulation.results import SimulationResult

        return SimulationResult.from_raw(self.system, self.parameters, self.run_raw()[0])

    def run_raw(self) -> tuple[RawRun, float, np.ndarray, np.ndarray, float]:
        """Execute the steps: (what they produced, the final script time s, state [q, qd] SI,
        switches, and the integrator's last step size s), for a caller that goes on from there."""
        sw = initial_switches(self.system)
        t, y, h = 0.0, self.system.initial_state(), 0.0
        raw = RawRun()
        for i, step in enumerate(self.steps):
            if step.kind == "static":
                y = self.static(t, y, sw)
                raw.statics.append(StaticPoint(t, y[:self.system.ndof].copy(),
                                               K.pull_force(t, self.system.km, sw), i))
            elif step.kind == "dynamic":
                t_out, Y, (ns, nr, nf, h) = self.dynamic(t, y, sw, step.duration, step.dtout, h)
                raw.time.append(t_out)
                raw.states.append(Y)
                raw.step_index.append(np.full(t_out.size, i))
                raw.switches.append(sw.copy())
                raw.stats["steps"] += ns
                raw.stats["rejected"] += nr
                raw.stats["fev"] += nf
                t, y = float(t_out[-1]), Y[-1].copy()
            else:
                _switch(self.system, sw, step)
                if step.element == "pull" and step.kind == "deactivate":
                    raw.release_time = t
        return raw, t, y, sw, h


def _switch(system: MastSystem, sw: np.ndarray, step: Step) -> None:
    value = 1.0 if step.kind == "activate" else 0.0
    if step.category == "MOTION":
        joints = system.model.data["motions"]["locks"] if step.element == "locks" else [step.element]
        for j in joints:
            sw[system.joint_names.index(j)] = value
    elif step.category == "GFORCE":
        sw[system.km.sw_pull] = value
    else:
        sw[system.km.sw_chain0 + system.chains.index(step.element)] = value

