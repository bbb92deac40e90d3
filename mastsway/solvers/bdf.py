"""Variable-order, variable-step BDF/NDF integrator (orders 1-5), compiled with numba.

A port of scipy.integrate's ``BDF`` (``scipy/integrate/_ivp/bdf.py``), which
implements the quasi-constant step-size NDF of Shampine & Reichelt, "The
MATLAB ODE suite", SIAM J. Sci. Comput. 18 (1997) 1-22 (ode15s), with the
error estimates of Hairer, Norsett & Wanner, *Solving ODEs I*, section III.2:

* the solution is carried as the backward differences D[0..q+2] of the
  interpolating polynomial on an equally spaced grid of step h (D[0] = y_n);
  a change of step size by ``factor`` maps D with the matrices R(factor) U
  (:func:`_change_d`), so every step is a constant-step formula;
* the NDF of order q (kappa of Shampine & Reichelt's table 1; kappa = 0 at
  q = 5 is BDF5) is solved by a simplified Newton iteration with the matrix
  I - h/alpha_q J, its LU reused over steps until the step size or order
  changes; a Newton failure first refreshes the Jacobian (at the predicted
  point), then halves the step;
* the local error is error_const[q] * (y_{n+1} - y_predict); after q + 1
  steps of one size the estimates of orders q - 1, q, q + 1 pick the order
  and step that allow the longest next step;
* output times are interpolated with the polynomial of the step that covers
  them (the method's own dense output); the integration steps onto the last
  output time only.

The interface, the finite-difference Jacobian (same increments, df/dt left
out), the LU and the status codes are those of
:mod:`mastsway.solvers.rosenbrock`.  Like there, the right-hand side
(:func:`mastsway.physics.kernel.state_derivative_args`) is bound at compile
time so that the cached integrator is reused between processes;
:func:`with_rhs` binds another right-hand side (tests).
"""
from __future__ import annotations

import math
import types

import numba as nb
import numpy as np

from mastsway.physics.kernel import state_derivative_args as fun
from mastsway.solvers.rosenbrock import (STATUS_MAX_STEPS, STATUS_NOT_FINITE, STATUS_OK,
                                         STATUS_STEP_TOO_SMALL, jacobian_y_into, lu_factor, lu_solve)

__all__ = ["integrate", "with_rhs", "STATUS_OK", "STATUS_MAX_STEPS", "STATUS_STEP_TOO_SMALL",
           "STATUS_NOT_FINITE", "MAX_ORDER"]

MAX_ORDER = 5
NEWTON_MAXITER = 4           # simplified Newton iterations per attempt
MIN_FACTOR = 0.2             # step-size change bounds after an error-test failure / order selection
MAX_FACTOR = 10.0
EPS = np.finfo(np.float64).eps
# NDF coefficients (Shampine & Reichelt 1997, table 1; scipy's bdf.py): kappa[q] of order q,
# gamma[q] = sum_{j<=q} 1/j, alpha[q] = (1 - kappa[q]) gamma[q], and the constant of the
# local error kappa[q] gamma[q] + 1/(q + 1)
KAPPA = np.array([0.0, -0.1850, -1.0 / 9.0, -0.0823, -0.0415, 0.0])
GAMMA = np.concatenate((np.zeros(1), np.cumsum(1.0 / np.arange(1, MAX_ORDER + 1))))
ALPHA = (1.0 - KAPPA) * GAMMA
ERROR_CONST = KAPPA * GAMMA + 1.0 / np.arange(1, MAX_ORDER + 2)


@nb.njit(cache=True, _nrt=False)
def _compute_r(order, factor, r):
    """r[:order+1, :order+1] = the matrix that maps differences to step ``factor`` h (R of
    Shampine & Reichelt, eq. 2.5; scipy's ``compute_R``)."""
    for j in range(order + 1):
        r[0, j] = 1.0
    for i in range(1, order + 1):
        r[i, 0] = 0.0
        for j in range(1, order + 1):
            r[i, j] = r[i - 1, j] * (i - 1 - factor * j) / i


@nb.njit(cache=True, _nrt=False)
def _change_d(d, order, factor, r, u, ru, tmp):
    """Rescale the differences d[:order+1] (n columns) in place from step h to factor h.

    r, u, ru: (MAX_ORDER+1, MAX_ORDER+1) work; tmp: (MAX_ORDER+1, n) work."""
    n = d.shape[1]
    q = order + 1
    _compute_r(order, factor, r)
    _compute_r(order, 1.0, u)
    for i in range(q):
        for j in range(q):
            acc = 0.0
            for k in range(q):
                acc += r[i, k] * u[k, j]
            ru[i, j] = acc
    for j in range(q):                      # d[:q] = ru.T @ d[:q]
        for c in range(n):
            acc = 0.0
            for i in range(q):
                acc += ru[i, j] * d[i, c]
            tmp[j, c] = acc
    for j in range(q):
        for c in range(n):
            d[j, c] = tmp[j, c]


