"""Read, override and validate a mast model file (TOML, thesis units mm kg N s).

``load_model(path=None, sets=())`` returns a validated :class:`MastModel`;
``path=None`` is the built-in thesis mast (``mastsway/data/thesis_mast.toml``,
thesis-mast.toml with a few added keys).  Every problem is reported as one
:class:`~mastsway.errors.MastswayInputError` line naming file, field and value.
"""
from __future__ import annotations

import copy
import math
import re
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from mastsway.errors import MastswayInputError

BUILTIN = "built-in thesis mast"
PARAMETER_NAMES = ("kappa1", "kappa2", "kappa3", "kappa4", "c1", "c2", "c3", "c4")
# the Triplex HiLo topology: body -> kinematic frame (kernel numbering)
BODY_FRAMES = {"reach_carriage": 0, "mast_frame": 1, "middle_guide": 2, "inner_guide": 3,
               "init_lift_piston": 4, "forks": 5, "load": 5}
JOINTS = {"j1": ("reach_carriage", "mast_frame", "revolute"),
          "j2": ("mast_frame", "middle_guide", "revolute_prismatic"),
          "j3": ("middle_guide", "inner_guide", "revolute_prismatic"),
          "j4": ("inner_guide", "forks", "revolute_prismatic"),
          "piston": ("inner_guide", "init_lift_piston", "translational")}
SECTIONS = {"model", "units", "gravity", "bodies", "rollers", "joints", "clearance", "lift",
            "chains", "motions", "pull", "script", "markers", "parameters",
            "parameter_analysis", "parameter_spaces", "criterion", "test_matrix",
            "mast_catalog", "solver"}
REQUIRED = SECTIONS - {"model", "rollers", "parameter_analysis", "parameter_spaces",
                       "criterion", "test_matrix", "mast_catalog"}
_STEP_RE = re.compile(r"^\s*(STEP5?)\s*\(\s*time\s*,([^,]+),([^,]+),([^,]+),(.+)\)\s*$")


@dataclass
class MastModel:
    """A validated model file: ``data`` is the TOML tree in file units."""

    data: dict
    source: str
    parameter_overrides: dict

    def field(self, dotted: str):
        """The value at a dotted path, e.g. ``"clearance.alpha"``."""
        node = self.data
        for part in dotted.split("."):
            node = node[part]
        return node


