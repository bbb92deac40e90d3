"""Adams run-time expressions of ``time`` for prescribed motions (base x, z, pitch).

A scenario writes a motion the way an Adams/SimXpert model does, for example
``"STEP5(time, 8, 0, 9.5, 500)"`` or ``"-(STEP5(time, t0, 0, t1, dz) - dz) / wheelbase"``.
The grammar, parsed with Python's :mod:`ast` against a whitelist (nothing is
ever passed to ``eval``):

* numbers, the variable ``time`` (s, any case) and the named constants the
  caller supplies (scenario parameters);
* ``+ - * /``, unary ``-`` and ``+``, parentheses;
* ``STEP(time, x0, h0, x1, h1)`` (cubic, C1) and ``STEP5(time, x0, h0, x1, h1)``
  (quintic, C2) as in the Adams function reference (thesis appendix A); the
  first argument must be ``time``, the others must not depend on time, and
  x0 < x1.

Anything else (another function, an unknown name, ``**``, comparisons,
attribute access ...) is a :class:`~mastsway.errors.MastswayInputError` naming
the field, and so is an expression longer than :data:`MAX_LENGTH` characters
or nested deeper than :data:`MAX_DEPTH`, a number (or constant part) larger
than :data:`MAX_MAGNITUDE` in size, and a step narrower than :data:`MIN_STEP_WIDTH`.
An :class:`Expression` evaluates ``(value, rate, accel)`` exactly by forward-mode differentiation (second-order jets), knows its breakpoints (the
x0, x1 of its steps) and turns into a :class:`~mastsway.physics.profiles.Profile`
(exact for sums of STEP/STEP5 and polynomials of degree <= 5 in time between
breakpoints; a quintic Hermite interpolant within 1e-10 of the range otherwise).
Units are the caller's (file units for scenarios: mm or rad against s).
"""
from __future__ import annotations

import ast
from dataclasses import dataclass

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.physics.profiles import Profile

FUNCTIONS = ("STEP", "STEP5")
TIME = "time"
#: the longest expression text, characters
MAX_LENGTH = 4000
#: the deepest nesting of operations and calls (a sum of n terms nests n deep)
MAX_DEPTH = 200
#: the largest magnitude of a number or constant part (file units: mm, rad, s)
MAX_MAGNITUDE = 1e12
#: the narrowest STEP/STEP5 (x1 - x0), s: a narrower one is an impulse the mast model cannot represent
MIN_STEP_WIDTH = 1e-3


# ------------------------------------------------------------------ jets --
@dataclass(frozen=True)
class Jet:
    """A value with its first and second time derivatives (arrays or floats)."""

    v: np.ndarray | float
    d1: np.ndarray | float = 0.0
    d2: np.ndarray | float = 0.0

    def __add__(self, o: "Jet") -> "Jet":
        return Jet(self.v + o.v, self.d1 + o.d1, self.d2 + o.d2)

    def __sub__(self, o: "Jet") -> "Jet":
        return Jet(self.v - o.v, self.d1 - o.d1, self.d2 - o.d2)

    def __neg__(self) -> "Jet":
        return Jet(-self.v, -self.d1, -self.d2)

    def __mul__(self, o: "Jet") -> "Jet":
        return Jet(self.v * o.v, self.d1 * o.v + self.v * o.d1,
                   self.d2 * o.v + 2.0 * self.d1 * o.d1 + self.v * o.d2)

    def __truediv__(self, o: "Jet") -> "Jet":
        q = self.v / o.v
        q1 = (self.d1 - q * o.d1) / o.v
        q2 = (self.d2 - 2.0 * q1 * o.d1 - q * o.d2) / o.v
        return Jet(q, q1, q2)