@nb.njit(cache=True, _nrt=False)
def _rms(x, factor, scale):
    """RMS norm of factor * x / scale (scipy's ``norm``)."""
    acc = 0.0
    for i in range(x.shape[0]):
        e = factor * x[i] / scale[i]
        acc += e * e
    return math.sqrt(acc / x.shape[0])


@nb.njit(cache=True, _nrt=False)
def _growth(err, k):
    """err ** (-1/k): the step factor that an error estimate err of a method whose local
    error is O(h^k) allows (inf for err = 0, 0 for err = inf)."""
    if err == 0.0:
        return math.inf
    if err == math.inf:
        return 0.0
    return err ** (-1.0 / k)


@nb.njit(cache=True, _nrt=False)
def _interpolate(tau, t, h, order, d, out):
    """The polynomial of degree ``order`` through y(t), y(t-h), ..., y(t-order h), whose
    backward differences are d[:order+1], at tau (scipy's ``BdfDenseOutput``)."""
    n = d.shape[1]
    for c in range(n):
        out[c] = d[0, c]
    p = 1.0
    for j in range(order):
        p *= (tau - (t - h * j)) / (h * (j + 1))
        for c in range(n):
            out[c] += d[j + 1, c] * p


@nb.njit(cache=True)
def integrate(args, y0, t0, t_out, rtol, atol, h0, h_max, max_steps, fixed_order=0):
    """Integrate the mast state y' = f(t, y; args) from t0, reporting y at every t_out.

    Parameters (as :func:`mastsway.solvers.rosenbrock.integrate`): y0 (n,) in the state's
    SI units; t_out (m,) increasing, all >= t0, s; rtol; atol (n,) absolute tolerances per
    component, > 0, in the units of y; h0 first step (s; <= 0: Hairer & Wanner's estimate
    for order 1, one more evaluation; the method starts at order 1, so a step carried over
    from a high-order run is too long: h0 = 0.01 s costs the free sway ~100-170 more
    evaluations than h0 = 0); h_max largest
    step (s); max_steps most accepted steps; fixed_order (tests): 0 selects the order,
    1..5 raises it to that order as soon as the step history allows and keeps it there.

    Returns (Y (m, n), status, n_steps, n_rejected, n_fev, h_last): status one of
    STATUS_* (a right-hand side that stays NaN or infinite shrinks the step until
    STATUS_STEP_TOO_SMALL, as in the Rosenbrock); n_rejected counts error-test and Newton
    failures; n_fev includes f(t0, y0), the first-step estimate (1) and the Jacobians (n
    at the start, n + 1 at each refresh); h_last the last step before it was cut to land
    on t_out[-1] (s).  Rows of Y not reached are NaN.
    """
    n = y0.shape[0]
    m = t_out.shape[0]
    nq = MAX_ORDER + 1
    Y = np.full((m, n), np.nan)
    D = np.zeros((MAX_ORDER + 3, n))        # backward differences of the interpolant, step h
    jac = np.empty((n, n))
    lu = np.empty((n, n))
    piv = np.empty(n, dtype=np.int64)
    f = np.empty(n)
    f0 = np.empty(n)
    y_pred = np.empty(n)
    y_new = np.empty(n)
    corr = np.empty(n)                      # y_new - y_pred, the Newton correction
    dy = np.empty(n)
    psi = np.empty(n)
    scale = np.empty(n)
    work = np.empty(n)
    r = np.empty((nq, nq))
    u = np.empty((nq, nq))
    ru = np.empty((nq, nq))
    dtmp = np.empty((nq, n))
    jscale = atol / rtol                    # floor of the Jacobian's increments (as rosenbrock)
    newton_tol = max(10.0 * EPS / rtol, min(0.03, rtol ** 0.5))
    max_order = MAX_ORDER if fixed_order <= 0 else min(MAX_ORDER, fixed_order)
    n_steps = n_rej = n_fev = 0
    status = STATUS_OK

    t = t0
    k = 0
    while k < m and t_out[k] <= t + 1e-14 * max(1.0, abs(t)):
        Y[k] = y0
        k += 1
    if k == m:
        return Y, status, n_steps, n_rej, n_fev, h0
    t_bound = t_out[m - 1]
    span = t_bound - t0

    fun(t0, y0, args, f0)
    n_fev += 1
    if h0 > 0.0:
        h_abs = min(h0, h_max, span)
    else:
        # first step: Hairer, Norsett & Wanner I, II.4 (scipy's select_initial_step, order 1)
        for i in range(n):
            scale[i] = atol[i] + rtol * abs(y0[i])
        d0 = _rms(y0, 1.0, scale)
        d1 = _rms(f0, 1.0, scale)
        ha = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
        ha = min(ha, span)
        for i in range(n):
            y_new[i] = y0[i] + ha * f0[i]
        fun(t0 + ha, y_new, args, f)
        n_fev += 1
        for i in range(n):
            dy[i] = f[i] - f0[i]
        d2 = _rms(dy, 1.0 / ha, scale)
        if d1 <= 1e-15 and d2 <= 1e-15:
            h1 = max(1e-6, ha * 1e-3)
        elif max(d1, d2) > 0.0:
            h1 = (0.01 / max(d1, d2)) ** 0.5
        else:
            h1 = math.nan                   # NaN rates: caught below
        h_abs = min(100.0 * ha, h1, span, h_max)
    if not (h_abs > 0.0 and h_abs < math.inf):      # NaN state or rates: let the steps fail
        h_abs = min(h_max, 1e-3, span)

    # Jacobian at the start (n evaluations; f0 = f(t0, y0) is known)
    jacobian_y_into(t0, y0, f0, args, jscale, jac, f, work)
    n_fev += n

    for i in range(n):
        D[0, i] = y0[i]
        D[1, i] = f0[i] * h_abs
    order = 1
    n_equal_steps = 0
    lu_valid = False

    while True:
        if n_steps >= max_steps:
            status = STATUS_MAX_STEPS
            break
        min_step = 10.0 * (np.nextafter(t, np.inf) - t)      # scipy's floor: 10 ulp of t
        if h_abs > h_max:
            _change_d(D, order, h_max / h_abs, r, u, ru, dtmp)
            h_abs = h_max
            n_equal_steps = 0
            lu_valid = False
        jac_current = False
        accepted = False
        t_new = t
        n_iter = 0
        error_norm = 0.0
        h_next = h_abs
        while not accepted:
            if not (h_abs >= min_step):
                status = STATUS_STEP_TOO_SMALL
                break
            h_next = h_abs
            t_new = t + h_abs
            if t_new >= t_bound - 1e-12 * max(1.0, abs(t_bound)):
                t_new = t_bound                  # the last step lands on the last output time
                _change_d(D, order, (t_new - t) / h_abs, r, u, ru, dtmp)
                n_equal_steps = 0
                lu_valid = False
            h = t_new - t
            h_abs = h

            # predictor, and psi: the history term of the NDF
            a_q = ALPHA[order]
            for i in range(n):
                yp = 0.0
                ps = 0.0
                for j in range(order + 1):
                    yp += D[j, i]
                for j in range(1, order + 1):
                    ps += GAMMA[j] * D[j, i]
                y_pred[i] = yp
                psi[i] = ps / a_q
                scale[i] = atol[i] + rtol * abs(yp)
            c = h / a_q

            converged = False
            while True:
                if not lu_valid:
                    for i in range(n):
                        for j in range(n):
                            lu[i, j] = -c * jac[i, j]
                        lu[i, i] += 1.0
                    lu_factor(lu, piv)
                    lu_valid = True
                # simplified Newton (scipy's solve_bdf_system): corr accumulates y - y_pred
                for i in range(n):
                    y_new[i] = y_pred[i]
                    corr[i] = 0.0
                dy_norm_old = -1.0
                n_iter = 0
                for it in range(NEWTON_MAXITER):
                    n_iter = it + 1
                    fun(t_new, y_new, args, f)
                    n_fev += 1
                    finite = True
                    for i in range(n):
                        if not math.isfinite(f[i]):
                            finite = False
                    if not finite:
                        break
                    for i in range(n):
                        dy[i] = c * f[i] - psi[i] - corr[i]
                    lu_solve(lu, piv, dy)
                    dy_norm = _rms(dy, 1.0, scale)
                    rate = -1.0
                    if dy_norm_old > 0.0:
                        rate = dy_norm / dy_norm_old
                        if rate >= 1.0 or rate ** (NEWTON_MAXITER - it) / (1.0 - rate) * dy_norm > newton_tol:
                            break
                    for i in range(n):
                        y_new[i] += dy[i]
                        corr[i] += dy[i]
                    if dy_norm == 0.0 or (rate >= 0.0 and rate / (1.0 - rate) * dy_norm < newton_tol):
                        converged = True
                        break
                    if not (dy_norm < math.inf):   # NaN from a NaN Jacobian: give up this attempt
                        break
                    dy_norm_old = dy_norm
                if converged or jac_current:
                    break
                # a stale Jacobian may be why: refresh it at the predicted point and retry
                fun(t_new, y_pred, args, f0)
                jacobian_y_into(t_new, y_pred, f0, args, jscale, jac, f, work)
                n_fev += n + 1
                jac_current = True
                lu_valid = False

            if not converged:
                n_rej += 1
                h_abs *= 0.5
                _change_d(D, order, 0.5, r, u, ru, dtmp)
                n_equal_steps = 0
                lu_valid = False
                continue

            for i in range(n):
                scale[i] = atol[i] + rtol * abs(y_new[i])
            error_norm = _rms(corr, ERROR_CONST[order], scale)
            if error_norm > 1.0:
                n_rej += 1
                safety = 0.9 * (2 * NEWTON_MAXITER + 1) / (2 * NEWTON_MAXITER + n_iter)
                factor = max(MIN_FACTOR, safety * _growth(error_norm, order + 1))
                h_abs *= factor
                _change_d(D, order, factor, r, u, ru, dtmp)
                n_equal_steps = 0
                # the LU of the old step is kept: the Newton iteration converged with it
            else:
                accepted = True
        if status != STATUS_OK:
            break

        # accepted: update the differences (D[order+1] held those of the previous
        # polynomial; corr = D^{order+1} y_{n+1}), as scipy's bdf.py
        n_steps += 1
        n_equal_steps += 1
        t = t_new
        for i in range(n):
            D[order + 2, i] = corr[i] - D[order + 1, i]
            D[order + 1, i] = corr[i]
        for j in range(order, -1, -1):
            for i in range(n):
                D[j, i] += D[j + 1, i]

        # output times inside (t_old, t]: the step's interpolating polynomial
        while k < m and t_out[k] <= t + 1e-12 * max(1.0, abs(t)):
            if t_out[k] >= t:
                Y[k] = D[0]
            else:
                _interpolate(t_out[k], t, h_abs, order, D, Y[k])
            k += 1
        if k == m:
            h_abs = h_next                       # the last step's size before it was cut to land
            break

        if n_equal_steps < order + 1:
            continue
        # order selection from the error estimates of orders q - 1, q, q + 1
        safety = 0.9 * (2 * NEWTON_MAXITER + 1) / (2 * NEWTON_MAXITER + n_iter)
        fac_m = _growth(_rms(D[order], ERROR_CONST[order - 1], scale), order) if order > 1 else 0.0
        fac_0 = _growth(error_norm, order + 1)
        fac_p = (_growth(_rms(D[order + 2], ERROR_CONST[order + 1], scale), order + 2)
                 if order < max_order else 0.0)
        if fixed_order > 0:
            best = fac_0
            if order < max_order:
                order += 1
        elif order > 1 and fac_m >= fac_0 and fac_m >= fac_p:     # ties as np.argmax in scipy
            best = fac_m
            order -= 1
        elif fac_p > fac_0:
            best = fac_p
            order += 1
        else:
            best = fac_0
        factor = min(MAX_FACTOR, safety * best)
        h_abs *= factor
        _change_d(D, order, factor, r, u, ru, dtmp)
        n_equal_steps = 0
        lu_valid = False

    return Y, status, n_steps, n_rej, n_fev, h_abs


def _rebound(dispatcher, names: dict):
    """A fresh (uncached) compilation of ``dispatcher``'s function with the globals ``names``
    replaced."""
    py = dispatcher.py_func
    g = {**py.__globals__, **names}
    f = types.FunctionType(py.__code__, g, py.__name__, py.__defaults__)
    f.__module__ = py.__module__
    f.__qualname__ = py.__qualname__ + "_with_rhs"
    return nb.njit(f)


def with_rhs(rhs):
    """:func:`integrate` with another compiled right-hand side ``rhs(t, y, args, out)``
    (tests: a linear system with a known solution), its Jacobian too.  Compiled on the first
    call, not cached."""
    return _rebound(integrate, {"fun": rhs, "jacobian_y_into": _rebound(jacobian_y_into, {"fun": rhs})})
