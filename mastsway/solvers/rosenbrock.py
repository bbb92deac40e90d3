"""Adaptive Rosenbrock integrators, compiled with numba: ROS34PW2 and RODAS4.

Both are linearly implicit: one LU factorisation of ``I/(gamma h) - J`` per
step (reused while h and J stay the same), no Newton iteration, which suits
the stiff, velocity-dependent BISTOP damping of Table 7.2 (c up to 2.06e11
N mm s/rad).

* :func:`integrate`, ROS34PW2 (Rang & Angermann 2005): 4 stages, order 3 with
  an embedded order-2 error estimate, L-stable and stiffly accurate.  Being a
  *W*-method it keeps its order with an approximate Jacobian, so the
  finite-difference Jacobian (and df/dt) is reused over several steps and
  refreshed after a rejected step; this is what makes a step cost ~4
  right-hand sides instead of ~14.  It has no dense output of its order, so
  steps are shortened to land on every output time and no interpolation error
  enters the output.
* :func:`integrate_rodas`, RODAS4 (Hairer & Wanner, *Solving ODEs II*,
  section VI.4, their code ``rodas.f``): 6 stages, order 4 with an embedded
  order-3 estimate, L-stable and stiffly accurate, with a continuous order-3
  dense output.  Steps are not shortened for the output (only the last one,
  to end on the last output time); the output is interpolated.  It is no
  W-method: a stale Jacobian costs accuracy of the stages (not of the error
  estimate, which still controls the step), so it is refreshed just as often.
  A fit uses it only when asked (``[solver].fit_method = "rodas"``): with
  steps of up to 20 ms (``fit_max_step``) it is 1.4 times as fast as ROS34PW2
  on the loaded 11 m mast at the same 0.02 mm sway accuracy, but its error
  varies more from one parameter set to the next, and the demo campaign's fits
  then miss their generating parameters twice as often (8 of 36 intervals
  instead of 4); with the Rosenbrock's 10 ms steps it gains nothing.

The stages are written in Hairer & Wanner's transformed variables
u = Gamma k (section IV.7), the form rodas.f is published in:
A = alpha Gamma^-1, C = diag(1/gamma) - Gamma^-1, m = b Gamma^-1,
e = (b - b_hat) Gamma^-1.  One compiled loop (:func:`_integrate`) runs either
method from its table.

No compiled stiff integrator callable from numba installs here (numbalsoda
has no wheel and fails to build), hence these small ones; tests check their
orders (ROS34PW2 also with exact and zero Jacobians), RODAS4's dense output,
and compare both with scipy's Radau.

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

# ROS34PW2 in the standard form (alpha, Gamma, b, b_hat), transformed below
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
NO_DENSE = np.zeros((2, 0))                # ROS34PW2: no dense output (steps land on outputs)
ORDER = 3

# RODAS4 as rodas.f gives it, already transformed: a_ij, c_ij, gamma, the stage times c_i
# and df/dt weights d_i, the solution y + sum_j a_5j u_j + u_5 + u_6 (stiffly accurate: the
# sixth stage's argument plus u_6), u_6 the error estimate, and the dense output rows d2, d3
_R_A = (1.544, 0.9466785280815826, 0.2557011698983284, 3.314825187068521, 2.896124015972201,
        0.9986419139977817, 1.221224509226641, 6.019134481288629, 12.53708332932087,
        -0.6878860361058950)
_R_C = (-5.6688, -2.430093356833875, -0.2063599157091915, -0.1073529058151375, -9.594562251023355,
        -20.47028614809616, 7.496443313967647, -10.24680431464352, -33.99990352819905,
        11.70890893206160, 8.083246795921522, -7.981132988064893, -31.52159432874371,
        16.31930543123136, -6.058818238834054)


def _lower(values, n: int, extra=()) -> np.ndarray:
    """An (n, n) strictly lower triangular matrix filled row by row from ``values``,
    then ``extra`` rows (row index, values)."""
    out = np.zeros((n, n))
    rows, cols = np.tril_indices(n, -1)
    k = len(values)
    out[rows[:k], cols[:k]] = values
    for i, row in extra:
        out[i, :len(row)] = row
    return out


RODAS_GAM = 0.25
RODAS_A = _lower(_R_A, 6, [(5, (*_R_A[6:], 1.0))])
RODAS_C = _lower(_R_C, 6)
RODAS_M = np.array([*_R_A[6:], 1.0, 1.0])
RODAS_E = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
RODAS_NODE = np.array([0.0, 0.386, 0.21, 0.63, 1.0, 1.0])
RODAS_G = np.array([0.25, -0.1043, 0.1035, -0.03620000000000023, 0.0, 0.0])
RODAS_DENSE = np.array([[10.12623508344586, -7.487995877610167, -34.80091861555747, -7.992771707568823,
                         1.025137723295662, 0.0],
                        [-0.6762803392801253, 6.087714651680015, 16.43084320892478, 24.76722511418386,
                         -6.594389125716872, 0.0]])
RODAS_ORDER = 4

JAC_MAX_AGE = 40                           # accepted steps before ROS34PW2's Jacobian is refreshed
RODAS_JAC_MAX_AGE = 20                     # RODAS4's (no W-method: a stale J costs its stages accuracy)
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
    """Integrate the mast state y' = f(t, y; args) from t0 with ROS34PW2, reporting y at
    every t_out (steps land on them).

    Parameters: y0 (n,); t_out (m,) increasing, all >= t0, s; rtol; atol (n,)
    absolute tolerances per component; h0 first step (s, <= 0 picks one);
    h_max largest step (s); max_steps; exact_jacobian: refresh J every step
    (for tests); zero_jacobian: use J = 0 (tests the W-property).
    Returns (Y (m, n), status, n_steps, n_rejected, n_fev, h_last).

    The order and the flags reach the step loop as run-time values (``int(...)``,
    ``bool(...)``): an omitted flag or a global is a compile-time constant to numba,
    and each constant would compile the step loop again (~10 s on 2 cores), for
    RODAS4 and for the tests that set a flag.
    """
    return _integrate(A_T, C_T, M_T, E_T, C_NODE, G_NODE, NO_DENSE, GAM, int(ORDER), int(JAC_MAX_AGE), args,
                      y0, t0, t_out, rtol, atol, h0, h_max, max_steps, bool(exact_jacobian),
                      bool(zero_jacobian))


@nb.njit(cache=True)
def integrate_rodas(args, y0, t0, t_out, rtol, atol, h0, h_max, max_steps, exact_jacobian=False):
    """:func:`integrate` with RODAS4 and its dense output: steps do not land on the
    outputs (but for the last), which are interpolated (order 3).  The order and the
    flags go in as run-time values, as there: one compiled step loop serves both."""
    return _integrate(RODAS_A, RODAS_C, RODAS_M, RODAS_E, RODAS_NODE, RODAS_G, RODAS_DENSE, RODAS_GAM,
                      int(RODAS_ORDER), int(RODAS_JAC_MAX_AGE), args, y0, t0, t_out, rtol, atol, h0, h_max,
                      max_steps, bool(exact_jacobian), bool(False))


@nb.njit(cache=True, _nrt=False)
def _dense_into(y, ynew, u, dense, t, h, t_out, k, t_new, Y, c3, c4):
    """Interpolate the outputs t_out[k:] before t_new within the step (t, t + h) into Y
    (rodas.f's CONTRO: y + s (dy + (1 - s) (c3 + s c4)), s = (t_out - t) / h); returns
    the index of the first output not filled."""
    n = y.shape[0]
    for i in range(n):
        a = 0.0
        b = 0.0
        for s in range(dense.shape[1]):
            a += dense[0, s] * u[s, i]
            b += dense[1, s] * u[s, i]
        c3[i] = a
        c4[i] = b
    m = t_out.shape[0]
    while k < m and t_out[k] < t_new - 1e-12 * max(1.0, abs(t_new)):
        th = (t_out[k] - t) / h
        for i in range(n):
            Y[k, i] = y[i] + th * ((ynew[i] - y[i]) + (1.0 - th) * (c3[i] + th * c4[i]))
        k += 1
    return k


@nb.njit(cache=True)
def _integrate(a_t, c_t, m_t, e_t, c_node, g_node, dense, gam, order, jac_max_age,
               args, y0, t0, t_out, rtol, atol, h0, h_max, max_steps, exact_jacobian, zero_jacobian):
    """The step loop of both methods, from their tables (transformed variables, see the
    module docstring); a method with dense-output rows (``dense`` (2, stages)) interpolates
    the outputs, one without (2, 0) lands on every output; the Jacobian is refreshed after
    ``jac_max_age`` accepted steps (and after a rejection, see JAC_STALE_AGE)."""
    n = y0.shape[0]
    m = t_out.shape[0]
    nstage = a_t.shape[0]
    interpolate = dense.shape[1] > 0
    Y = np.full((m, n), np.nan)
    y = y0.copy()
    t = t0
    f0 = np.empty(n)
    fs = np.empty(n)
    dfdt = np.zeros(n)
    jac = np.zeros((n, n))
    lu = np.empty((n, n))
    piv = np.empty(n, dtype=np.int64)
    u = np.empty((nstage, n))
    ys = np.empty(n)
    ynew = np.empty(n)
    work = np.empty(n)
    tmp = np.empty(n)
    c3 = np.empty(n)
    c4 = np.empty(n)
    scale = atol / rtol
    h = h0 if h0 > 0.0 else min(h_max, 1e-3)
    n_steps = n_rej = n_fev = 0
    jac_age = jac_max_age
    h_lu = -1.0          # the step the LU factors are of (-1: none, or J changed since)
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
        if (jac_age >= jac_max_age or exact_jacobian) and not zero_jacobian:
            _jacobian(t, y, f0, args, scale, jac, dfdt, work, tmp)
            n_fev += n + 1
            jac_age = 0
            h_lu = -1.0
        rejected = False
        while True:
            t_target = t_out[m - 1] if interpolate else t_out[k]
            last = False
            h_want = h
            if t + h >= t_target - 1e-12 * max(1.0, abs(t_target)):
                h = t_target - t
                last = True
            if h < 1e-14 * max(1.0, abs(t)):
                status = STATUS_STEP_TOO_SMALL
                break
            if abs(h - h_lu) > 1e-12 * h:    # (a step cut to land on an output by rounding keeps them)
                for i in range(n):
                    for j in range(n):
                        lu[i, j] = -jac[i, j]
                    lu[i, i] += 1.0 / (gam * h)
                lu_factor(lu, piv)
                h_lu = h
            for s in range(nstage):
                if s == 0:
                    fs[:] = f0
                else:
                    for i in range(n):
                        acc = y[i]
                        for j in range(s):
                            acc += a_t[s, j] * u[j, i]
                        ys[i] = acc
                    fun(t + c_node[s] * h, ys, args, fs)
                    n_fev += 1
                for i in range(n):
                    acc = fs[i] + g_node[s] * h * dfdt[i]
                    for j in range(s):
                        acc += c_t[s, j] / h * u[j, i]
                    u[s, i] = acc
                lu_solve(lu, piv, u[s])
            err = 0.0
            finite = True
            for i in range(n):
                acc = y[i]
                e = 0.0
                for s in range(nstage):
                    acc += m_t[s] * u[s, i]
                    e += e_t[s] * u[s, i]
                ynew[i] = acc
                sc = atol[i] + rtol * max(abs(y[i]), abs(acc))
                err += (e / sc) ** 2
                if not math.isfinite(acc):
                    finite = False
            err = math.sqrt(err / n) if finite else 1e10
            # step factor, bounded to [0.2, 6]; Hairer & Wanner's RODAS controller
            fac = min(6.0, max(0.2, 0.9 * max(err, 1e-10) ** (-1.0 / order)))
            if err <= 1.0:
                if h_acc > 0.0:
                    gus = h_acc / h * (max(err, 1e-10) ** 2 / err_acc) ** (1.0 / order) / 0.9
                    fac = min(fac, min(6.0, max(0.2, 1.0 / gus)))
                if rejected:
                    fac = min(1.0, fac)          # no growth right after a rejection
                h_acc = h
                err_acc = max(1e-2, err)
                t_new = t_target if last else t + h
                if interpolate:
                    k = _dense_into(y, ynew, u, dense, t, h, t_out, k, t_new, Y, c3, c4)
                t = t_new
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
                h_lu = -1.0
        if status != STATUS_OK:
            break
        while k < m and t_out[k] <= t + 1e-12 * max(1.0, abs(t)):
            Y[k] = y
            k += 1
    return Y, status, n_steps, n_rej, n_fev, h
