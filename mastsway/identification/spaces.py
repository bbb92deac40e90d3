"""Parameter spaces Theta of the parametric optimisation (thesis section 7.2).

A space is a union Theta = Theta1 u Theta2 u ... of subspaces; each subspace is
the Cartesian product of the values given for each parameter.  Parameters not
named in a subspace take the space's ``fixed`` value, else the base set's.
Values (file units: kappa N mm/rad, c N mm s/rad) are written as

* a number, ``4e9``, or a list of numbers, ``[4e8, 6e8, 1e9]``;
* a MATLAB range ``"start:step:stop"`` (Table 7.1), e.g. ``"4e9:5e8:6.5e9"``;
  a negative step runs downwards, a range whose step points away from its stop
  is empty and an error;
* a geometric range ``"start:*factor:stop"``, e.g. ``"1:*10:1e10"`` (Table 6.3);
* ``"linspace(a, b, n)"`` or ``"geomspace(a, b, n)"`` (numpy's meaning);
* an interval ``"a..b"`` (no grid: only for ``--method global`` / ``refine``).

A space file is TOML: ``fixed = {c1 = 1.0}`` plus tables ``theta1``, ``theta2``,
... (or an array of tables ``[[theta]]``, or parameters at the top level for a
single subspace); optional ``height``/``load`` say which configuration it is
for.  A file of ``[[parameter_spaces]]`` entries (the model file's layout,
Table 7.1) holds one space per configuration.  ``"table-7.1"`` names the
entries of the model file itself; ``"derived"`` the space of :func:`derived_space`
(Table 7.1's shape around the base parameters), for every mast and configuration;
``"default"`` Table 7.1 where the model file has a valid entry for the configuration,
else the derived space.  ``mastsway space`` prints a space as an editable file; the
format is documented in docs/identification.md.
"""
from __future__ import annotations

import itertools
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from mastsway.errors import MastswayInputError
from mastsway.model.loader import MastModel
from mastsway.model.parameters import Parameters, is_parameter_name

BUILTIN_NAMES = ("table-7.1", "table_7_1", "table7.1")
DERIVED_NAMES = ("derived",)
DEFAULT_NAMES = ("default",)
_NUM = r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*"
_RANGE = re.compile(rf"^{_NUM}:{_NUM}:{_NUM}$")
_GEOM = re.compile(rf"^{_NUM}:\s*\*{_NUM}:{_NUM}$")
_SPACE_FN = re.compile(rf"^\s*(linspace|geomspace)\s*\({_NUM},{_NUM},\s*(\d+)\s*\)\s*$")
_INTERVAL = re.compile(rf"^{_NUM}\.\.{_NUM}$")
_MAX_RANGE = 10_000_000   # values in one range; more is surely a typo


def canonical(value: float) -> float:
    """``value`` rounded to 12 significant digits, so that 6.6e9 + 2 * 2e8 == 7e9."""
    return float(f"{float(value):.12g}")


@dataclass(frozen=True)
class ValueSet:
    """The values of one parameter in one subspace.

    ``values``: the discrete values (file units), in the order written, without
    repeats; ``interval``: (lower, upper) for a continuous range (then
    ``values`` is empty).  ``text``: the spec as written, for messages.
    """

    text: str
    values: tuple[float, ...] = ()
    interval: tuple[float, float] | None = None

    @property
    def size(self) -> int | None:
        """Number of values, None for an interval."""
        return None if self.interval else len(self.values)

    @property
    def lower(self) -> float:
        return self.interval[0] if self.interval else min(self.values)

    @property
    def upper(self) -> float:
        return self.interval[1] if self.interval else max(self.values)

    def contains(self, value: float) -> bool:
        if self.interval:
            return self.interval[0] <= value <= self.interval[1]
        return canonical(value) in self.values


