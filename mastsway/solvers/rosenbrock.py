"""Adaptive Rosenbrock-W integrator ROS34PW2, compiled with numba.

ROS34PW2 (Rang & Angermann 2005): 4 stages, order 3 with an embedded order-2
error estimate, L-stable and stiffly accurate.  It is linearly implicit: one
LU factorisation of ``I/(gamma h) - J`` per step, no Newton iteration, which
suits the stiff, velocity-dependent BISTOP damping of Table 7.2 (c up to
2.06e11 N mm s/rad).  Being a *W*-method it keeps its order with an
approximate Jacobian, so the finite-difference Jacobian (and df/dt) is
reused over several steps and refreshed after a rejected step; this is what
makes a step cost ~4 right-hand sides instead of ~14.  Steps are shortened to
land on every output time, so no interpolation error enters the output.

The stages are written in Hairer & Wanner's transformed variables
u = Gamma k (*Solving ODEs II*, section IV.7): A = alpha Gamma^-1,
C = diag(1/gamma) - Gamma^-1, m = b Gamma^-1, e = (b - b_hat) Gamma^-1.

No compiled stiff integrator callable from numba installs here (numbalsoda
has no wheel and fails to build), hence this small one; tests check its
order with exact and with zero Jacobians and compare it with scipy's Radau.

The right-hand side is the mast's first-order state equation
(:func:`mastsway.physics.kernel.state_derivative_args`), bound at compile
time: numba caches a function that receives another compiled function as an
argument only within one process, so passing it in would recompile the
integrator at every start (seconds).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from mastsway.physics.kernel import state_derivative_args as fun

NSTAGE = 4
GAM = 4.3586652150845900e-01
_ALPHA = np.array([[0.0, 0.0, 0.0, 0.0],
                   [8.7173304301691801e-01, 0.0, 0.0, 0.0],
                   [8.4457060015369423e-01, -1.1299064236484185e-01, 0.0, 0.0],
                   [0.0, 0.0, 1.0, 0.0]])
_GAMMA = np.array([[GAM, 0.0, 0.0, 0.0],
                   [-8.7173304301691801e-01, GAM, 0.0, 0.0],
                   [-9.0338057013044082e-01, 5.4180672388095326e-02, GAM, 0.0],
                   [2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01, GAM]])
_B = np.array([2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00, GAM])
_BHAT = np.array([3.7810903145819369e-01, -9.6042292212423178e-02, 0.5, 2.1793326075422950e-01])
_GINV = np.linalg.inv(_GAMMA)
A_T = _ALPHA @ _GINV                       # stage arguments in u
C_T = np.diag(1.0 / np.diag(_GAMMA)) - _GINV   # stage couplings in u
M_T = _B @ _GINV                           # solution weights in u
E_T = (_B - _BHAT) @ _GINV                 # error weights in u
C_NODE = _ALPHA.sum(axis=1)                # stage times
G_NODE = _GAMMA.sum(axis=1)                # df/dt weights
ORDER = 3
JAC_MAX_AGE = 20                           # accepted steps before the Jacobian is refreshed
JAC_STALE_AGE = 3                          # a rejected step refreshes a Jacobian at least this old

STATUS_OK, STATUS_MAX_STEPS, STATUS_STEP_TOO_SMALL, STATUS_NOT_FINITE = 0, 1, 2, 3


@nb.njit(cache=True, _nrt=False)
def lu_factor(a, piv):
    """In-place LU with partial pivoting of a small dense matrix."""
    n = a.shape[0]
    for k in range(n):
        p = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                a[k, j], a[p, j] = a[p, j], a[k, j]
        if a[k, k] == 0.0:
            continue
        for i in range(k + 1, n):
            a[i, k] /= a[k, k]
            for j in range(k + 1, n):
                a[i, j] -= a[i, k] * a[k, j]


@nb.njit(cache=True, _nrt=False)
def lu_solve(lu, piv, b):
    """Solve with the factors of :func:`lu_factor`; b is overwritten."""
    n = lu.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            b[k], b[p] = b[p], b[k]
    for i in range(n):
        for j in range(i):
            b[i] -= lu[i, j] * b[j]
    for i in range(n - 1, -1, -1):
        for j in range(i + 1, n):
            b[i] -= lu[i, j] * b[j]
        b[i] /= lu[i, i]


@nb.njit(cache=True, _nrt=False)
def jacobian_y_into(t, y, f0, args, scale, jac, work, tmp):
    """Forward-difference df/dy into jac (f0 = f(t, y)): n right-hand sides, each component
    stepped by 1.49e-8 max(|y_j|, scale_j); work and tmp are scratch (n,)."""
    n = y.shape[0]
    for j in range(n):
        d = 1.49e-8 * max(abs(y[j]), scale[j])
        for i in range(n):
            tmp[i] = y[i]
        tmp[j] += d
        fun(t, tmp, args, work)
        for i in range(n):
            jac[i, j] = (work[i] - f0[i]) / d


@nb.njit(cache=True, _nrt=False)
def _jacobian(t, y, f0, args, scale, jac, dfdt, work, tmp):
    """Forward-difference df/dy into jac and df/dt into dfdt (f0 = f(t, y))."""
    n = y.shape[0]
    dt = 1.49e-8 * max(1.0, abs(t))
    fun(t + dt, y, args, work)
    for i in range(n):
        dfdt[i] = (work[i] - f0[i]) / dt
    jacobian_y_into(t, y, f0, args, scale, jac, work, tmp)


@nb.njit(cache=True)
def integrate(args, y0, t0, t_out, rtol, atol, h0, h_max, max_steps, exact_jacobian=False,
              zero_jacobian=False):
    """Integrate the mast state y' = f(t, y; args) from t0, reporting y at every t_out.

    Parameters: y0 (n,); t_out (m,) increasing, all >= t0, s; rtol; atol (n,)
    absolute tolerances per component; h0 first step (s, <= 0 picks one);
    h_max largest step (s); max_steps; exact_jacobian: refresh J every step
    (for tests); zero_jacobian: use J = 0 (tests the W-property).
    Returns (Y (m, n), status, n_steps, n_rejected, n_fev, h_last).
    """
    n = y0.shape[0]
    m = t_out.shape[0]
    Y = np.full((m, n), np.nan)
    y = y0.copy()
    t = t0
    f0 = np.empty(n)
    fs = np.empty(n)
    dfdt = np.zeros(n)
    jac = np.zeros((n, n))
    lu = np.empty((n, n))
    piv = np.empty(n, dtype=np.int64)
    u = np.empty((NSTAGE, n))
    ys = np.empty(n)
    ynew = np.empty(n)
    work = np.empty(n)
    tmp = np.empty(n)
    scale = atol / rtol
    h = h0 if h0 > 0.0 else min(h_max, 1e-3)
    n_steps = n_rej = n_fev = 0
    jac_age = JAC_MAX_AGE
    h_acc = 0.0          # last accepted step and its error (Gustafsson's predictive controller)
    err_acc = 1.0
    status = STATUS_OK
    k = 0
    while k < m and t_out[k] <= t + 1e-14 * max(1.0, abs(t)):
        Y[k] = y
        k += 1
    while k < m:
        if n_steps >= max_steps:
            status = STATUS_MAX_STEPS
            break
        fun(t, y, args, f0)
        n_fev += 1
        if (jac_age >= JAC_MAX_AGE or exact_jacobian) and not zero_jacobian:
            _jacobian(t, y, f0, args, scale, jac, dfdt, work, tmp)
            n_fev += n + 1
            jac_age = 0
        rejected = False
        while True:
            t_target = t_out[k]
            last = False
            h_want = h
            if t + h >= t_target - 1e-12 * max(1.0, abs(t_target)):
                h = t_target - t
                last = True
            if h < 1e-14 * max(1.0, abs(t)):
                status = STATUS_STEP_TOO_SMALL
                break
            for i in range(n):
                for j in range(n):
                    lu[i, j] = -jac[i, j]
                lu[i, i] += 1.0 / (GAM * h)
            lu_factor(lu, piv)
            for s in range(NSTAGE):
                if s == 0:
                    fs[:] = f0
                else:
                    for i in range(n):
                        acc = y[i]
                        for j in range(s):
                            acc += A_T[s, j] * u[j, i]
                        ys[i] = acc
                    fun(t + C_NODE[s] * h, ys, args, fs)
                    n_fev += 1
                for i in range(n):
                    acc = fs[i] + G_NODE[s] * h * dfdt[i]
                    for j in range(s):
                        acc += C_T[s, j] / h * u[j, i]
                    u[s, i] = acc
                lu_solve(lu, piv, u[s])
            err = 0.0
            finite = True
            for i in range(n):
                acc = y[i]
                e = 0.0
                for s in range(NSTAGE):
                    acc += M_T[s] * u[s, i]
                    e += E_T[s] * u[s, i]
                ynew[i] = acc
                sc = atol[i] + rtol * max(abs(y[i]), abs(acc))
                err += (e / sc) ** 2
                if not math.isfinite(acc):
                    finite = False
            err = math.sqrt(err / n) if finite else 1e10
            # step factor, bounded to [0.2, 6]; Hairer & Wanner's RODAS controller
            fac = min(6.0, max(0.2, 0.9 * max(err, 1e-10) ** (-1.0 / ORDER)))
            if err <= 1.0:
                if h_acc > 0.0:
                    gus = h_acc / h * (max(err, 1e-10) ** 2 / err_acc) ** (1.0 / ORDER) / 0.9
                    fac = min(fac, min(6.0, max(0.2, 1.0 / gus)))
                if rejected:
                    fac = min(1.0, fac)          # no growth right after a rejection
                h_acc = h
                err_acc = max(1e-2, err)
                t = t_target if last else t + h
                y[:] = ynew
                n_steps += 1
                jac_age += 1
                h = min(h_max, h * fac)
                if last and not rejected:
                    h = min(h_max, max(h, h_want))   # a step cut short for output keeps its size
                break
            n_rej += 1
            rejected = True
            h *= fac
            if jac_age >= JAC_STALE_AGE and not zero_jacobian:
                # a stale Jacobian may be why: refresh it before retrying
                _jacobian(t, y, f0, args, scale, jac, dfdt, work, tmp)
                n_fev += n + 1
                jac_age = 0
        if status != STATUS_OK:
            break
        while k < m and t_out[k] <= t + 1e-12 * max(1.0, abs(t)):
            Y[k] = y
            k += 1
    return Y, status, n_steps, n_rej, n_fev, h