def _smoothstep(kind: str, x, x0: float, x1: float, side: int = 1):
    """Unit STEP/STEP5 shape s(D), ds/dx and d2s/dx2 at x (array), D = (x - x0)/(x1 - x0).

    At x0 and x1 the derivatives are the right-hand limits (side +1, as a
    Profile evaluates) or the left-hand limits (side -1): STEP's second
    derivative jumps there.
    """
    w = x1 - x0
    x = np.asarray(x, dtype=float)
    d = np.clip((x - x0) / w, 0.0, 1.0)
    inside = (x >= x0) & (x < x1) if side > 0 else (x > x0) & (x <= x1)
    if kind == "STEP5":
        s = d ** 3 * (10.0 + d * (-15.0 + 6.0 * d))
        s1 = 30.0 * d * d * (1.0 - d) ** 2 / w
        s2 = 60.0 * d * (1.0 - d) * (1.0 - 2.0 * d) / (w * w)
    else:
        s = d * d * (3.0 - 2.0 * d)
        s1 = 6.0 * d * (1.0 - d) / w
        s2 = (6.0 - 12.0 * d) / (w * w)
    return s, np.where(inside, s1, 0.0), np.where(inside, s2, 0.0)


# ------------------------------------------------------------------ nodes --
class _Node:
    """A parsed sub-expression: ``jet(t)`` and the breakpoints it introduces."""

    depends_on_time = False

    def jet(self, t: np.ndarray, side: int = 1) -> Jet:
        """Value and derivatives at t; ``side`` picks one-sided limits at breakpoints."""
        raise NotImplementedError

    def breakpoints(self) -> list[float]:
        return []


class _Const(_Node):
    def __init__(self, value: float):
        self.value = float(value)

    def jet(self, t, side=1):
        return Jet(np.full(np.shape(t), self.value))


class _Time(_Node):
    depends_on_time = True

    def jet(self, t, side=1):
        t = np.asarray(t, dtype=float)
        return Jet(t, np.ones_like(t), np.zeros_like(t))


class _Unary(_Node):
    def __init__(self, arg: _Node):
        self.arg = arg
        self.depends_on_time = arg.depends_on_time

    def jet(self, t, side=1):
        return -self.arg.jet(t, side)

    def breakpoints(self):
        return self.arg.breakpoints()


class _Binary(_Node):
    OPS = {ast.Add: Jet.__add__, ast.Sub: Jet.__sub__, ast.Mult: Jet.__mul__, ast.Div: Jet.__truediv__}

    def __init__(self, op, left: _Node, right: _Node):
        self.op, self.left, self.right = self.OPS[op], left, right
        self.depends_on_time = left.depends_on_time or right.depends_on_time

    def jet(self, t, side=1):
        return self.op(self.left.jet(t, side), self.right.jet(t, side))

    def breakpoints(self):
        return self.left.breakpoints() + self.right.breakpoints()


class _Step(_Node):
    depends_on_time = True

    def __init__(self, kind: str, x0: float, h0: float, x1: float, h1: float):
        self.kind, self.x0, self.h0, self.x1, self.h1 = kind, x0, h0, x1, h1

    def jet(self, t, side=1):
        s, s1, s2 = _smoothstep(self.kind, t, self.x0, self.x1, side)
        dh = self.h1 - self.h0
        return Jet(self.h0 + dh * s, dh * s1, dh * s2)

    def breakpoints(self):
        return [self.x0, self.x1]