def parse_values(spec, where: str) -> ValueSet:
    """A :class:`ValueSet` from a TOML value (number, list or string); ``where``
    names it in errors (``"space.toml: theta1.kappa1"``)."""
    text = spec if isinstance(spec, str) else repr(spec)
    if isinstance(spec, bool):
        raise MastswayInputError(f"{where} = {text}: expected numbers")
    if isinstance(spec, (int, float)):
        return _discrete(text, [spec], where)
    if isinstance(spec, list):
        if not spec or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in spec):
            raise MastswayInputError(f"{where} = {text}: expected a non-empty list of numbers")
        return _discrete(text, spec, where)
    if not isinstance(spec, str):
        raise MastswayInputError(f"{where} = {text}: expected a number, a list or a range string")
    return _parse_string(spec, where)


def _parse_string(spec: str, where: str) -> ValueSet:
    if m := _INTERVAL.match(spec):
        lo, hi = float(m.group(1)), float(m.group(2))
        if not 0 < lo < hi:
            raise MastswayInputError(f"{where} = {spec!r}: an interval a..b needs 0 < a < b")
        return ValueSet(spec, (), (lo, hi))
    if m := _RANGE.match(spec):
        start, step, stop = (float(m.group(i)) for i in (1, 2, 3))
        if step == 0:
            raise MastswayInputError(f"{where} = {spec!r}: the step is zero")
        count = (stop - start) / step * (1 + 1e-12) + 1e-9
        if not math.isfinite(count):
            _check_n(count, spec, where)
        n = math.floor(count) + 1
        if n <= 0:
            raise MastswayInputError(
                f"{where} = {spec!r}: the range is empty (from {start:g} the step {step:+g} "
                f"moves away from {stop:g}; MATLAB start:step:stop)")
        return _discrete(spec, [start + k * step for k in range(_check_n(n, spec, where))], where)
    if m := _GEOM.match(spec):
        start, factor, stop = (float(m.group(i)) for i in (1, 2, 3))
        if start <= 0 or stop <= 0 or factor <= 0 or factor == 1:
            raise MastswayInputError(f"{where} = {spec!r}: a geometric range start:*factor:stop "
                                     f"needs positive start and stop and a factor other than 1")
        n = math.floor(math.log(stop / start) / math.log(factor) + 1e-9) + 1
        if n <= 0:
            raise MastswayInputError(f"{where} = {spec!r}: the range is empty (the factor "
                                     f"{factor:g} moves away from {stop:g})")
        return _discrete(spec, [start * factor ** k for k in range(_check_n(n, spec, where))], where)
    if m := _SPACE_FN.match(spec):
        fn, a, b, n = m.group(1), float(m.group(2)), float(m.group(3)), int(m.group(4))
        if n < 1 or (fn == "geomspace" and (a <= 0 or b <= 0)):
            raise MastswayInputError(f"{where} = {spec!r}: {fn} needs n >= 1"
                                     + (" and positive ends" if fn == "geomspace" else ""))
        _check_n(n, spec, where)
        vals = ([a] if n == 1 else [a + (b - a) * k / (n - 1) for k in range(n)]) if fn == "linspace" \
            else ([a] if n == 1 else [a * (b / a) ** (k / (n - 1)) for k in range(n)])
        return _discrete(spec, vals, where)
    try:
        return _discrete(spec, [float(spec)], where)
    except ValueError:
        raise MastswayInputError(
            f"{where} = {spec!r}: not a value (expected a number, start:step:stop, "
            f"start:*factor:stop, linspace(a, b, n), geomspace(a, b, n) or a..b)") from None


def _check_n(n: int, spec: str, where: str) -> int:
    if not n <= _MAX_RANGE:                         # also an infinite count (a step of 1e-300)
        raise MastswayInputError(f"{where} = {spec!r}: {n:,} values in one range "
                                 f"(more than {_MAX_RANGE:,}); check the step")
    return n


def _discrete(text: str, values, where: str) -> ValueSet:
    out: list[float] = []
    for v in values:
        v = canonical(v)
        if not math.isfinite(v) or v <= 0:
            raise MastswayInputError(f"{where} = {text}: value {v:g} must be a positive number "
                                     f"(the fit works in log-parameters)")
        if v not in out:
            out.append(v)
    return ValueSet(text, tuple(out))


# ------------------------------------------------------------------ spaces --
@dataclass(frozen=True)
class Subspace:
    """One Theta_j: parameter name -> values (only the names the file gives)."""

    name: str
    values: dict[str, ValueSet]


