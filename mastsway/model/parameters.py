"""The model parameters: torsion stiffness kappa_i and damping c_i of every revolute joint.

File units: kappa in N mm/rad, c in N mm s/rad (thesis Tables 6.1, 7.2).  A
mast with N revolute joints (j1 the mast frame on the reach carriage, then
the stages, then the fork carriage) has kappa1..kappaN and c1..cN; the
thesis' Triplex has N = 4.

Parameter sets are named tables of ``[parameters]`` in the model file
(``table-6.1``, ``table-7.2``: a list of per-configuration entries) or a
parameter-set file::

    # a parameter-set TOML (e.g. saved by ``mastsway tune``), every parameter given
    [parameter_set]
    format = 1
    [parameters]
    kappa1 = 4.0e9      # N mm/rad
    c1 = 1.0            # N mm s/rad
    ...

(:mod:`mastsway.model.parameter_set` reads and writes them).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.model.loader import MastModel


@dataclass(frozen=True)
class Parameters:
    """kappa (N,) N mm/rad and c (N,) N mm s/rad for the revolute joints j1..jN."""

    kappa: tuple
    c: tuple

    @property
    def names(self) -> tuple[str, ...]:
        n = len(self.kappa)
        return tuple(f"kappa{i}" for i in range(1, n + 1)) + tuple(f"c{i}" for i in range(1, n + 1))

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
        merged = {**base.as_dict(), **{k: float(v) for k, v in values.items()}}
        n = len(base.kappa)
        return cls(tuple(merged[f"kappa{i}"] for i in range(1, n + 1)),
                   tuple(merged[f"c{i}"] for i in range(1, n + 1)))

    def si(self) -> np.ndarray:
        """[kappa1..N (N m/rad), c1..N (N m s/rad)] for the kernels."""
        return np.array([*self.kappa, *self.c], dtype=float) * 1e-3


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
    n = sum(1 for k in keys if re.fullmatch(r"kappa[1-9][0-9]*", k))
    names = parameter_names(n)
    missing = [k for k in names if k not in keys]
    unknown = [k for k in keys if k not in names]
    if n == 0 or missing or unknown:
        return f"missing {missing[0]!r}" if missing else (f"unknown parameter {unknown[0]!r}" if unknown
                                                          else "no kappa1")
    return names


def is_parameter_name(name: str) -> bool:
    """kappaN or cN (N >= 1): a name the torsion parameters of some mast use."""
    return re.fullmatch(r"(kappa|c)[1-9][0-9]*", name) is not None


def named_sets(model: MastModel) -> list[str]:
    """The parameter sets of the model file, as named on the command line (table-6.1, ...)."""
    return [k.replace("_", "-").replace("table-6-1", "table-6.1").replace("table-7-2", "table-7.2")
            for k in model.data["parameters"]]


def parameter_set_label(model: MastModel, name: str | None) -> str:
    """The parameter set ``name`` (None: the model's default) as the command line names it,
    e.g. ``table-6.1``, ``table-7.2`` or the file's name; ``--set`` overrides are appended."""
    if name and (name.lower().endswith(".toml") or Path(name).is_file()):
        label = str(name)
    else:
        key = _key(name or model.data.get("mast", {}).get("default_parameters", "table_6_1"))
        label = next((n for n in named_sets(model) if _key(n) == key), key)
    if model.parameter_overrides:
        label += " with " + ", ".join(f"{k}={v:g}" for k, v in model.parameter_overrides.items())
    return label


def _key(name: str) -> str:
    return name.replace("-", "_").replace(".", "_").lower()


def _from_table(model: MastModel, key: str, label: str, height: float, load: float) -> Parameters:
    entry = model.data["parameters"][key]
    if isinstance(entry, dict):
        return Parameters(tuple(entry["kappa"]), tuple(entry["c"]))
    for row in entry:
        if abs(row["height"] - height) < 0.5 and abs(row["load"] - load) < 0.5:
            return Parameters(tuple(row["kappa"]), tuple(row["c"]))
    have = ", ".join(f"{r['height']:g} mm/{r['load']:g} kg" for r in entry)
    raise MastswayInputError(f"--params {label}: no entry for height={height:g} mm, "
                             f"load={load:g} kg (the table has {have})")


def table_7_2(model: MastModel, height: float, load: float) -> Parameters:
    """The Table 7.2 fit for (height mm, load kg); kappa4, c4 from Table 6.1."""
    if "table_7_2" not in model.data["parameters"]:
        raise MastswayInputError(f"--params table-7.2: {model.source} has no Table 7.2 (the thesis mast has)")
    return _from_table(model, "table_7_2", "table-7.2", height, load)


def resolve_parameters(model: MastModel, name: str | None, height: float, load: float) -> Parameters:
    """The named parameter set, a parameter-set file, or the model's default; plus ``--set`` overrides."""
    default = model.data.get("mast", {}).get("default_parameters", "table_6_1")
    if name and (name.lower().endswith(".toml") or Path(name).is_file()):
        from mastsway.model.parameter_set import read_parameter_set

        base = read_parameter_set(name, model.parameter_names).parameters()
    else:
        key = _key(name or default)
        if key not in model.data["parameters"]:
            raise MastswayInputError(f"--params {name!r}: unknown parameter set "
                                     f"(known: {', '.join(named_sets(model))}, or a parameter-set .toml file)")
        base = _from_table(model, key, name or default, height, load)
    return Parameters.from_dict(model.parameter_overrides, base)