# ----------------------------------------------------------------- parser --
class _Parser:
    """Turns an :mod:`ast` tree into nodes; every rejection names ``where``."""

    def __init__(self, text: str, where: str, constants: dict[str, float]):
        self.text, self.where, self.constants = text, where, constants

    def fail(self, reason: str):
        shown = repr(self.text) if len(self.text) <= 80 else repr(self.text[:60]) + "..."
        raise MastswayInputError(f"{self.where} = {shown}: {reason}")

    def parse(self) -> _Node:
        if not isinstance(self.text, str) or not self.text.strip():
            self.fail("expected an expression in time, e.g. \"STEP5(time, 8, 0, 9.5, 500)\"")
        if len(self.text) > MAX_LENGTH:
            self.fail(f"longer than {MAX_LENGTH} characters")
        try:
            tree = ast.parse(self.text.strip(), mode="eval")
        except SyntaxError as exc:
            self.fail(f"cannot parse ({exc.msg})")
        except (RecursionError, MemoryError, ValueError):
            self.fail(f"nested too deeply (at most {MAX_DEPTH} levels)")
        if _depth(tree.body) > MAX_DEPTH:
            self.fail(f"nested too deeply (at most {MAX_DEPTH} levels)")
        return self.fold(self.node(tree.body))

    def bounded(self, value: float, what: str) -> float:
        value = float(value) if abs(value) < 1e308 else float("inf")
        if not np.isfinite(value) or abs(value) > MAX_MAGNITUDE:
            self.fail(f"{what} {value:g} is not a finite number of size <= {MAX_MAGNITUDE:g}")
        return value

    def fold(self, node: _Node) -> _Node:
        """Evaluate a time-independent sub-tree to one constant."""
        if node.depends_on_time or isinstance(node, _Const):
            return node
        with np.errstate(all="ignore"):
            value = float(np.asarray(node.jet(np.zeros(1)).v)[0])
        if not np.isfinite(value):
            self.fail("a constant part is not finite (division by zero?)")
        return _Const(self.bounded(value, "a constant part"))

    def node(self, n: ast.AST) -> _Node:
        if isinstance(n, ast.Constant):
            if isinstance(n.value, bool) or not isinstance(n.value, (int, float)):
                self.fail(f"{n.value!r} is not a number")
            return _Const(self.bounded(n.value, "the number"))
        if isinstance(n, ast.Name):
            if n.id.lower() == TIME:
                return _Time()
            if n.id in self.constants:
                return _Const(self.constants[n.id])
            known = ", ".join(sorted(self.constants)) or "none"
            self.fail(f"unknown name {n.id!r} (time and the parameters: {known})")
        if isinstance(n, ast.UnaryOp) and isinstance(n.op, (ast.USub, ast.UAdd)):
            arg = self.node(n.operand)
            return _Unary(arg) if isinstance(n.op, ast.USub) else arg
        if isinstance(n, ast.BinOp) and type(n.op) in _Binary.OPS:
            return self.fold(_Binary(type(n.op), self.node(n.left), self.node(n.right)))
        if isinstance(n, ast.Call):
            return self.call(n)
        if isinstance(n, ast.BinOp):
            self.fail(f"operator {type(n.op).__name__} is not allowed (only + - * /)")
        self.fail(f"{ast.unparse(n)!r} is not allowed (numbers, time, parameters, + - * /, STEP, STEP5)")

    def call(self, n: ast.Call) -> _Node:
        name = n.func.id if isinstance(n.func, ast.Name) else ast.unparse(n.func)
        kind = name.upper()
        if kind not in FUNCTIONS:
            self.fail(f"unknown function {name!r} (known: {', '.join(FUNCTIONS)})")
        if n.keywords or len(n.args) != 5:
            self.fail(f"{kind} takes 5 arguments: {kind}(time, x0, h0, x1, h1)")
        first = self.node(n.args[0])
        if not isinstance(first, _Time):
            self.fail(f"the first argument of {kind} must be time")
        args = [self.fold(self.node(a)) for a in n.args[1:]]
        if any(a.depends_on_time for a in args):
            self.fail(f"the arguments x0, h0, x1, h1 of {kind} must not depend on time")
        x0, h0, x1, h1 = (a.value for a in args)
        if not x1 > x0:
            self.fail(f"{kind} needs x0 < x1 (got x0 = {x0:g}, x1 = {x1:g})")
        if x1 - x0 < MIN_STEP_WIDTH:
            self.fail(f"{kind} from x0 = {x0:.9g} s to x1 = {x1:.9g} s is narrower than {MIN_STEP_WIDTH:g} s "
                      f"(an impulse the mast model cannot represent)")
        return _Step(kind, x0, h0, x1, h1)


def _depth(tree: ast.AST) -> int:
    """How deeply ``tree`` nests (iteratively: a deep tree must not exhaust the stack here)."""
    deepest, todo = 0, [(tree, 1)]
    while todo:
        node, depth = todo.pop()
        deepest = max(deepest, depth)
        if depth <= MAX_DEPTH:
            todo.extend((child, depth + 1) for child in ast.iter_child_nodes(node)
                        if not isinstance(child, (ast.operator, ast.unaryop, ast.expr_context)))
    return deepest