@dataclass
class ParameterSpace:
    """A space as written: ``fixed`` values and the subspaces of the union."""

    source: str
    fixed: dict[str, float]
    subspaces: list[Subspace]
    height: float | None = None
    load: float | None = None

    def resolve(self, base: Parameters) -> "ResolvedSpace":
        """Complete every subspace to all the mast's parameters (fixed, then ``base``)."""
        names = base.names
        for sub in self.subspaces:
            for n in [*sub.values, *self.fixed]:
                if n not in names:
                    raise MastswayInputError(f"{self.source}: {n}: unknown parameter for this mast "
                                             f"(known: {', '.join(names)})")
        start = {**base.as_dict(), **self.fixed}
        full = []
        for sub in self.subspaces:
            dims = {n: sub.values.get(n) or ValueSet(repr(start[n]), (canonical(start[n]),))
                    for n in names}
            full.append(Subspace(sub.name, dims))
        return ResolvedSpace(self.source, full, {n: canonical(v) for n, v in start.items()})


@dataclass
class ResolvedSpace:
    """A space with every parameter given in every subspace (file units)."""

    source: str
    subspaces: list[Subspace]
    start: dict[str, float]

    @property
    def names(self) -> tuple[str, ...]:
        """The mast's parameter names, kappa1..N, c1..N."""
        return tuple(self.start)

    @property
    def free(self) -> list[str]:
        """Parameters that take more than one value somewhere (thesis order)."""
        return [n for n in self.names
                if any(s.values[n].size != 1 for s in self.subspaces)
                or len({s.values[n].values for s in self.subspaces}) > 1]

    @property
    def has_grid(self) -> bool:
        """False when some parameter is a continuous interval."""
        return all(v.size is not None for s in self.subspaces for v in s.values.values())

    def count(self) -> int:
        """|Theta1 u Theta2 u ...| by inclusion-exclusion (points in several
        subspaces count once); exact, without enumerating."""
        if not self.has_grid:
            raise MastswayInputError(f"{self.source}: {self._interval_names()} is an interval "
                                     f"(a..b), not a grid; use --method global or refine")
        total = 0
        for r in range(1, len(self.subspaces) + 1):
            for group in itertools.combinations(self.subspaces, r):
                size = 1
                for n in self.names:
                    common = set(group[0].values[n].values)
                    for s in group[1:]:
                        common &= set(s.values[n].values)
                    size *= len(common)
                total += size if r % 2 else -size
        return total

    def _interval_names(self) -> str:
        return ", ".join(sorted({f"{s.name}.{n}" for s in self.subspaces
                                 for n, v in s.values.items() if v.size is None}))

    def candidates(self) -> Iterator[dict[str, float]]:
        """Every point of the union once, subspace by subspace (all 8 parameters)."""
        self.count()  # refuses intervals
        for j, sub in enumerate(self.subspaces):
            earlier = self.subspaces[:j]
            for combo in itertools.product(*(sub.values[n].values for n in self.names)):
                point = dict(zip(self.names, combo))
                if not any(all(s.values[n].contains(point[n]) for n in self.names)
                           for s in earlier):
                    yield point

    def bounds(self) -> dict[str, tuple[float, float]]:
        """Envelope (lower, upper) of each free parameter over the union."""
        return {n: (min(s.values[n].lower for s in self.subspaces),
                    max(s.values[n].upper for s in self.subspaces)) for n in self.free}

    def centre(self) -> dict[str, float]:
        """All 8 parameters: the fixed ones, and the geometric middle of each free one's envelope."""
        return {**self.start, **{n: math.sqrt(lo * hi) if lo > 0 else 0.5 * (lo + hi)
                                 for n, (lo, hi) in self.bounds().items()}}

    def describe(self) -> dict:
        """JSON-ready summary: the values of every subspace as written."""
        return {"source": self.source, "free": self.free,
                "subspaces": {s.name: {n: v.text for n, v in s.values.items() if n in self.free}
                              for s in self.subspaces},
                "fixed": {n: v for n, v in self.start.items() if n not in self.free}}


