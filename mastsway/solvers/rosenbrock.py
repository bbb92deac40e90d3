"""Adaptive 4th-order Rosenbrock integrator, compiled with numba.

Kaps-Rentrop form with Shampine's coefficients (order 4, embedded order 3,
A-stable; Hairer & Wanner, *Solving ODEs II*, section IV.7).  It is linearly
implicit: one LU factorisation of ``I/(gamma h) - J`` per step, no Newton
iteration, which suits the stiff, velocity-dependent BISTOP damping of
Table 7.2 (c up to 2.06e11 N mm s/rad).  The Jacobian J and df/dt are taken
by finite differences of the right-hand side.  Steps are shortened to land on
every output time, so no interpolation error enters the output.

No compiled stiff integrator callable from numba installs here (numbalsoda
has no wheel and fails to build), hence this small one; tests check its
order of convergence on a linear problem and against scipy's Radau.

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

GAM = 0.5
A21, A31, A32 = 2.0, 48.0 / 25.0, 6.0 / 25.0
C21, C31, C32 = -8.0, 372.0 / 25.0, 12.0 / 5.0
C41, C42, C43 = -112.0 / 125.0, -54.0 / 125.0, -2.0 / 5.0
B1, B2, B3, B4 = 19.0 / 9.0, 0.5, 25.0 / 108.0, 125.0 / 108.0
E1, E2, E3, E4 = 17.0 / 54.0, 7.0 / 36.0, 0.0, 125.0 / 108.0
C1X, C2X, C3X, C4X = 0.5, -1.5, 121.0 / 50.0, 29.0 / 250.0
A2X, A3X = 1.0, 3.0 / 5.0

STATUS_OK, STATUS_MAX_STEPS, STATUS_STEP_TOO_SMALL, STATUS_NOT_FINITE = 0, 1, 2, 3


@nb.njit(cache=True)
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


@nb.njit(cache=True)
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


@nb.njit(cache=True)
def _jacobian(t, y, f0, args, scale, jac, work, tmp):
    n = y.shape[0]
    for j in range(n):
        d = 1.49e-8 * max(abs(y[j]), scale[j])
        tmp[:] = y
        tmp[j] += d
        fun(t, tmp, args, work)
        for i in range(n):
            jac[i, j] = (work[i] - f0[i]) / d


@nb.njit(cache=True)
def integrate(args, y0, t0, t_out, rtol, atol, h0, h_max, max_steps):
    """Integrate the mast state y' = f(t, y; args) from t0, reporting y at every time in t_out.

    Parameters: y0 (n,); t_out (m,) increasing, all >= t0, s; rtol; atol (n,)
    absolute tolerances per component; h0 first step (s, <= 0 picks one);
    h_max largest step (s); max_steps.
    Returns (Y (m, n), status, n_steps, n_rejected, n_fev, h_last).
    """
    n = y0.shape[0]
    m = t_out.shape[0]
    Y = np.full((m, n), np.nan)
    y = y0.copy()
    t = t0
    f0 = np.empty(n)
    fs = np.empty(n)
    dfdt = np.empty(n)
    jac = np.empty((n, n))
    lu = np.empty((n, n))
    piv = np.empty(n, dtype=np.int64)
    g1 = np.empty(n)
    g2 = np.empty(n)
    g3 = np.empty(n)
    g4 = np.empty(n)
    ys = np.empty(n)
    ynew = np.empty(n)
    work = np.empty(n)
    tmp = np.empty(n)
    scale = atol / rtol
    h = h0 if h0 > 0.0 else min(h_max, 1e-3)
    n_steps = n_rej = n_fev = 0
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
        dt = 1.49e-8 * max(1.0, abs(t))
        fun(t + dt, y, args, work)
        for i in range(n):
            dfdt[i] = (work[i] - f0[i]) / dt
        _jacobian(t, y, f0, args, scale, jac, work, tmp)
        n_fev += n + 2
        while True:
            t_target = t_out[k]
            last = False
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
            for i in range(n):
                g1[i] = f0[i] + h * C1X * dfdt[i]
            lu_solve(lu, piv, g1)
            for i in range(n):
                ys[i] = y[i] + A21 * g1[i]
            fun(t + A2X * h, ys, args, fs)
            for i in range(n):
                g2[i] = fs[i] + h * C2X * dfdt[i] + C21 * g1[i] / h
            lu_solve(lu, piv, g2)
            for i in range(n):
                ys[i] = y[i] + A31 * g1[i] + A32 * g2[i]
            fun(t + A3X * h, ys, args, fs)
            n_fev += 2
            for i in range(n):
                g3[i] = fs[i] + h * C3X * dfdt[i] + (C31 * g1[i] + C32 * g2[i]) / h
            lu_solve(lu, piv, g3)
            for i in range(n):
                g4[i] = fs[i] + h * C4X * dfdt[i] + (C41 * g1[i] + C42 * g2[i] + C43 * g3[i]) / h
            lu_solve(lu, piv, g4)
            err = 0.0
            finite = True
            for i in range(n):
                ynew[i] = y[i] + B1 * g1[i] + B2 * g2[i] + B3 * g3[i] + B4 * g4[i]
                e = E1 * g1[i] + E2 * g2[i] + E3 * g3[i] + E4 * g4[i]
                sc = atol[i] + rtol * max(abs(y[i]), abs(ynew[i]))
                err += (e / sc) ** 2
                if not math.isfinite(ynew[i]):
                    finite = False
            err = math.sqrt(err / n) if finite else 1e10
            if err <= 1.0:
                t = t_target if last else t + h
                y[:] = ynew
                n_steps += 1
                fac = 4.0 if err < 1e-8 else min(4.0, 0.9 * err ** -0.25)
                if not last:
                    h = min(h_max, h * fac)
                else:
                    h = min(h_max, max(h, h * fac))
                break
            n_rej += 1
            h *= max(0.2, 0.9 * err ** -0.25)
        if status != STATUS_OK:
            break
        while k < m and t_out[k] <= t + 1e-12 * max(1.0, abs(t)):
            Y[k] = y
            k += 1
    return Y, status, n_steps, n_rej, n_fev, h
