"""Parameter-set files: one full set of joint stiffness and damping values (TOML).

What ``mastsway tune`` saves and ``--params FILE`` reads::

    # mastsway parameter set (format 1)
    [parameter_set]
    format = 1
    height = 11000.0            # mm, the configuration it was found for (information)
    load = 1000.0               # kg
    model = "built-in thesis mast"
    source = "mastsway tune m11.tsv"
    created = "2026-12-15T10:02:11Z"
    criterion = 12.3            # J of eq. 7.1, mm^2, at these values (information)
    rms = 0.101                 # mm

    [parameters]                # file units
    kappa1 = 4200000000.0       # N mm/rad
    c1 = 1.0                    # N mm s/rad
    ...

``[parameters]`` must give every parameter of the model (``kappa1..kappaN``,
``c1..cN``), each a finite number >= 0, and nothing else; values are written
with ``repr`` so that a file reproduces the floats exactly.  ``[parameter_set]``
is metadata: only ``format`` is checked.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping

from mastsway.errors import MastswayInputError
from mastsway.model.loader import PARAMETER_NAMES
from mastsway.model.torsion import Parameters

FORMAT = 1
UNITS = {"kappa": "N mm/rad", "c": "N mm s/rad"}


def unit_of(name: str) -> str:
    """File unit of a parameter name (``kappa3`` -> ``"N mm/rad"``)."""
    return UNITS["kappa"] if name.startswith("kappa") else UNITS["c"]


@dataclass(frozen=True)
class ParameterSet:
    """values: {name: value} in file units (kappa N mm/rad, c N mm s/rad), in the
    model's order; meta: the ``[parameter_set]`` table; source: the file."""

    values: dict[str, float]
    meta: dict = field(default_factory=dict)
    source: str = ""

    def parameters(self) -> Parameters:
        """As :class:`Parameters` (kappa1..N, c1..N in order)."""
        return Parameters(tuple(v for n, v in self.values.items() if n.startswith("kappa")),
                          tuple(v for n, v in self.values.items() if n.startswith("c")))


def read_parameter_set(path: str | Path, names: Iterable[str] = PARAMETER_NAMES) -> ParameterSet:
    """Read and check a parameter-set file; ``names``: the model's parameter names."""
    names = tuple(names)
    path = Path(path)
    from mastsway.files.inputs import read_text

    try:
        data = tomllib.loads(read_text(path, what="parameter-set file"))
    except tomllib.TOMLDecodeError as exc:
        raise MastswayInputError.of("params", str(path), f"malformed TOML: {exc}") from None
    meta = data.get("parameter_set", {})
    table = data.get("parameters")
    if not isinstance(meta, dict):
        raise MastswayInputError(f"{path}: parameter_set = {meta!r}: expected a table [parameter_set]")
    if meta.get("format", FORMAT) != FORMAT:
        raise MastswayInputError(f"{path}: parameter_set.format = {meta.get('format')!r}: "
                                 f"expected {FORMAT}")
    if not isinstance(table, dict):
        raise MastswayInputError(f"{path}: no [parameters] table (expected "
                                 f"{names[0]} = ..., ..., {names[-1]} = ... in file units)")
    unknown = [n for n in table if n not in names]
    if unknown:
        raise MastswayInputError(f"{path}: parameters.{unknown[0]}: unknown parameter "
                                 f"(known: {', '.join(names)})")
    missing = [n for n in names if n not in table]
    if missing:
        raise MastswayInputError(f"{path}: parameters.{missing[0]} is missing (a parameter set "
                                 f"gives all of {', '.join(names)})")
    values = {}
    for n in names:
        v = table[n]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise MastswayInputError(f"{path}: parameters.{n} = {v!r}: expected a number >= 0 "
                                     f"({unit_of(n)})")
        values[n] = float(v)
    return ParameterSet(values, dict(meta), str(path))


def format_parameter_set(values: Mapping[str, float], meta: Mapping[str, object] | None = None,
                         names: Iterable[str] = PARAMETER_NAMES) -> str:
    """The TOML text of a parameter set (values in file units, in ``names`` order)."""
    lines = [f"# mastsway parameter set (format {FORMAT}): joint torsion stiffness kappa "
             f"({UNITS['kappa']}) and damping c ({UNITS['c']})", "[parameter_set]",
             f"format = {FORMAT}"]
    for key, value in (meta or {}).items():
        if key != "format" and value is not None:
            lines.append(f"{key} = {_toml_value(value)}")
    lines += ["", "[parameters]"]
    for n in names:
        lines.append(f"{n} = {float(values[n])!r}    # {unit_of(n)}")
    return "\n".join(lines) + "\n"


def write_parameter_set(path: str | Path, values: Mapping[str, float],
                        meta: Mapping[str, object] | None = None,
                        names: Iterable[str] = PARAMETER_NAMES) -> Path:
    """Write :func:`format_parameter_set` to ``path`` (atomically: a temporary file renamed)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(format_parameter_set(values, meta, names))
    tmp.replace(path)
    return path


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(float(value)) if isinstance(value, float) else str(value)
    text = str(value).replace("\\", "\\\\").replace('"', '\\"').replace("\n", " ")
    return f'"{text}"'


__all__ = ["ParameterSet", "read_parameter_set", "format_parameter_set", "write_parameter_set",
           "unit_of", "FORMAT"]