# ----------------------------------------------------------------- derived --
# Table 7.1's shape: its 11 m / 1000 kg space, each range (start:step:stop of Theta1,
# Theta2) written as the Table 7.2 value it brackets at that configuration.  The 500 kg
# entry is not used: as printed, its Theta1 kappa1 range is empty and neither subspace
# contains the Table 7.2 result (c3 = 1.8e10).
_TABLE_7_2_11M_1000KG = {"frame": 4e9, "stage": 1.8e9, "inner": 2e9, "inner_damping": 1e9}
_TABLE_7_1_11M_1000KG = {
    "frame": ((4e9, 5e8, 6.5e9), (6.6e9, 2e8, 7.5e9)),           # kappa1
    "stage": ((4e8, 2e8, 2e9), (1.6e9, 2e8, 2.4e9)),             # kappa2 (middle stages)
    "inner": ((5e8, 5e8, 4e9), (1e8, 1e8, 1e9)),                 # kappa3 (the inner stage)
    "inner_damping": ((2e8, 2e8, 2e9), (2e6, 2e6, 2e7)),         # c3 (the inner stage)
}
#: (start, step, stop) of Theta1 and Theta2 as factors of the base value, per role
TABLE_7_1_SHAPE = {role: tuple(tuple(v / _TABLE_7_2_11M_1000KG[role] for v in rng) for rng in ranges)
                   for role, ranges in _TABLE_7_1_11M_1000KG.items()}
#: damping of the mast frame and the other stages, fixed (Table 7.1: c1 = c2 = 1), N mm s/rad
FIXED_DAMPING = 1.0


def number_text(value: float) -> str:
    """``value`` as a short TOML/range literal: 4e9, 1.625e9, 2.5e-1."""
    mantissa, exponent = f"{canonical(value):.11e}".split("e")
    mantissa = mantissa.rstrip("0").rstrip(".")
    if int(exponent) == 0:
        return repr(float(mantissa))
    return f"{mantissa}e{int(exponent)}"


def joint_roles(model: MastModel) -> dict[str, str]:
    """Role of each parameter's joint in Table 7.1's shape, by index: ``frame`` (j1, the
    revolute mast frame), ``stage`` (a stage on rollers other than the innermost),
    ``inner`` (the innermost stage), ``held`` (the fork carriage and anything else:
    kept at the base values)."""
    joints = model.data["joints"]
    kinds = []
    for name in model.joint_names:
        j = joints[name]
        kinds.append("frame" if j.get("type") == "revolute" and "frame" not in kinds
                     else "stage" if j.get("slide") == "stage" else "held")
    if "stage" in kinds:
        kinds[len(kinds) - 1 - kinds[::-1].index("stage")] = "inner"
    return {str(i): k for i, k in enumerate(kinds, start=1)}


def derived_space(model: MastModel, base: Parameters, height: float | None = None,
                  load: float | None = None, base_name: str = "the base parameters") -> dict:
    """The default space of any mast and configuration: Table 7.1's shape around ``base``
    (a TOML-ready table, the space-file format).

    Free, as in Table 7.1: the stiffness of the mast frame and of every stage, and the
    damping of the innermost stage; the frame's and the other stages' damping fixed at
    1 N mm s/rad (Table 7.1) or, for a model with a ``[build]`` (whose physical joint model
    gives every stage its roller damping), at ``base``; the fork carriage's joint kept at
    ``base``.  Each free parameter's
    Theta1 and Theta2 ranges are Table 7.1's (11 m / 1000 kg) scaled by the ratio of its
    base value (rounded to 3 significant digits) to Table 7.2's value there, so that
    ``base`` = Table 7.2 at 11 m / 1000 kg gives Table 7.1 itself (6820 candidates).
    """
    roles = joint_roles(model)
    if "frame" not in roles.values() or "inner" not in roles.values():
        raise MastswayInputError(f"{model.source}: no default parameter space (Table 7.1's shape "
                                 f"needs a revolute mast frame and a stage joint); give --space FILE")
    values = base.as_dict()
    fixed, theta = {}, ({}, {})
    for i, role in roles.items():
        free = [(f"kappa{i}", role)] if role in ("frame", "stage", "inner") else []
        if role == "inner":
            free.append((f"c{i}", "inner_damping"))
        elif role in ("frame", "stage"):
            fixed[f"c{i}"] = float(f"{values[f'c{i}']:.3g}") if "build" in model.data else FIXED_DAMPING
        for name, shape in free:
            centre = float(f"{values[name]:.3g}")
            if not (math.isfinite(centre) and centre > 0):
                raise MastswayInputError(f"{base_name}: {name} = {values[name]!r}: a default space "
                                         f"needs a positive base value to scale Table 7.1 around")
            for sub, factors in zip(theta, TABLE_7_1_SHAPE[shape]):
                sub[name] = ":".join(number_text(f * centre) for f in factors)
    entry: dict = {}
    if height is not None:
        entry["height"] = float(height)
    if load is not None:
        entry["load"] = float(load)
    entry["description"] = (f"derived: Table 7.1's shape (11 m / 1000 kg) scaled around {base_name} "
                            f"of {model.name}")
    entry["fixed"] = fixed
    entry["theta1"], entry["theta2"] = theta
    return entry


