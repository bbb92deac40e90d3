"""Prescribed motions of time as piecewise polynomials (the kernels' motion tables).

Every prescribed motion of a run — the lift strokes, the base (reach-carriage)
motion x(t), z(t), pitch(t), a commanded fork-height profile — is a
:class:`Profile`: a piecewise polynomial of degree <= 5 in ``t - breaks[i]``
on ``[breaks[i], breaks[i+1]]`` (scipy ``PPoly`` layout, highest power first),
held at its end values with zero rate outside ``[breaks[0], breaks[-1]]``.
Adams' ``STEP5`` is one quintic piece, ``STEP`` one cubic, so sums of them are
represented exactly; anything else is a quintic Hermite interpolant of its
value, rate and acceleration (C2: the acceleration stays continuous).

Units are whatever the caller's quantity has (SI inside the kernels: m or rad
against s).  :func:`pack` concatenates profiles into the flat arrays that
:func:`profile_eval` reads inside compiled code.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numba as nb
import numpy as np

from mastsway.physics.adams import step5_rates

DEGREE = 5
NCOEF = DEGREE + 1


@dataclass(frozen=True)
class Profile:
    """breaks (n+1,) s ascending; coefs (6, n): piece i is sum_k coefs[k, i] (t - breaks[i])**(5-k)."""

    breaks: np.ndarray
    coefs: np.ndarray
    step5_args: tuple | None = None     # (t0, h0, t1, h1) when the profile is one Adams STEP5

    def __post_init__(self):
        if self.step5_args is not None and self.breaks.size != 2:
            object.__setattr__(self, "step5_args", None)

    # ------------------------------------------------------------ makers --
    @classmethod
    def constant(cls, value: float) -> "Profile":
        """value at all times."""
        coefs = np.zeros((NCOEF, 1))
        coefs[-1, 0] = value
        return cls(np.array([0.0, 1.0]), coefs)

    @classmethod
    def step5(cls, t0: float, h0: float, t1: float, h1: float) -> "Profile":
        """Adams STEP5(time, t0, h0, t1, h1): h0 + dh D^3 (10 - 15 D + 6 D^2), D = (t - t0)/(t1 - t0)."""
        w = t1 - t0
        dh = h1 - h0
        coefs = np.array([[6.0 * dh / w ** 5], [-15.0 * dh / w ** 4], [10.0 * dh / w ** 3],
                          [0.0], [0.0], [h0]])
        return cls(np.array([t0, t1], dtype=float), coefs, (float(t0), float(h0), float(t1), float(h1)))

    @classmethod
    def step(cls, t0: float, h0: float, t1: float, h1: float) -> "Profile":
        """Adams STEP(time, t0, h0, t1, h1): h0 + dh D^2 (3 - 2 D)."""
        w = t1 - t0
        dh = h1 - h0
        coefs = np.array([[0.0], [0.0], [-2.0 * dh / w ** 3], [3.0 * dh / w ** 2], [0.0], [h0]])
        return cls(np.array([t0, t1], dtype=float), coefs)

    @classmethod
    def trapezoid(cls, t0: float, distance: float, v_max: float, a_max: float) -> "Profile":
        """Move by ``distance`` from t0 with speed limit v_max > 0 and acceleration limit a_max > 0.

        Accelerate at a_max, cruise at v_max, decelerate at a_max (a triangle when
        the distance is too short to reach v_max); distance < 0 moves backwards.
        Units: distance in u, v_max in u/s, a_max in u/s^2 for any length unit u.
        """
        if not (v_max > 0 and a_max > 0):
            raise ValueError("trapezoid needs v_max > 0 and a_max > 0")
        sign = 1.0 if distance >= 0 else -1.0
        d = abs(distance)
        if d == 0:
            return cls.constant(0.0)
        t_acc = v_max / a_max
        if a_max * t_acc * t_acc >= d:          # triangle
            t_acc = (d / a_max) ** 0.5
            v_top, t_cruise = a_max * t_acc, 0.0
        else:
            v_top, t_cruise = v_max, (d - a_max * t_acc * t_acc) / v_max
        x1 = 0.5 * a_max * t_acc * t_acc
        x2 = x1 + v_top * t_cruise
        pieces = [(t_acc, [0.5 * a_max, 0.0, 0.0])]
        if t_cruise > 0:
            pieces.append((t_cruise, [0.0, v_top, x1]))
        pieces.append((t_acc, [-0.5 * a_max, v_top, x2]))
        breaks = [t0]
        coefs = np.zeros((NCOEF, len(pieces)))
        for i, (dur, (c2, c1, c0)) in enumerate(pieces):
            breaks.append(breaks[-1] + dur)
            coefs[3:, i] = np.array([c2, c1, c0]) * sign
        return cls(np.array(breaks), coefs)

    @classmethod
    def from_ppoly(cls, pp) -> "Profile":
        """A scipy PPoly of degree <= 5 (padded to quintic)."""
        c = np.asarray(pp.c, dtype=float)
        if c.shape[0] > NCOEF:
            raise ValueError(f"piecewise polynomial of degree {c.shape[0] - 1} > {DEGREE}")
        coefs = np.zeros((NCOEF, c.shape[1]))
        coefs[NCOEF - c.shape[0]:] = c
        return cls(np.asarray(pp.x, dtype=float), coefs)

    @classmethod
    def from_samples(cls, t, y) -> "Profile":
        """C2 cubic spline through samples (t strictly increasing), zero slope at both ends."""
        t = np.asarray(t, dtype=float)
        y = np.asarray(y, dtype=float)
        if t.size == 1:
            return cls.constant(float(y[0]))
        from scipy.interpolate import CubicSpline   # here: scipy.interpolate costs ~0.5 s to import

        return cls.from_ppoly(CubicSpline(t, y, bc_type="clamped"))

    @classmethod
    def from_function(cls, fun: Callable[[np.ndarray], tuple], breaks, tol: float = 1e-10,
                      max_pieces: int = 200_000) -> "Profile":
        """Quintic Hermite interpolant of ``fun(t) -> (value, rate, accel)`` (arrays).

        Exact for functions that are quintic between consecutive ``breaks``;
        otherwise pieces are halved until the midpoint value is within ``tol``
        times the function's range (and at least ``tol`` absolute).
        """
        x = np.unique(np.asarray(breaks, dtype=float))
        while True:
            prof = cls._hermite(fun, x)
            mid = 0.5 * (x[:-1] + x[1:])
            exact = fun(mid)[0]
            got = prof.evaluate(mid)[0]
            scale = max(float(np.ptp(fun(x)[0])), 1.0) * tol
            bad = np.abs(got - exact) > scale
            if not bad.any():
                return prof
            if x.size + bad.sum() > max_pieces:
                raise ValueError(f"profile needs more than {max_pieces} pieces")
            x = np.sort(np.concatenate([x, mid[bad]]))

    @classmethod
    def _hermite(cls, fun, x: np.ndarray) -> "Profile":
        from scipy.interpolate import BPoly, PPoly

        v, r, a = (np.broadcast_to(np.asarray(arr, dtype=float), x.shape) for arr in fun(x))
        bp = BPoly.from_derivatives(x, np.column_stack([v, r, a]), orders=5)
        return cls.from_ppoly(PPoly.from_bernstein_basis(bp))

    # ------------------------------------------------------------ algebra --
    def refined(self, breaks) -> "Profile":
        """The same function on ``breaks`` (which must include this profile's own), by Taylor shifts.

        Each new interval lies inside one old piece (or in a hold region,
        where the function is its constant end value): exact.
        """
        x = np.unique(np.concatenate([np.asarray(breaks, dtype=float), self.breaks]))
        coefs = np.zeros((NCOEF, x.size - 1))
        for j, (a, b) in enumerate(zip(x[:-1], x[1:])):
            coefs[:, j] = self.taylor_at(a, 0.5 * (a + b))
        return Profile(x, coefs)

    def taylor_at(self, a: float, inside: float) -> np.ndarray:
        """Coefficients (6,) in powers of (t - a), highest first, of the piece that holds ``inside``."""
        if inside <= self.breaks[0] or inside >= self.breaks[-1]:
            out = np.zeros(NCOEF)
            out[-1] = self.evaluate(inside)[0][0]
            return out
        i = int(np.searchsorted(self.breaks, inside, side="right")) - 1
        poly = np.poly1d(self.coefs[:, i])
        ds = a - self.breaks[i]
        out = np.array([np.polyder(poly, n)(ds) / math.factorial(n) if n else poly(ds)
                        for n in range(DEGREE, -1, -1)])
        return out

    def __add__(self, other: "Profile") -> "Profile":
        """The sum of two profiles (breaks merged; exact)."""
        x = np.union1d(self.breaks, other.breaks)
        return Profile(x, self.refined(x).coefs + other.refined(x).coefs)

    def shifted(self, dt: float) -> "Profile":
        """The profile delayed by dt seconds."""
        return Profile(self.breaks + dt, self.coefs)

    def scaled(self, factor: float) -> "Profile":
        """factor times the profile."""
        return Profile(self.breaks, self.coefs * factor)

    @property
    def kernel_step5(self) -> np.ndarray:
        """[kind, t0, h0, t1, h1]: kind 1 when the kernel evaluates it by Adams' own STEP5 formula."""
        if self.step5_args is None:
            return np.zeros(5)
        return np.array([1.0, *self.step5_args])

    # ------------------------------------------------------------ use --
    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(value, rate, accel) at times t (array)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = np.empty((t.size, 3))
        step = self.kernel_step5
        coef = self.coefs.T.copy()
        for i, ti in enumerate(t):
            profile_eval(self.breaks, coef, step, 0, self.breaks.size, ti, out[i], np.nan)
        return out[:, 0], out[:, 1], out[:, 2]

    def jumps(self, rel: float = 1e-12) -> np.ndarray:
        """Break times (s) where the rate or the acceleration jumps (the integrator stops there).

        A single Adams STEP5 has none (it is C2); neither has a constant or a C2 spline's
        interior."""
        if self.step5_args is not None or not np.any(self.coefs[:-1]):
            return np.zeros(0)          # one STEP5, or piecewise constant: no rate or acceleration
        x, c = self.breaks, self.coefs
        n = x.size - 1
        left = np.array([[np.polyval(np.polyder(np.poly1d(c[:, i]), k), x[i + 1] - x[i]) for k in (1, 2)]
                         for i in range(n)])                       # at the end of each piece
        right = np.array([[np.polyval(np.polyder(np.poly1d(c[:, i]), k), 0.0) for k in (1, 2)]
                          for i in range(n)])                      # at the start of each piece
        before = np.vstack([np.zeros(2), left])                    # held before the first break
        after = np.vstack([right, np.zeros(2)])                    # held after the last
        scale = max(float(np.abs(np.vstack([left, right])).max()), 1e-300)
        return x[np.any(np.abs(before - after) > rel * scale, axis=1)]

    @property
    def t_end(self) -> float:
        """Time after which the profile is constant, s."""
        return float(self.breaks[-1])


def pack(profiles: list[Profile]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Flat kernel tables: offsets (n+1,) into breaks, breaks (total,), coef rows (total, 6), step5 (n, 5).

    Profile j's breaks are ``breaks[off[j]:off[j+1]]``; its piece i has
    coefficients ``coef[off[j] + i]`` (the row after its last piece is unused);
    ``step5[j]`` is its :attr:`Profile.kernel_step5` row.
    """
    off = np.zeros(len(profiles) + 1, dtype=np.int64)
    for j, p in enumerate(profiles):
        off[j + 1] = off[j] + p.breaks.size
    breaks = np.empty(off[-1])
    coef = np.zeros((off[-1], NCOEF))
    for j, p in enumerate(profiles):
        breaks[off[j]:off[j + 1]] = p.breaks
        coef[off[j]:off[j + 1] - 1] = p.coefs.T
    return off, breaks, coef, np.array([p.kernel_step5 for p in profiles]).reshape(len(profiles), 5)


@nb.njit(cache=True, _nrt=False)
def profile_eval(breaks, coef, step, lo, hi, t, out, t_piece):
    """(value, rate, accel) at t of the profile stored in breaks[lo:hi], coef[lo:hi-1] into out (3,).

    step: its [kind, t0, h0, t1, h1] row; kind 1 is one Adams STEP5, evaluated by
    Adams' formula (:func:`mastsway.physics.adams.step5_rates`) rather than the
    equal polynomial, so its values are those of the Adams function to the last bit.
    t_piece: the piece is the one holding t_piece, evaluated at t (an integration
    segment ending at a break where the rate or acceleration jumps passes a time
    just inside itself, so its last stage sees its own piece); NaN: the one holding t.
    (No default: numba would type an omitted NaN as ``omitted(default=nan)``, which never
    equals itself, so no process would find the compiled copy in the cache.)
    """
    if step[0] == 1.0:
        out[0], out[1], out[2] = step5_rates(t, step[1], step[2], step[3], step[4])
        return
    tp = t if t_piece != t_piece else t_piece
    if tp < breaks[lo]:
        i = lo
        dt = 0.0
        hold = True
    elif tp >= breaks[hi - 1]:
        i = hi - 2
        dt = breaks[hi - 1] - breaks[i]
        hold = True
    else:
        a, b = lo, hi - 1          # breaks[a] <= tp < breaks[b]
        while b - a > 1:
            m = (a + b) // 2
            if breaks[m] <= tp:
                a = m
            else:
                b = m
        i = a
        dt = t - breaks[i]
        hold = False
    c = coef[i]
    v = c[0]
    r = 0.0
    acc = 0.0
    for k in range(1, NCOEF):
        acc = acc * dt + 2.0 * r
        r = r * dt + v
        v = v * dt + c[k]
    out[0] = v
    out[1] = 0.0 if hold else r
    out[2] = 0.0 if hold else acc
