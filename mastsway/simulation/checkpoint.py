"""The sway test's checkpoint: its state at the release of the locks, from which a fit's runs start.

A fit runs thousands of parameter sets on one configuration.  Everything
before the rotation locks are released (the fork raise) does not depend on
the 8 parameters (the locks hold theta = 0, where every torsion element is
torque-free), so :class:`SwayCheckpoint` runs it once.  Per parameter set it then
solves the pre-pull equilibrium (the reference), the full-pull equilibrium
(the STATIC before release, which overwrites whatever the pull ramp left) and
integrates the free sway.  ``tests/test_physics.py``
(``test_fast_sway_test_equals_full_script``) checks that this equals the full script.
"""
from __future__ import annotations

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.model.loader import FIT_METHODS
from mastsway.model.parameters import Parameters
from mastsway.model.system import MM, MastSystem
from mastsway.physics import kernel as K
from mastsway.simulation.script import Step, parse_script
from mastsway.simulation.simulate import Simulation, _switch, initial_switches
from mastsway.trace import SwayTrace


STATICS_KEPT = 16   #: equilibria kept per SwayCheckpoint (keyed by kappa)
REFERENCE_RTOL = 1e-8   #: tolerance of the reference sway :meth:`SwayCheckpoint.calibrate` measures against


