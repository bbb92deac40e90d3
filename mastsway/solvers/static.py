"""Static equilibrium with Adams SIMULATE/STATIC semantics.

Time is frozen, velocities are zero and the motions stay at their current
values; the free coordinates are moved until the generalised forces vanish.
Damped Newton with a finite-difference tangent.  Inside a clearance dead zone
(|theta| <= theta_c) the torsion element has no stiffness and gravity's
geometric stiffness is destabilising, so there the tangent borrows a contact
stiffness (:func:`dead_zone_stiffness`): Newton then steps to the contact side
the residual points to instead of towards the unstable upright state.
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from mastsway.physics.kernel import free_mask, motion_values, static_residual, theta_c
from mastsway.solvers.rosenbrock import lu_factor, lu_solve

STATIC_OK, STATIC_NO_CONVERGENCE, STATIC_TIPS_OVER, STATIC_SINGULAR = 0, 1, 2, 3
MAX_ANGLE = 0.3  # rad: beyond this the mast has fallen over, not swayed
MAX_DANGLE = 0.02  # rad per Newton step
MAX_DSLIDE = 0.1  # m per Newton step


@nb.njit(cache=True)
def stiffness(t, q, km, par, sw, h):
    """Tangent stiffness K = -dG/dq (ndof, ndof) by central differences of step h."""
    n = km.ndof
    K = np.empty((n, n))
    for k in range(n):
        qp = q.copy()
        qm = q.copy()
        qp[k] += h
        qm[k] -= h
        gp = static_residual(t, qp, km, par, sw)
        gm = static_residual(t, qm, km, par, sw)
        for i in range(n):
            K[i, k] = -(gp[i] - gm[i]) / (2.0 * h)
    return K


@nb.njit(cache=True)
def dead_zone_stiffness(theta, g, tc, kappa):
    """Tangent stiffness (N m/rad) a joint inside its clearance dead zone borrows.

    Secant to the contact equilibrium on the side the residual g (N m) points to:
    dtheta = +-tc - theta + g / kappa, so that one Newton step crosses the dead zone
    however stiff the contact; kappa itself (N m/rad) when g = 0.  (Borrowing kappa
    alone moves a stiff joint by g / kappa, far less than the clearance: the
    residual does not fall and the line search gives up.)
    """
    need = (tc if g > 0.0 else -tc) - theta + g / kappa
    if g == 0.0 or abs(need) < 1e-15:
        return kappa
    return abs(g) / abs(need)


@nb.njit(cache=True)
def _norm(g, free):
    s = 0.0
    for i in range(g.shape[0]):
        if free[i]:
            s += g[i] * g[i]
    return math.sqrt(s)


@nb.njit(cache=True)
def solve_static(t, q0, km, par, sw, tol, max_iter):
    """Equilibrium coordinates near q0 at time t.

    tol: residual tolerance relative to the weight moment of the mast
    (sum m |g| * 1 m).  Returns (q, status, iterations, residual N or N m); status
    STATIC_OK, STATIC_NO_CONVERGENCE, STATIC_TIPS_OVER (an angle beyond MAX_ANGLE) or
    STATIC_SINGULAR (a Newton matrix without a pivot: a coordinate nothing holds there,
    e.g. the forks on a slack chain).
    """
    free = free_mask(km, sw)
    n_rot = km.n_rot
    idx = np.nonzero(free)[0]
    n = idx.shape[0]
    scale = 0.0
    for b in range(km.b_mass.shape[0]):
        scale += km.b_mass[b] * math.hypot(km.gravity[0], km.gravity[1])
    q = q0.copy()
    for k in range(km.ndof):
        if not free[k]:
            q[k] = 0.0
    g = static_residual(t, q, km, par, sw)
    res = _norm(g, free)
    it = 0
    while it < max_iter:
        if res <= tol * scale:
            return q, 0, it, res
        it += 1
        K = stiffness(t, q, km, par, sw, 1e-7)
        tc = theta_c(km, motion_values(t, km, sw))
        Kf = np.empty((n, n))
        gf = np.empty(n)
        for a in range(n):
            gf[a] = g[idx[a]]
            for b in range(n):
                Kf[a, b] = K[idx[a], idx[b]]
            j = idx[a]
            if j < n_rot and abs(q[j]) <= tc[j] * (1.0 + 1e-9):
                Kf[a, a] += dead_zone_stiffness(q[j], g[j], tc[j], par[j])
        piv = np.empty(n, dtype=np.int64)
        lu_factor(Kf, piv)
        for a in range(n):
            if Kf[a, a] == 0.0 or not math.isfinite(Kf[a, a]):
                return q, STATIC_SINGULAR, it, res
        dq = gf.copy()
        lu_solve(Kf, piv, dq)
        # trust region: a Newton step never moves an angle by more than
        # MAX_DANGLE or a slide by more than MAX_DSLIDE (keeps the chains on
        # the right side of their pulleys when starting far away)
        lam = 1.0
        for a in range(n):
            cap = MAX_DANGLE if idx[a] < n_rot else MAX_DSLIDE
            if abs(dq[a]) * lam > cap:
                lam = cap / abs(dq[a])
        accepted = False
        for _ in range(40):
            trial = q.copy()
            for a in range(n):
                trial[idx[a]] += lam * dq[a]
            gt = static_residual(t, trial, km, par, sw)
            rt = _norm(gt, free)
            if rt < res or rt <= tol * scale:
                q, g, res = trial, gt, rt
                accepted = True
                break
            lam *= 0.5
        for j in range(n_rot):
            if abs(q[j]) > MAX_ANGLE:
                return q, 2, it, res
        if not accepted:
            step = 0.0
            for a in range(n):
                step = max(step, abs(dq[a]))
            if step < 1e-12:
                return q, 0, it, res
            return q, 1, it, res
    return q, (0 if res <= tol * scale else 1), it, res
