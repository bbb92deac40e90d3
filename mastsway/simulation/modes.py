"""Natural frequencies and mode shapes about the sway test's pre-pull equilibrium.

Clearance is set to zero first (theta_c = 0 on every joint), which makes the
BISTOP elements linear springs; the tangent stiffness includes the geometric
stiffness of gravity and of the chain preload (:mod:`mastsway.solvers.linear`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mastsway.errors import NoEquilibriumError
from mastsway.model.parameters import Parameters
from mastsway.model.system import MM, MastSystem
from mastsway.simulation.sway_test import SwayTest
from mastsway.solvers.linear import generalized_eigen, linearize, marker_jacobian


@dataclass
class Equilibrium:
    """The linearisation point of the sway test: system, the clearance-free configuration;
    q (ndof,) SI coordinates; time: script time (s) just after the locks are released;
    switches: the kernel switches then, pull off."""

    system: MastSystem
    q: np.ndarray
    time: float
    switches: np.ndarray


def pre_pull_equilibrium(system: MastSystem, parameters: Parameters) -> Equilibrium:
    """Clearance set to zero, the sway test's equilibrium before the pull re-solved, pull off."""
    lin = system.without_clearance()
    test = SwayTest(lin)
    pre, _ = test.equilibria(parameters)
    sw = test.switches
    sw[lin.km.sw_pull] = 0.0
    return Equilibrium(lin, pre[:lin.ndof], test.t_unlock, sw)


@dataclass
class ModesResult:
    """frequencies: (n,) Hz ascending; shapes: (n, ndof) coordinate amplitudes
    (rad for angles, mm for slides) scaled to a largest marker x amplitude of
    1 mm; marker_shapes: marker -> (n,) x amplitude, mm; stiffness and mass
    (ndof, ndof) SI matrices; equilibrium q (ndof,) SI; coordinates: names."""

    frequencies: np.ndarray
    shapes: np.ndarray
    marker_shapes: dict
    stiffness: np.ndarray
    mass: np.ndarray
    equilibrium: np.ndarray
    coordinates: list

    def as_json(self) -> dict:
        return {"frequencies": [float(f) for f in self.frequencies], "frequency_unit": "Hz",
                "coordinates": list(self.coordinates),
                "coordinate_units": ["rad" if c.startswith("theta") else "mm" for c in self.coordinates],
                "marker_unit": "mm",
                "mode_shapes": [{"coordinates": [float(x) for x in s],
                                 "markers": {m: float(v[i]) for m, v in self.marker_shapes.items()}}
                                for i, s in enumerate(self.shapes)]}


def natural_modes(system: MastSystem, parameters: Parameters) -> ModesResult:
    """Modes about the pre-pull equilibrium of the sway test, clearance zero."""
    eq = pre_pull_equilibrium(system, parameters)
    lin, q, sw = eq.system, eq.q, eq.switches
    M, Kmat = linearize(lin, parameters, q, eq.time, sw)
    lam, vec = generalized_eigen(Kmat, M)
    if lam[0] <= 0:
        raise NoEquilibriumError(f"the equilibrium at height={system.height:g} mm, load={system.load:g} kg "
                                 f"is unstable (stiffness eigenvalue {lam[0]:.3g})")
    jac = marker_jacobian(lin, q, eq.time, sw)
    marker_amp = jac @ vec / MM                   # mm per unit modal coordinate
    scale = np.abs(marker_amp).max(axis=0)
    scale[scale == 0] = 1.0
    shapes = (vec / scale).T
    shapes[:, lin.n_rot:] /= MM
    markers = {m: marker_amp[i] / scale for i, m in enumerate(lin.markers)}
    return ModesResult(np.sqrt(lam) / (2 * np.pi), shapes, markers, Kmat, M, q, lin.coordinate_names)
