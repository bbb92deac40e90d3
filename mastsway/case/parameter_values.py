"""The values a user sets for a case: a parameter set and single parameters over it.

Units: kappa_i in N mm/rad, c_i in N mm s/rad (thesis Tables 6.1, 7.2).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

from mastsway.model.loader import MastModel
from mastsway.model.parameter_set import unit_of
from mastsway.model.parameters import resolve_parameters
from mastsway.model.torsion import Parameters


@dataclass(frozen=True)
class ParameterValues:
    """The torsion parameters of a case, as the user named them.

    set_name: the parameter set (``"table-7.2"``, ``"table-6.1"``, a parameter-set .toml
    file) or None for the mast's default; values: single parameters over the set, as
    ``(name, value)`` pairs in file units (``kappa3`` N mm/rad, ``c3`` N mm s/rad), e.g.
    from ``--set kappa3=2e9``.
    """

    set_name: str | None = None
    values: tuple[tuple[str, float], ...] = ()

    @classmethod
    def of(cls, set_name: str | None = None, values: Mapping[str, float] | None = None) -> "ParameterValues":
        """From a set name and a mapping of single values (file units)."""
        return cls(set_name, tuple((str(k), float(v)) for k, v in (values or {}).items()))

    def with_values(self, values: Mapping[str, float]) -> "ParameterValues":
        """These values with ``values`` (file units) set over them."""
        merged = {**dict(self.values), **{str(k): float(v) for k, v in values.items()}}
        return ParameterValues(self.set_name, tuple(merged.items()))

    def resolve(self, model: MastModel, height: float, load: float) -> Parameters:
        """kappa and c of every joint for the configuration (height mm, load kg): the set's
        entry, then the single values."""
        bare = MastModel(model.data, model.source, {})
        return Parameters.from_dict(dict(self.values), resolve_parameters(bare, self.set_name, height, load))

    def units(self) -> dict[str, str]:
        """The unit of each single value."""
        return {name: unit_of(name) for name, _ in self.values}