def load_model(path: str | Path | None = None, sets: tuple[str, ...] | list[str] = ()) -> MastModel:
    """Load a model file (or the built-in mast), apply ``--set`` overrides, validate."""
    if path is None:
        text = resources.files("mastsway").joinpath("data/thesis_mast.toml").read_text()
        source = BUILTIN
    else:
        source = str(path)
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise MastswayInputError(f"{source}: cannot read model file ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MastswayInputError(f"{source}: malformed TOML: {exc}") from None
    model = MastModel(data, source, {})
    for item in sets:
        apply_set(model, item)
    validate(model)
    return model


def apply_set(model: MastModel, item: str) -> None:
    """Apply one ``NAME=VALUE`` override (a parameter name or a dotted field)."""
    name, sep, raw = item.partition("=")
    name = name.strip()
    if not sep or not name:
        raise MastswayInputError(f"--set {item!r}: expected NAME=VALUE")
    value = _parse_value(raw.strip())
    if name in PARAMETER_NAMES:
        if not _is_number(value):
            raise MastswayInputError(f"--set {name}={raw}: not a number")
        model.parameter_overrides[name] = float(value)
        return
    parts = name.split(".")
    node = model.data
    for depth, part in enumerate(parts[:-1]):
        if not isinstance(node, dict) or part not in node:
            raise MastswayInputError(f"--set {name}={raw}: unknown field {'.'.join(parts[:depth + 1])!r}")
        node = node[part]
    if not isinstance(node, dict) or parts[-1] not in node:
        raise MastswayInputError(f"--set {name}={raw}: unknown field {name!r}")
    old = node[parts[-1]]
    if _is_number(old) and not _is_number(value):
        raise MastswayInputError(f"--set {name}={raw}: not a number")
    if isinstance(old, list) and not isinstance(value, list):
        raise MastswayInputError(f"--set {name}={raw}: expected a list like {old!r}")
    node[parts[-1]] = float(value) if _is_number(old) and not isinstance(old, bool) else value


def _parse_value(raw: str):
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


# ------------------------------------------------------------------ checks --
class _Checker:
    def __init__(self, model: MastModel):
        self.src = model.source
        self.data = model.data

    def fail(self, field: str, value, reason: str):
        raise MastswayInputError(f"{self.src}: {field} = {_short(value)}: {reason}")

    def get(self, dotted: str, required: bool = True):
        node = self.data
        for part in dotted.split("."):
            if not isinstance(node, dict) or part not in node:
                if required:
                    raise MastswayInputError(f"{self.src}: missing field {dotted!r}")
                return None
            node = node[part]
        return node

    def number(self, dotted: str, minimum: float | None = None, strict: bool = False,
               required: bool = True):
        v = self.get(dotted, required)
        if v is None:
            return None
        if not _is_number(v) or not math.isfinite(v):
            self.fail(dotted, v, "not a finite number")
        if minimum is not None and (v < minimum or (strict and v == minimum)):
            self.fail(dotted, v, f"must be {'>' if strict else '>='} {minimum:g}")
        return float(v)

    def vector(self, dotted: str, n: int = 3, value=None):
        v = self.get(dotted) if value is None else value
        if not (isinstance(v, list) and len(v) == n and all(_is_number(x) for x in v)):
            self.fail(dotted, v, f"expected a list of {n} numbers")
        return v

    def point(self, dotted: str, value):
        if not (isinstance(value, list) and len(value) == 4 and isinstance(value[0], str)
                and all(_is_number(x) for x in value[1:])):
            self.fail(dotted, value, "expected [body, x, y, z]")
        if value[0] not in BODY_FRAMES:
            self.fail(dotted, value[0], f"unknown body (known: {', '.join(BODY_FRAMES)})")

    def keys(self, dotted: str, allowed: set[str]):
        node = self.get(dotted)
        if not isinstance(node, dict):
            self.fail(dotted, node, "expected a table")
        for key in node:
            if key not in allowed:
                raise MastswayInputError(f"{self.src}: unknown field {dotted + '.' + key!r}")


def _short(value) -> str:
    text = repr(value)
    return text if len(text) < 60 else text[:57] + "..."


def validate(model: MastModel) -> None:
    """Check every field the simulator uses; raise on the first problem."""
    c = _Checker(model)
    for key in model.data:
        if key not in SECTIONS:
            raise MastswayInputError(f"{c.src}: unknown section [{key}]")
    for key in sorted(REQUIRED):
        c.get(key)
    units = c.get("units")
    for k, want in (("length", "mm"), ("mass", "kg"), ("force", "N"), ("time", "s")):
        if units.get(k) != want:
            c.fail(f"units.{k}", units.get(k), f"mastsway model files use {want}")
    c.vector("gravity.vector")
    _check_bodies(c)
    _check_joints(c)
    c.keys("clearance", {"alpha", "penetration_full_damping_deg", "exponent", "theta_c_j1", "theta_c_j4"})
    c.number("clearance.alpha", 0.0)
    c.number("clearance.penetration_full_damping_deg", 0.0, strict=True)
    c.number("clearance.exponent", 0.0, strict=True)
    c.number("clearance.theta_c_j1", 0.0)
    c.number("clearance.theta_c_j4", 0.0)
    _check_lift(c)
    _check_chains(c)
    _check_motions(c)
    _check_pull(c)
    _check_markers(c)
    _check_parameters(c, model)
    for key in ("rtol", "fit_rtol", "fit_accuracy", "atol_angle", "atol_slide", "atol_rate", "max_step", "static_tol"):
        c.number(f"solver.{key}", 0.0, strict=True)
    from mastsway.simulation.script import parse_script  # local: script imports model names

    parse_script(c.get("script.steps"), c.src, model)


def _check_bodies(c: _Checker) -> None:
    bodies = c.get("bodies")
    for name in bodies:
        if name not in BODY_FRAMES:
            raise MastswayInputError(f"{c.src}: unknown body bodies.{name} (the Triplex HiLo model has "
                                     f"{', '.join(BODY_FRAMES)})")
    for name in BODY_FRAMES:
        c.get(f"bodies.{name}")
        c.keys(f"bodies.{name}", {"mass", "cm", "grounded", "inertia_y", "inertia_y_per_kg"})
        c.number(f"bodies.{name}.mass", 0.0, strict=(name != "load"))
        c.vector(f"bodies.{name}.cm")
        if name == "reach_carriage":
            continue
        key = "inertia_y_per_kg" if name == "load" else "inertia_y"
        c.number(f"bodies.{name}.{key}", 0.0, strict=True)


def _check_joints(c: _Checker) -> None:
    c.keys("joints", set(JOINTS))
    for name, (parent, child, kind) in JOINTS.items():
        c.keys(f"joints.{name}", {"type", "parent", "child", "location"})
        for key, want in (("parent", parent), ("child", child), ("type", kind)):
            got = c.get(f"joints.{name}.{key}")
            if got != want:
                c.fail(f"joints.{name}.{key}", got, f"the Triplex HiLo topology needs {want!r}")
        c.vector(f"joints.{name}.location")


def _check_lift(c: _Checker) -> None:
    h_min = c.number("lift.h_min")
    h_f = c.number("lift.h_f")
    h_max = c.number("lift.h_max")
    d_max = c.number("lift.d_max", 0.0, strict=True)
    if not h_min < h_f < h_max:
        c.fail("lift.h_f", h_f, f"need h_min ({h_min:g}) < h_f < h_max ({h_max:g})")
    if d_max - (h_max - h_f) / 2 <= 0:
        c.fail("lift.d_max", d_max, "roller overlap d_min = d_max - (h_max - h_f)/2 must stay > 0")


def _check_chains(c: _Checker) -> None:
    chains = c.get("chains")
    if not chains:
        c.fail("chains", chains, "at least one chain is needed")
    for name, chain in chains.items():
        c.keys(f"chains.{name}", {"EA", "L0", "segments"})
        c.number(f"chains.{name}.EA", 0.0, strict=True)
        c.number(f"chains.{name}.L0", 0.0, strict=True)
        segs = c.get(f"chains.{name}.segments")
        if not isinstance(segs, list) or not segs:
            c.fail(f"chains.{name}.segments", segs, "expected a list of [point, point] pairs")
        for i, seg in enumerate(segs):
            if not (isinstance(seg, list) and len(seg) == 2):
                c.fail(f"chains.{name}.segments[{i}]", seg, "expected [point, point]")
            for end in seg:
                c.point(f"chains.{name}.segments[{i}]", end)


def parse_step(text: str):
    """Parse ``STEP5(time, t0, h0, t1, expr)`` into (kind, t0, h0, t1, expr)."""
    m = _STEP_RE.match(text) if isinstance(text, str) else None
    if not m:
        return None
    try:
        t0, h0, t1 = (float(m.group(i)) for i in (2, 3, 4))
    except ValueError:
        return None
    return m.group(1), t0, h0, t1, m.group(5).strip()


def _check_motions(c: _Checker) -> None:
    c.keys("motions", {"free_lift", "main", "locks"})
    for name, expr in (("free_lift", "x_f"), ("main", "x_m/2")):
        text = c.get(f"motions.{name}")
        parsed = parse_step(text)
        if not parsed or parsed[0] != "STEP5" or parsed[4].replace(" ", "") != expr or parsed[3] <= parsed[1]:
            c.fail(f"motions.{name}", text, f"expected STEP5(time, t0, 0, t1, {expr}) with t1 > t0")
    locks = c.get("motions.locks")
    if not isinstance(locks, list) or any(j not in ("j1", "j2", "j3", "j4") for j in locks):
        c.fail("motions.locks", locks, "expected a list of revolute joints j1..j4")


def _check_pull(c: _Checker) -> None:
    c.keys("pull", {"body", "point", "direction", "magnitude", "profile"})
    body = c.get("pull.body")
    if body not in BODY_FRAMES:
        c.fail("pull.body", body, "unknown body")
    c.vector("pull.point")
    d = c.vector("pull.direction")
    if math.hypot(d[0], d[2]) == 0:
        c.fail("pull.direction", d, "needs an x or z component")
    c.number("pull.magnitude", 0.0)
    parsed = parse_step(c.get("pull.profile"))
    if not parsed or parsed[0] != "STEP5" or parsed[4] != "F" or parsed[3] <= parsed[1]:
        c.fail("pull.profile", c.get("pull.profile"), "expected STEP5(time, t0, 0, t1, F)")


def _check_markers(c: _Checker) -> None:
    markers = c.get("markers")
    if not markers:
        c.fail("markers", markers, "at least one marker is needed")
    for name, value in markers.items():
        c.point(f"markers.{name}", value)


def _check_parameters(c: _Checker, model: MastModel) -> None:
    def check_set(dotted: str, entry: dict):
        for key in ("kappa", "c"):
            v = entry.get(key)
            c.vector(f"{dotted}.{key}", 4, v)
            for i, x in enumerate(v):
                if x < 0:
                    c.fail(f"{dotted}.{key}[{i}]", x, "must be >= 0")

    check_set("parameters.table_6_1", c.get("parameters.table_6_1"))
    for i, entry in enumerate(c.get("parameters.table_7_2", required=False) or []):
        check_set(f"parameters.table_7_2[{i}]", entry)
    for name, value in model.parameter_overrides.items():
        if value < 0:
            raise MastswayInputError(f"--set {name}={value:g}: must be >= 0")


def copy_model(model: MastModel) -> MastModel:
    """An independent copy (overrides included)."""
    return MastModel(copy.deepcopy(model.data), model.source, dict(model.parameter_overrides))