class SwayCheckpoint:
    """The sway test of one configuration run once to the release of the locks (the raise);
    :meth:`run` the rest per parameter set.

    Integrates with ``[solver].fit_rtol`` and ``[solver].fit_method`` (``"rosenbrock"``,
    ``"rodas"``, ``"bdf"``, or ``"auto"``, the default: the Rosenbrock until :meth:`calibrate`
    picks the cheaper of the Rosenbrock and the BDF) unless ``rtol`` or ``method`` are given,
    with steps of at most ``[solver].fit_max_step`` s (default ``max_step``).
    """

    def __init__(self, system: MastSystem, steps: list[Step] | None = None, rtol: float | None = None,
                 method: str | None = None):
        self.system = system
        self.steps = steps if steps is not None else parse_script(
            system.model.data["script"]["steps"], system.model.source, system.model)
        self.rtol = rtol if rtol is not None else system.solver["fit_rtol"]
        method = method or system.solver["fit_method"]
        self.methods = FIT_METHODS if method == "auto" else (method,)   # what calibrate may choose from
        self.method = self.methods[0]
        self.max_step = system.solver["fit_max_step"]   # s
        # the raise is integrated at the tolerance the test is built with, whichever run comes
        # first (calibrate and reference change rtol for their own runs): no result depends on
        # the order of calls
        self._raise_rtol = self.rtol
        self._plan()
        self._raised = None
        self._unlock_slides = self._release_slides = None   # prescribed motions, set by the raise
        self._statics: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}   # by kappa
        self._marker_rows = np.array(list(system.markers.values()))

    def _plan(self) -> None:
        kinds = [(s.kind, s.element) for s in self.steps]
        try:
            unlock = kinds.index(("deactivate", "locks"))
            release = kinds.index(("deactivate", "pull"))
        except ValueError:
            raise MastswayInputError("the script needs DEACTIVATE/MOTION, locks and "
                                     "DEACTIVATE/GFORCE, pull for a sway test") from None
        tail = self.steps[release + 1:]
        if not (release > unlock and len(tail) == 1 and tail[0].kind == "dynamic"
                and self.steps[release - 1].kind == "static"):
            raise MastswayInputError("the script must end STATIC, DEACTIVATE/GFORCE pull, DYNAMIC")
        self.prefix = self.steps[:unlock]
        self.t_unlock = sum(s.duration for s in self.prefix if s.kind == "dynamic")
        self.t_release = sum(s.duration for s in self.steps[:release] if s.kind == "dynamic")
        self.sway_duration = tail[0].duration
        self.dtout = tail[0].dtout

    def _raise(self, parameters: Parameters):
        if self._raised is None:
            sim = Simulation(self.system, parameters, self.prefix, rtol=self._raise_rtol)
            sw = initial_switches(self.system)
            t, y = 0.0, self.system.initial_state()
            for step in self.prefix:
                if step.kind == "static":
                    y = sim.static(t, y, sw)
                elif step.kind == "dynamic":
                    t_out, Y, _ = sim.dynamic(t, y, sw, step.duration, step.dtout)
                    t, y = float(t_out[-1]), Y[-1].copy()
                else:
                    _switch(self.system, sw, step)
            _switch(self.system, sw, Step("deactivate", category="MOTION", element="locks"))
            self._raised = (y, sw)
            km = self.system.km
            self._unlock_slides = K.motion_values(self.t_unlock, km, sw)    # the prescribed motions
            self._release_slides = K.motion_values(self.t_release, km, sw)  # (the pull is none of them)
        return self._raised

    @property
    def switches(self) -> np.ndarray:
        """A copy of the switch vector after the locks are released (pull still on);
        available once the raise has run (after :meth:`equilibria` or :meth:`run`)."""
        if self._raised is None:
            raise RuntimeError("SwayCheckpoint.switches: call equilibria() or run() first")
        return self._raised[1].copy()

    def equilibria(self, parameters: Parameters) -> tuple[np.ndarray, np.ndarray]:
        """(pre-pull, full-pull) equilibrium states [q, 0] in SI.

        Statics have zero velocities, so the damping c drops out: parameter sets
        that share kappa share both equilibria (a grid has many c values per kappa,
        Table 7.1: 10).  The last STATICS_KEPT kappa sets are kept."""
        pre, pulled, _ = self._equilibria(parameters)
        return pre.copy(), pulled.copy()

    def _equilibria(self, parameters: Parameters) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The two equilibria of :meth:`equilibria` and the markers' x at the pre-pull one
        (m, in :attr:`MastSystem.markers` order: the sway's zero), kept per kappa (not copies)."""
        key = tuple(parameters.kappa)
        if key not in self._statics:
            y, sw = self._raise(parameters)
            sim = Simulation(self.system, parameters, [], rtol=self.rtol)
            pre = sim.static(self.t_unlock, y, sw)
            pulled = sim.static(self.t_release, pre, sw)
            zero = K.point_positions(pre[:self.system.ndof], self._unlock_slides, self.system.km)
            if len(self._statics) >= STATICS_KEPT:
                self._statics.pop(next(iter(self._statics)))
            self._statics[key] = (pre, pulled, zero[self._marker_rows, 0])
        return self._statics[key]

    def calibrate(self, parameters: Parameters, accuracy_mm: float, duration: float | None = None,
                  rtol_min: float = 1e-7) -> float:
        """The integrator and tolerance of the cheapest sway within ``accuracy_mm`` (mm) of a
        reference integration (the Rosenbrock at rtol :data:`REFERENCE_RTOL`).

        For each integrator it may use (``self.methods``: the configured one, or
        both for ``fit_method = "auto"``): starting at the current ``rtol``,
        tighten by sqrt(10) until no marker trace of ``parameters`` (file
        units) is further than ``accuracy_mm`` from the reference; keep the
        integrator that takes the fewest right-hand sides at its tolerance.
        The integration error depends on the configuration: a light mast's
        faster modes and its joints crossing their clearance every swing need
        tighter tolerances than a loaded one, and there the variable-order BDF
        is about twice as cheap as the Rosenbrock.  Sets ``self.method`` and
        ``self.rtol``; returns the rtol.
        """
        start = self.rtol
        if start <= rtol_min:              # nothing looser to try: keep the integrator and tolerance
            return start
        reference = self.reference(parameters, duration)
        best = None
        for method in self.methods:
            self.method, rtol = method, start
            while True:
                self.rtol = rtol
                trace = self.run(parameters, duration)
                if rtol <= rtol_min or trace.distance(reference) <= accuracy_mm:
                    break
                rtol = float(rtol / np.sqrt(10.0))
            if best is None or trace.meta["fev"] < best[0]:
                best = (trace.meta["fev"], method, rtol)
        _, self.method, self.rtol = best
        return self.rtol

    def reference(self, parameters: Parameters, duration: float | None = None) -> SwayTrace:
        """The sway at ``parameters`` (file units) integrated by the Rosenbrock at rtol
        :data:`REFERENCE_RTOL`, on this test's shared raise: the yardstick of :meth:`calibrate`
        and of a fit's check of its integration at the result.  The test's own integrator
        and tolerance are kept."""
        kept = self.method, self.rtol
        self.method, self.rtol = "rosenbrock", REFERENCE_RTOL
        try:
            return self.run(parameters, duration)
        finally:
            self.method, self.rtol = kept

    def run(self, parameters: Parameters, duration: float | None = None) -> SwayTrace:
        """Marker x deflections (mm) for ``duration`` s after release (default: the script's)."""
        duration = self.sway_duration if duration is None else duration
        _, pulled, zero = self._equilibria(parameters)
        sw = self._raised[1].copy()
        sim = Simulation(self.system, parameters, [], rtol=self.rtol, method=self.method,
                         max_step=self.max_step)
        sw[self.system.km.sw_pull] = 0.0
        t_out, Y, stats = sim.dynamic(self.t_release, pulled.copy(), sw, duration, self.dtout)
        x = (K.point_series(Y, self._release_slides, self.system.km, self._marker_rows)[:, :, 0] - zero) / MM
        return SwayTrace(t_out - self.t_release, {m: x[:, i] for i, m in enumerate(self.system.markers)},
                         source="simulation",
                         meta={"height": self.system.height, "load": self.system.load,
                               "parameters": parameters.as_dict(), "steps": int(stats[0]),
                               "fev": int(stats[2]), "method": self.method})
