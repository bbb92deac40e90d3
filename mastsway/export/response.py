"""Exact response of a linear model to piecewise-polynomial inputs (:class:`Profile`).

Between two consecutive breaks every input is a polynomial of degree <= 5, so
it is the first entry of ``w = [u, u', ..., u^(5)]`` with ``w' = N w`` (N the
shift matrix).  The augmented system ``z = [x, w]``, ``z' = [[A, B E], [0, N]] z``
is then propagated exactly by one matrix exponential per interval, and the
inputs' derivatives are re-read from the profiles at each break.  No input
interpolation, no integration error: what the linear model says, to rounding.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg

from mastsway.physics.profiles import NCOEF, Profile


def derivatives(profile: Profile, t: float) -> np.ndarray:
    """[P, P', ..., P^(5)] at t, right-sided (the piece starting at t); held outside the breaks."""
    out = np.zeros(NCOEF)
    b = profile.breaks
    if t < b[0]:
        out[0] = np.polyval(profile.coefs[:, 0], 0.0)
        return out
    if t >= b[-1]:
        out[0] = np.polyval(profile.coefs[:, -1], b[-1] - b[-2])
        return out
    i = int(np.searchsorted(b, t, side="right")) - 1
    poly = profile.coefs[:, i]
    for k in range(NCOEF):
        out[k] = np.polyval(poly, t - b[i])
        poly = np.polyder(poly)
    return out


def linear_response(A, B, C, D, inputs: list[tuple[Profile, int]], t0: float, t_eval, x0=None) -> np.ndarray:
    """Outputs y (len(t_eval), n_outputs) of x' = A x + B u, y = C x + D u from x(t0) = x0 (default 0).

    inputs: per input column, (profile, order): u_j(t) = d^order/dt^order profile(t),
    e.g. (reach position profile in mm, 2) for a base acceleration input in mm/s^2.
    t_eval: increasing times >= t0 (s, the profiles' time axis).
    """
    A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, C, D))
    n, m = A.shape[0], len(inputs)
    t_eval = np.asarray(t_eval, float)
    nw = NCOEF * m
    M = np.zeros((n + nw, n + nw))
    M[:n, :n] = A
    for j in range(m):
        M[:n, n + NCOEF * j] = B[:, j]
        for k in range(NCOEF - 1):
            M[n + NCOEF * j + k, n + NCOEF * j + k + 1] = 1.0
    cuts = [t0, *t_eval]
    for p, _ in inputs:
        cuts += list(p.breaks)
    cuts = np.unique(np.array([c for c in cuts if t0 <= c <= t_eval[-1]]))
    x = np.zeros(n) if x0 is None else np.asarray(x0, float).copy()
    cache: dict[float, np.ndarray] = {}
    y = np.empty((t_eval.size, C.shape[0]))
    k = 0

    def w_at(t: float) -> np.ndarray:
        w = np.zeros(nw)
        for j, (p, order) in enumerate(inputs):
            d = derivatives(p, t)
            w[NCOEF * j:NCOEF * j + NCOEF - order] = d[order:]
        return w

    def emit(t: float, w: np.ndarray) -> None:
        nonlocal k
        while k < t_eval.size and t_eval[k] <= t + 1e-12:
            y[k] = C @ x + D @ w[::NCOEF] if m else C @ x
            k += 1

    for a, b in zip(cuts[:-1], cuts[1:]):
        w = w_at(a)
        emit(a, w)
        tau = float(b - a)
        key = round(tau, 14)
        if key not in cache:
            cache[key] = scipy.linalg.expm(M * tau)
        z = cache[key] @ np.concatenate([x, w])
        x = z[:n]
    emit(cuts[-1], w_at(cuts[-1]))
    return y
