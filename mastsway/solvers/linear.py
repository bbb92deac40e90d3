"""Linear analysis about an equilibrium: mass and tangent stiffness, marker sensitivities.

The stiffness matrix is the finite-difference tangent of the *full*
generalised forces at the equilibrium, so the geometric stiffness of gravity
and of the chain preload is in it (leaving it out overestimates the first,
gravity-softened sway mode).  The modes of the sway test are in
:mod:`mastsway.simulation.modes`.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg

from mastsway.model.parameters import Parameters
from mastsway.model.system import MastSystem
from mastsway.physics import kernel as K
from mastsway.solvers.static import stiffness


def marker_jacobian(system: MastSystem, q: np.ndarray, t: float, sw: np.ndarray, h: float = 1e-7) -> np.ndarray:
    """d(marker x)/dq, (n_markers, ndof), m per SI coordinate (central differences)."""
    rows = np.array(list(system.markers.values()))
    slides = K.motion_values(t, system.km, sw)
    jac = np.empty((rows.size, system.ndof))
    for k in range(system.ndof):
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
    M = np.empty((system.ndof, system.ndof))
    rhs = np.empty(system.ndof)
    K.mass_and_forces(t, q, np.zeros(system.ndof), system.km, par, sw, M, rhs)
    return M, 0.5 * (Kt + Kt.T)


def generalized_eigen(stiff: np.ndarray, mass: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lambda ascending, mass-normalised vectors) of K phi = lambda M phi; lambda = omega^2 (rad/s)^2."""
    return scipy.linalg.eigh(stiff, mass)
