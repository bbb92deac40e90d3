"""MSC Adams/SimXpert run-time functions STEP, STEP5 and BISTOP.

Definitions as in the Adams function reference (thesis appendix A and
eq. 4.1).  ``STEP``, ``STEP5`` and ``BISTOP`` are numpy ufuncs (compiled with
numba): they take scalars or arrays and broadcast.  The ``*_scalar`` versions
are the same functions for use inside other compiled kernels.

The ufuncs are built on first use (module ``__getattr__``): building a numba
ufunc, even from numba's cache, costs 0.2-0.5 s at import, and the simulator's
kernels only need the scalar versions, which compile lazily like every
``njit`` function.
"""
from __future__ import annotations

import numba as nb

_SIGS = ["f8(f8, f8, f8, f8, f8)"]


@nb.njit(cache=True, inline="always")
def step_scalar(x, x0, h0, x1, h1):
    """Adams STEP: cubic from (x0, h0) to (x1, h1), C1 continuous.

    ``h0 + (h1 - h0) * D**2 * (3 - 2 D)`` with ``D = (x - x0)/(x1 - x0)``;
    h0 for x <= x0, h1 for x >= x1.
    """
    if x <= x0:
        return h0
    if x >= x1:
        return h1
    d = (x - x0) / (x1 - x0)
    return h0 + (h1 - h0) * d * d * (3.0 - 2.0 * d)


@nb.njit(cache=True, inline="always")
def step5_scalar(x, x0, h0, x1, h1):
    """Adams STEP5: quintic from (x0, h0) to (x1, h1), C2 continuous.

    ``h0 + (h1 - h0) * D**3 * (10 - 15 D + 6 D**2)``.
    """
    if x <= x0:
        return h0
    if x >= x1:
        return h1
    d = (x - x0) / (x1 - x0)
    return h0 + (h1 - h0) * d * d * d * (10.0 + d * (-15.0 + 6.0 * d))


@nb.njit(cache=True, inline="always")
def step5_rates(x, x0, h0, x1, h1):
    """STEP5 value and its first and second derivatives with respect to x."""
    if x <= x0:
        return h0, 0.0, 0.0
    if x >= x1:
        return h1, 0.0, 0.0
    w = x1 - x0
    d = (x - x0) / w
    dh = h1 - h0
    value = h0 + dh * d * d * d * (10.0 + d * (-15.0 + 6.0 * d))
    rate = dh / w * 30.0 * d * d * (1.0 - d) * (1.0 - d)
    accel = dh / (w * w) * 60.0 * d * (1.0 - d) * (1.0 - 2.0 * d)
    return value, rate, accel


@nb.njit(cache=True, inline="always")
def bistop_scalar(x, xdot, x1, x2, k, e, cmax, d):
    """Adams BISTOP gap element (thesis eq. 4.1).

    Zero for x1 <= x <= x2.  Below x1: ``max(k (x1 - x)**e - STEP(x, x1 - d,
    cmax, x1, 0) * xdot, 0)``; above x2: ``min(-k (x - x2)**e - STEP(x, x2, 0,
    x2 + d, cmax) * xdot, 0)``.  The contact force only pushes back into the
    gap (one-sided), and the damping grows from 0 at the boundary to cmax at
    a penetration of d.
    """
    if x < x1:
        pen = x1 - x
        f = k * (pen if e == 1.0 else pen ** e) - step_scalar(x, x1 - d, cmax, x1, 0.0) * xdot
        return f if f > 0.0 else 0.0
    if x > x2:
        pen = x - x2
        f = -k * (pen if e == 1.0 else pen ** e) - step_scalar(x, x2, 0.0, x2 + d, cmax) * xdot
        return f if f < 0.0 else 0.0
    return 0.0


def _step(x, x0, h0, x1, h1):
    """Adams STEP(x, x0, h0, x1, h1), see :func:`step_scalar`."""
    return step_scalar(x, x0, h0, x1, h1)


def _step5(x, x0, h0, x1, h1):
    """Adams STEP5(x, x0, h0, x1, h1), see :func:`step5_scalar`."""
    return step5_scalar(x, x0, h0, x1, h1)


def _bistop(x, xdot, x1, x2, k, e, cmax, d):
    """Adams BISTOP(x, x', x1, x2, k, e, cmax, d), see :func:`bistop_scalar`."""
    return bistop_scalar(x, xdot, x1, x2, k, e, cmax, d)


_UFUNCS = {"STEP": (_step, _SIGS), "STEP5": (_step5, _SIGS),
           "BISTOP": (_bistop, ["f8(f8, f8, f8, f8, f8, f8, f8, f8)"])}


def __getattr__(name: str):
    """``STEP``, ``STEP5``, ``BISTOP``: the numpy ufuncs, compiled (or loaded from
    numba's cache) on first access and kept in the module."""
    if name not in _UFUNCS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    func, sigs = _UFUNCS[name]
    ufunc = nb.vectorize(sigs, cache=True)(func)
    globals()[name] = ufunc
    return ufunc


def __dir__():
    return sorted(list(globals()) + list(_UFUNCS))