def space_text(entry: dict, header: str = "") -> str:
    """A space table as an editable TOML file (``--space FILE`` reads it back)."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    lines += ["# Values (file units: kappa N mm/rad, c N mm s/rad): a number, a list [a, b],",
              "# \"start:step:stop\" (MATLAB), \"start:*factor:stop\", \"linspace(a, b, n)\",",
              "# \"geomspace(a, b, n)\" or an interval \"a..b\" (refine and global only).",
              "# Theta = theta1 u theta2 u ...; a parameter named nowhere keeps its base value.",
              "# Format: docs/identification.md."]
    for key in ("height", "load"):
        if key in entry:
            lines.append(f"{key} = {entry[key]!r}" + ("   # mm" if key == "height" else "   # kg"))
    if "description" in entry:
        lines.append(f"description = {_toml_string(entry['description'])}")
    tables = [(k, v) for k, v in entry.items() if isinstance(v, dict)]
    for key, table in tables:
        lines += ["", f"[{key}]"]
        for name, value in table.items():
            text = _toml_string(value) if isinstance(value, str) else (
                "[" + ", ".join(number_text(v) for v in value) + "]" if isinstance(value, list)
                else number_text(value))
            lines.append(f"{name} = {text}")
    return "\n".join(lines) + "\n"


def _toml_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


# ----------------------------------------------------------------- loading --
def load_space(spec: str | Path, model: MastModel, height: float, load: float,
               base: Parameters | None = None, base_name: str = "the base parameters") -> ParameterSpace:
    """The space for (``height`` mm, ``load`` kg): ``"table-7.1"`` (the model's
    ``[[parameter_spaces]]``), ``"derived"`` (:func:`derived_space` around ``base``,
    named ``base_name`` in its source), ``"default"`` (Table 7.1 where the model has a
    valid entry for the configuration, else derived) or a space file."""
    name = str(spec).lower()
    if name in DERIVED_NAMES + DEFAULT_NAMES:
        if base is None:
            raise ValueError("a derived space needs the base parameters")
        note = ""
        if name in DEFAULT_NAMES and model.data.get("parameter_spaces"):
            try:
                return load_space("table-7.1", model, height, load)
            except MastswayInputError as exc:
                if "no parameter space for" not in str(exc):
                    note = f"; Table 7.1's entry is not usable: {exc}"
        entry = derived_space(model, base, height, load, base_name)
        return parse_space(entry, f"derived from {base_name} (Table 7.1's shape){note}")
    if name in BUILTIN_NAMES:
        entries = model.data.get("parameter_spaces") or []
        source = f"table-7.1 ({model.source})"
        if not entries:
            raise MastswayInputError.of("space", 'table-7.1', f"{model.source} has no [[parameter_spaces]] "
                                                              f"(--space default derives one from the base parameters)")
    else:
        path = Path(spec)
        source = str(path)
        from mastsway.files.inputs import read_text

        try:
            data = tomllib.loads(read_text(path, what="parameter-space file"))
        except tomllib.TOMLDecodeError as exc:
            raise MastswayInputError.of("space", f"{source}", f"malformed TOML: {exc}") from None
        entries = data["parameter_spaces"] if "parameter_spaces" in data else [data]
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise MastswayInputError(f"{source}: parameter_spaces must be an array of tables")
    for i, e in enumerate(entries):
        for key in ("height", "load"):
            value = e.get(key)
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))
                                      or not math.isfinite(value)):
                raise MastswayInputError(f"{source}: parameter_spaces[{i}].{key} = {value!r}: expected a number "
                                         f"({'mm' if key == 'height' else 'kg'})")
    entry = _select(entries, height, load, source)
    where = source if len(entries) == 1 else f"{source} [{height:g} mm, {load:g} kg]"
    return parse_space(entry, where)


def _select(entries: list[dict], height: float, load: float, source: str) -> dict:
    for e in entries:
        h, m = e.get("height"), e.get("load")
        if (h is None or abs(float(h) - height) < 0.5) and (m is None or abs(float(m) - load) < 0.5):
            return e
    have = ", ".join(f"{e.get('height', 0):g} mm/{e.get('load', 0):g} kg" for e in entries)
    raise MastswayInputError(f"{source}: no parameter space for height={height:g} mm, "
                             f"load={load:g} kg (it has {have}; --space default derives one "
                             f"from the base parameters)")


def parse_space(entry: dict, source: str) -> ParameterSpace:
    """A :class:`ParameterSpace` from one TOML table (see the module docstring)."""
    fixed = {}
    if not isinstance(entry.get("fixed") or {}, dict):
        raise MastswayInputError(f"{source}: fixed = {entry['fixed']!r}: expected a table of parameter values")
    for name, value in (entry.get("fixed") or {}).items():
        _known(name, source, "fixed")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
            raise MastswayInputError(f"{source}: fixed.{name} = {value!r}: expected a number >= 0")
        fixed[name] = float(value)
    tables, top = [], {}
    for key, value in entry.items():
        if key in ("height", "load", "fixed", "name", "description"):
            continue
        if key == "theta" and isinstance(value, list):
            tables += [(f"theta[{i}]", t) for i, t in enumerate(value)]
        elif key.startswith("theta") and isinstance(value, dict):
            tables.append((key, value))
        elif is_parameter_name(key):
            top[key] = value
        else:
            _known(key, source, "")
    if top and tables:
        raise MastswayInputError(f"{source}: give parameters either at the top level or in "
                                 f"theta tables, not both ({', '.join(top)})")
    if top:
        tables = [("theta", top)]
    if not tables:
        raise MastswayInputError(f"{source}: the space has no parameters to vary "
                                 f"(expected theta1 = {{kappa1 = \"a:step:b\", ...}})")
    subspaces = []
    for name, table in tables:
        values = {}
        for pname, spec in table.items():
            _known(pname, source, name)
            if pname in fixed:
                raise MastswayInputError(f"{source}: {pname} is both fixed and in {name}")
            values[pname] = parse_values(spec, f"{source}: {name}.{pname}")
        subspaces.append(Subspace(name, values))
    h, m = entry.get("height"), entry.get("load")
    return ParameterSpace(source, fixed, subspaces, None if h is None else float(h),
                          None if m is None else float(m))


def _known(name: str, source: str, table: str) -> None:
    if not is_parameter_name(name):
        where = f"{table}.{name}" if table else name
        raise MastswayInputError(f"{source}: {where}: unknown parameter {name!r} "
                                 f"(known: kappa1..kappaN, c1..cN)")


def check_size(n: int, limit: int, confirmed: bool, source: str) -> None:
    """Refuse a grid of more than ``limit`` candidates unless ``confirmed`` (--yes)."""
    if n > limit and not confirmed:
        raise MastswayInputError(f"{source}: the space has {n:,} candidates (more than "
                                 f"{limit:,}); pass --yes to run them all")


__all__ = ["ValueSet", "Subspace", "ParameterSpace", "ResolvedSpace", "parse_values",
           "parse_space", "load_space", "check_size", "canonical", "derived_space", "space_text",
           "joint_roles", "TABLE_7_1_SHAPE"]