# ------------------------------------------------------------- expression --
@dataclass(frozen=True)
class Expression:
    """A parsed motion expression of time (s); values in the caller's units."""

    text: str
    root: _Node

    @classmethod
    def parse(cls, text: str, where: str = "expression", constants: dict[str, float] | None = None
              ) -> "Expression":
        """Parse ``text``; ``where`` (e.g. ``"reach.toml: base.x"``) names the field in errors,
        ``constants`` maps parameter names to numbers."""
        return cls(text, _Parser(text, where, dict(constants or {})).parse())

    @property
    def is_constant(self) -> bool:
        """True when the expression does not depend on time."""
        return not self.root.depends_on_time

    def evaluate(self, t, side: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(value, rate, accel) at times t (s), exact, as arrays shaped like ``np.atleast_1d(t)``.

        At a breakpoint the derivatives are the right-hand limits (``side`` = +1,
        as :meth:`Profile.evaluate` gives them) or the left-hand limits (-1).
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        j = self.root.jet(t, side)
        return tuple(np.broadcast_to(np.asarray(a, dtype=float), t.shape).copy() for a in (j.v, j.d1, j.d2))

    @property
    def breakpoints(self) -> np.ndarray:
        """Sorted distinct times (s) where a STEP/STEP5 starts or ends."""
        return np.unique(np.asarray(self.root.breakpoints(), dtype=float))

    def to_profile(self, t_end: float, t_start: float = 0.0, tol: float = 1e-10,
                   max_pieces: int = 100_000) -> Profile:
        """The expression on [t_start, t_end] s as a Profile (held outside, as every Profile is).

        One quintic Hermite piece between consecutive breakpoints, matching the
        one-sided value, rate and acceleration at both ends: exact for sums of
        STEP/STEP5 (STEP's acceleration jumps included) and for polynomials of
        degree <= 5.  Other pieces (products of steps) are halved until the
        midpoint values are within ``tol`` times the range (at least ``tol``).
        """
        if self.is_constant:
            return Profile.constant(float(self.evaluate(0.0)[0][0]))
        bp = self.breakpoints
        x = np.unique(np.concatenate([[t_start, t_end], bp[(bp > t_start) & (bp < t_end)]]))
        while True:
            with np.errstate(all="ignore"):
                prof = self._hermite(x)
            if not np.all(np.isfinite(prof.coefs)):
                shown = repr(self.text) if len(self.text) <= 80 else repr(self.text[:60]) + "..."
                raise MastswayInputError(f"{shown}: its values or rates are not finite numbers between "
                                         f"{t_start:g} and {t_end:g} s")
            mid = 0.5 * (x[:-1] + x[1:])
            exact = self.evaluate(mid)[0]
            scale = max(float(np.ptp(self.evaluate(x)[0])), 1.0) * tol
            bad = np.abs(prof.evaluate(mid)[0] - exact) > scale
            if not bad.any():
                return prof
            if x.size + bad.sum() > max_pieces:
                raise MastswayInputError(f"{self.text!r}: needs more than {max_pieces} profile pieces")
            x = np.sort(np.concatenate([x, mid[bad]]))

    def _hermite(self, x: np.ndarray) -> Profile:
        """Quintic Hermite pieces on the breaks x from one-sided end values."""
        v0, r0, a0 = self.evaluate(x[:-1], side=+1)
        v1, r1, a1 = self.evaluate(x[1:], side=-1)
        h = np.diff(x)
        c0, c1, c2 = v0, r0, 0.5 * a0
        rhs = np.stack([v1 - (c0 + c1 * h + c2 * h * h), r1 - (c1 + 2 * c2 * h), a1 - 2 * c2], axis=-1)
        mat = np.stack([np.stack([h ** 3, h ** 4, h ** 5], -1),
                        np.stack([3 * h ** 2, 4 * h ** 3, 5 * h ** 4], -1),
                        np.stack([6 * h, 12 * h ** 2, 20 * h ** 3], -1)], axis=1)
        c3, c4, c5 = np.linalg.solve(mat, rhs[..., None])[..., 0].T
        return Profile(x.copy(), np.vstack([c5, c4, c3, c2, c1, c0]))
