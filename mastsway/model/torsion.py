"""The torsion parameters of a mast: stiffness kappa_i and damping c_i of every revolute joint.

File units: kappa in N mm/rad, c in N mm s/rad (thesis Tables 6.1, 7.2); a mast with N
revolute joints has kappa1..kappaN and c1..cN (the thesis' Triplex: N = 4).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from mastsway.errors import MastswayInputError


@dataclass(frozen=True)
class Parameters:
    """kappa (N,) N mm/rad and c (N,) N mm s/rad for the revolute joints j1..jN."""

    kappa: tuple
    c: tuple

    @property
    def names(self) -> tuple[str, ...]:
        return parameter_names(len(self.kappa))

    @classmethod
    def of(cls, values) -> "Parameters":
        """From a complete mapping kappa1..N, c1..N (file units); one line naming the first
        missing or unknown name otherwise."""
        names = names_of(values)
        n = len(names) // 2
        return cls(tuple(float(values[k]) for k in names[:n]), tuple(float(values[k]) for k in names[n:]))

    def as_dict(self) -> dict[str, float]:
        """{"kappa1": ..., "cN": ...} in file units."""
        return dict(zip(self.names, (*self.kappa, *self.c)))

    @classmethod
    def from_dict(cls, values: dict[str, float], base: "Parameters") -> "Parameters":
        """``base`` with the named entries of ``values`` replaced."""
        unknown = set(values) - set(base.names)
        if unknown:
            raise MastswayInputError(f"unknown parameter {sorted(unknown)[0]!r} "
                                     f"(known: {', '.join(base.names)})")
        return cls.of({**base.as_dict(), **{k: float(v) for k, v in values.items()}})

    def si(self) -> np.ndarray:
        """[kappa1..N (N m/rad), c1..N (N m s/rad)] for the kernels."""
        return np.array([*self.kappa, *self.c], dtype=float) * 1e-3


#: a torsion parameter's name: kappaN (N mm/rad) or cN (N mm s/rad), N >= 1
_NAME_RE = re.compile(r"(kappa|c)([1-9][0-9]*)")


def parameter_names(n_joints: int) -> tuple[str, ...]:
    """kappa1..kappaN, c1..cN for a mast with N revolute joints."""
    return tuple(f"kappa{i}" for i in range(1, n_joints + 1)) + tuple(f"c{i}" for i in range(1, n_joints + 1))


def names_of(values) -> tuple[str, ...]:
    """The parameter names of a complete candidate dict, in canonical order (kappa1..N, c1..N).

    Raises :class:`MastswayInputError` naming the first missing or unknown name."""
    names = _canonical_names(tuple(values))
    if isinstance(names, str):
        raise MastswayInputError(f"candidate {dict(values)}: {names}")
    return names


@lru_cache(maxsize=64)
def _canonical_names(keys: tuple[str, ...]) -> tuple[str, ...] | str:
    """:func:`names_of` for the names ``keys`` (kept: a grid asks for the same few thousands
    of times): the canonical names, or what is wrong with ``keys``."""
    n = sum(1 for k in keys if (m := _NAME_RE.fullmatch(k)) is not None and m.group(1) == "kappa")
    names = parameter_names(n)
    missing = [k for k in names if k not in keys]
    unknown = [k for k in keys if k not in names]
    if n == 0 or missing or unknown:
        return f"missing {missing[0]!r}" if missing else (f"unknown parameter {unknown[0]!r}" if unknown
                                                          else "no kappa1")
    return names


def is_parameter_name(name: str) -> bool:
    """kappaN or cN (N >= 1): a name the torsion parameters of some mast use."""
    return _NAME_RE.fullmatch(name) is not None
