"""The 8 model parameters: torsion stiffness kappa1..4 and damping c1..4.

File units: kappa in N mm/rad, c in N mm s/rad (thesis Tables 6.1, 7.2).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.model.loader import PARAMETER_NAMES, MastModel

NAMED_SETS = ("table-6.1", "table-7.2")


@dataclass(frozen=True)
class Parameters:
    """kappa (4,) N mm/rad and c (4,) N mm s/rad for joints j1..j4."""

    kappa: tuple[float, float, float, float]
    c: tuple[float, float, float, float]

    def as_dict(self) -> dict[str, float]:
        """{"kappa1": ..., "c4": ...} in file units."""
        return dict(zip(PARAMETER_NAMES, (*self.kappa, *self.c)))

    @classmethod
    def from_dict(cls, values: dict[str, float], base: "Parameters") -> "Parameters":
        """``base`` with the named entries of ``values`` replaced."""
        merged = {**base.as_dict(), **{k: float(v) for k, v in values.items()}}
        unknown = set(values) - set(PARAMETER_NAMES)
        if unknown:
            raise MastswayInputError(f"unknown parameter {sorted(unknown)[0]!r} "
                                     f"(known: {', '.join(PARAMETER_NAMES)})")
        return cls(tuple(merged[f"kappa{i}"] for i in range(1, 5)),
                   tuple(merged[f"c{i}"] for i in range(1, 5)))

    def si(self) -> np.ndarray:
        """[kappa1..4 (N m/rad), c1..4 (N m s/rad)] for the kernels."""
        return np.array([*self.kappa, *self.c], dtype=float) * 1e-3


def table_7_2(model: MastModel, height: float, load: float) -> Parameters:
    """The Table 7.2 fit for (height mm, load kg); kappa4, c4 from Table 6.1."""
    rows = model.data["parameters"].get("table_7_2", [])
    for row in rows:
        if abs(row["height"] - height) < 0.5 and abs(row["load"] - load) < 0.5:
            return Parameters(tuple(row["kappa"]), tuple(row["c"]))
    have = ", ".join(f"{r['height']:g} mm/{r['load']:g} kg" for r in rows)
    raise MastswayInputError(f"--params table-7.2: no entry for height={height:g} mm, "
                             f"load={load:g} kg (the table has {have})")


def resolve_parameters(model: MastModel, name: str | None, height: float, load: float) -> Parameters:
    """The named parameter set (or the model's default) plus ``--set`` overrides."""
    name = name or model.data.get("model", {}).get("default_parameters", "table_6_1")
    key = name.replace("_", "-").lower()
    if key == "table-7.2":
        base = table_7_2(model, height, load)
    elif key in ("table-6.1", "table-6-1"):
        t = model.data["parameters"]["table_6_1"]
        base = Parameters(tuple(t["kappa"]), tuple(t["c"]))
    else:
        raise MastswayInputError(f"--params {name!r}: unknown parameter set (known: {', '.join(NAMED_SETS)})")
    return Parameters.from_dict(model.parameter_overrides, base)
