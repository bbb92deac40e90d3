"""Linear analysis: natural frequencies and mode shapes about an equilibrium.

The stiffness matrix is the finite-difference tangent of the *full*
generalised forces at the equilibrium, so the geometric stiffness of gravity
and of the chain preload is in it (leaving it out overestimates the first,
gravity-softened sway mode).  Clearance is set to zero first (theta_c = 0 on
every joint), which makes the BISTOP elements linear springs.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from mastsway.errors import NoEquilibriumError
from mastsway.model.loader import copy_model
from mastsway.model.parameters import Parameters
from mastsway.model.system import MM, MastSystem, build_system
from mastsway.physics import kernel as K
from mastsway.solvers.static import stiffness

COORDINATES = ("theta1", "theta2", "theta3", "theta4", "s4")


@dataclass
class ModesResult:
    """frequencies: (n,) Hz ascending; shapes: (n, 5) coordinate amplitudes
    (rad, rad, rad, rad, mm) scaled to a largest marker x amplitude of 1 mm;
    marker_shapes: marker -> (n,) x amplitude, mm; stiffness (5,5) SI and
    mass (5,5) SI matrices; equilibrium q (5,) SI."""

    frequencies: np.ndarray
    shapes: np.ndarray
    marker_shapes: dict
    stiffness: np.ndarray
    mass: np.ndarray
    equilibrium: np.ndarray

    def as_json(self) -> dict:
        return {"frequencies": [float(f) for f in self.frequencies],
                "coordinates": list(COORDINATES),
                "mode_shapes": [{"coordinates": [float(x) for x in s],
                                 "markers": {m: float(v[i]) for m, v in self.marker_shapes.items()}}
                                for i, s in enumerate(self.shapes)]}


def without_clearance(system: MastSystem) -> MastSystem:
    """The same configuration with alpha = 0 and theta_c = 0 on j1, j4."""
    model = copy_model(system.model)
    clr = model.data["clearance"]
    clr["alpha"] = 0.0
    clr["theta_c_j1"] = 0.0
    clr["theta_c_j4"] = 0.0
    return build_system(model, system.height, system.load)


def marker_jacobian(system: MastSystem, q: np.ndarray, t: float, sw: np.ndarray, h: float = 1e-7) -> np.ndarray:
    """d(marker x)/dq, (n_markers, 5), m per SI coordinate (central differences)."""
    rows = np.array(list(system.markers.values()))
    slides = K.motion_values(t, system.km, sw)
    jac = np.empty((rows.size, K.NDOF))
    for k in range(K.NDOF):
        qp, qm = q.copy(), q.copy()
        qp[k] += h
        qm[k] -= h
        jac[:, k] = (K.point_positions(qp, slides, system.km)[rows, 0]
                     - K.point_positions(qm, slides, system.km)[rows, 0]) / (2 * h)
    return jac


def linearize(system: MastSystem, parameters: Parameters, q: np.ndarray, t: float, sw: np.ndarray):
    """(M, K) at rest at coordinates q, time t, SI; K includes geometric stiffness."""
    par = parameters.si()
    Kt = stiffness(t, q, system.km, par, sw, 1e-7)
    M = np.empty((K.NDOF, K.NDOF))
    rhs = np.empty(K.NDOF)
    K.mass_and_forces(t, q, np.zeros(K.NDOF), system.km, par, sw, M, rhs)
    return M, 0.5 * (Kt + Kt.T)


@dataclass
class Equilibrium:
    """The pre-pull equilibrium of the sway test, clearance zero: the clearance-free
    system, coordinates q (SI), script time (s, locks just released) and switches (pull off)."""

    system: MastSystem
    q: np.ndarray
    time: float
    switches: np.ndarray


def pre_pull_equilibrium(system: MastSystem, parameters: Parameters) -> Equilibrium:
    """Clearance set to zero, the sway test's equilibrium before the pull re-solved."""
    from mastsway.simulation.sway_test import SwayTest

    lin = without_clearance(system)
    test = SwayTest(lin)
    pre, _ = test.equilibria(parameters)
    sw = test.switches
    sw[K.SW_PULL] = 0.0
    return Equilibrium(lin, pre[:K.NDOF], test.t_unlock, sw)


def natural_modes(system: MastSystem, parameters: Parameters) -> ModesResult:
    """Modes about the pre-pull equilibrium of the sway test, clearance zero."""
    eq = pre_pull_equilibrium(system, parameters)
    lin, q, sw = eq.system, eq.q, eq.switches
    M, Kmat = linearize(lin, parameters, q, eq.time, sw)
    lam, vec = scipy.linalg.eigh(Kmat, M)
    if lam[0] <= 0:
        raise NoEquilibriumError(f"the equilibrium at height={system.height:g} mm, load={system.load:g} kg "
                                 f"is unstable (stiffness eigenvalue {lam[0]:.3g})")
    jac = marker_jacobian(lin, q, eq.time, sw)
    marker_amp = jac @ vec / MM                   # mm per unit modal coordinate
    scale = np.abs(marker_amp).max(axis=0)
    scale[scale == 0] = 1.0
    shapes = (vec / scale).T
    shapes[:, 4] /= MM
    markers = {m: marker_amp[i] / scale for i, m in enumerate(lin.markers)}
    return ModesResult(np.sqrt(lam) / (2 * np.pi), shapes, markers, Kmat, M, q)
