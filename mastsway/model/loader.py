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
import warnings
from dataclasses import dataclass
from pathlib import Path

from mastsway.errors import MastswayInputError
from mastsway.files.inputs import read_text
from mastsway.model.torsion import is_parameter_name, parameter_names

BUILTIN = "built-in thesis mast"
# the thesis mast's parameter names (Triplex: four revolute joints); a model's own are
# MastModel.parameter_names
PARAMETER_NAMES = ("kappa1", "kappa2", "kappa3", "kappa4", "c1", "c2", "c3", "c4")
JOINT_TYPES = ("revolute", "revolute_prismatic", "translational")
SLIDES = ("stage", "free", "free_lift")
LIFT_SCHEMES = ("hilo", "tele")
MAST_TYPES = ("duplex-tele", "triplex-tele", "triplex-hilo", "quad-tele", "quad-hilo")
SECTIONS = {"mast", "units", "gravity", "bodies", "rollers", "joints", "clearance", "lift",
            "chains", "motions", "pull", "script", "markers", "parameters",
            "parameter_analysis", "parameter_spaces", "criterion", "test_matrix",
            "mast_catalog", "solver", "build", "capacity", "joint_model"}
REQUIRED = SECTIONS - {"mast", "rollers", "parameter_analysis", "parameter_spaces",
                       "criterion", "test_matrix", "mast_catalog", "build", "capacity", "joint_model"}
#: the narrowest STEP5 of a model file's motions and pull, s (as physics.expressions.MIN_STEP_WIDTH)
MIN_STEP_WIDTH = 1e-3
#: the largest time or height of a STEP5 there (file units)
MAX_STEP_VALUE = 1e12
_STEP_RE = re.compile(r"^\s*(STEP5?)\s*\(\s*time\s*,([^,]+),([^,]+),([^,]+),(.+)\)\s*$")


@dataclass
class MastModel:
    """A validated model file: ``data`` is the TOML tree in file units."""

    data: dict
    source: str
    parameter_overrides: dict

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The revolute joints (with a torsion element), in file order: j1 .. jN."""
        return tuple(n for n, j in self.data["joints"].items() if j.get("type") != "translational")

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """kappa1..kappaN (N mm/rad) and c1..cN (N mm s/rad), one pair per revolute joint."""
        return parameter_names(len(self.joint_names))

    @property
    def name(self) -> str:
        """The mast's name ([mast] name, else the file)."""
        return str(self.data.get("mast", {}).get("name", self.source))

    def field(self, dotted: str):
        """The value at a dotted path, e.g. ``"clearance.alpha"``."""
        node = self.data
        for part in dotted.split("."):
            node = node[part]
        return node


#: integrators "auto" chooses from for a fit ([solver].fit_method; simulation.simulate.INTEGRATORS):
#: calibration picks the cheaper one
FIT_METHODS = ("rosenbrock", "bdf")
#: and RODAS4, on request only: with steps longer than the Rosenbrock's (``fit_max_step``) it is
#: cheaper on loaded masts, but biases the demo campaign's fits (see the README)
FIT_METHOD_CHOICES = ("rosenbrock", "rodas", "bdf", "auto")
#: optional [solver] fields and their values when a model file leaves them out
SOLVER_DEFAULTS = {"fit_method": "auto"}
#: [solver] absolute tolerances: field -> (unit, loosest value within the stated accuracy, largest
#: value accepted).  Up to the first the scripted sway stays within 0.005 mm of an rtol 1e-8 run
#: (measured: 11 m / 1000 kg and 7 m / 500 kg, each tolerance alone at 100 times the built-in
#: masts' 1e-8 rad, 1e-3 mm, 1e-5 rad/s); a looser one is warned about.  Beyond the second a
#: tolerance is larger than what it measures (joint angles ~1e-3 rad, fork slide and chain
#: stretch ~1 mm, rates ~0.1 rad/s), so it controls nothing: refused (at atol_rate = 1e9 the
#: integrator divided by zero).
ATOL_BOUNDS = {"atol_angle": ("rad", 1e-6, 1e-2), "atol_slide": ("mm", 0.1, 100.0),
               "atol_rate": ("rad/s (mm/s for a slide)", 1e-3, 10.0)}


def load_model(path: str | Path | None = None, sets: tuple[str, ...] | list[str] = (),
               mast: str | None = None) -> MastModel:
    """Load a model file, or the built-in mast ``mast`` (default: the thesis mast), apply
    ``--set`` overrides, validate."""
    if path is not None and mast is not None:
        raise MastswayInputError("path and mast: give one of them (a model file or a built-in mast)")
    if path is not None and str(path).startswith("mast:"):
        path, mast = None, str(path)[5:]
    if path is None:
        from mastsway.model.library import builtin_mast_text

        text, source = builtin_mast_text(mast)
    else:
        source = str(path)
        text = read_text(path, what="model file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MastswayInputError(f"{source}: malformed TOML: {exc}") from None
    if "build" in data and "bodies" not in data:     # a build description: generate its model
        data = _generated(data, source)
    if isinstance(data.get("solver"), dict):
        for key, value in SOLVER_DEFAULTS.items():
            data["solver"].setdefault(key, value)
        if _is_number(data["solver"].get("max_step")):     # fits step as far unless told otherwise
            data["solver"].setdefault("fit_max_step", data["solver"]["max_step"])
    model = MastModel(data, source, {})
    for item in sets:
        apply_set(model, item)
    validate(model)
    return model


def _generated(description: dict, source: str) -> dict:
    """The model of a file holding only a [build] (and optionally [mast] name, [joint_model])."""
    from mastsway.model.build import generate
    from mastsway.model.catalogue import complete

    extra = set(description) - {"build", "mast", "joint_model"}
    if extra:
        raise MastswayInputError(f"{source}: [{sorted(extra)[0]}] beside a [build] without [bodies]: a build "
                                 f"description holds [build] (and [mast] name, [joint_model]) only")
    name = description.get("mast", {}).get("name") if isinstance(description.get("mast"), dict) else None
    data = generate(description["build"], source, name)
    if "joint_model" in description:
        data["joint_model"] = description["joint_model"]
    return complete(data)


def apply_set(model: MastModel, item: str) -> None:
    """Apply one ``NAME=VALUE`` override (a parameter name or a dotted field)."""
    name, sep, raw = item.partition("=")
    name = name.strip()
    if not sep or not name:
        raise MastswayInputError.of("sets", repr(item), "expected NAME=VALUE")
    value = _parse_value(raw.strip())
    if is_parameter_name(name):
        if not _is_number(value) or not math.isfinite(value):
            raise MastswayInputError.of("sets", f"{name}={raw}", "not a finite number")
        model.parameter_overrides[name] = float(value)
        return
    parts = name.split(".")
    node = model.data
    for depth, part in enumerate(parts[:-1]):
        if not isinstance(node, dict) or part not in node:
            raise MastswayInputError.of("sets", f"{name}={raw}", f"unknown field {'.'.join(parts[:depth + 1])!r}")
        node = node[part]
    if not isinstance(node, dict) or parts[-1] not in node:
        raise MastswayInputError.of("sets", f"{name}={raw}", f"unknown field {name!r}")
    old = node[parts[-1]]
    if isinstance(old, dict) and not isinstance(value, dict):
        raise MastswayInputError.of("sets", f"{name}={raw}", f"{name} is a table; set one of its fields "
                                    f"({', '.join(old)})")
    if _is_number(old) and not (_is_number(value) and math.isfinite(value)):
        raise MastswayInputError.of("sets", f"{name}={raw}", "not a finite number")
    if isinstance(old, list) and not isinstance(value, list):
        raise MastswayInputError.of("sets", f"{name}={raw}", f"expected a list like {_short(old)}")
    if isinstance(old, str) and not isinstance(value, str):
        value = raw                      # a text field takes the text as given (checked by validate)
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
               required: bool = True, maximum: float | None = None):
        v = self.get(dotted, required)
        if v is None:
            return None
        if not _is_number(v) or not math.isfinite(v):
            self.fail(dotted, v, "not a finite number")
        if minimum is not None and (v < minimum or (strict and v == minimum)):
            self.fail(dotted, v, f"must be {'>' if strict else '>='} {minimum:g}")
        if maximum is not None and v > maximum:
            self.fail(dotted, v, f"must be <= {maximum:g}")
        return float(v)

    def vector(self, dotted: str, n: int = 3, value=None):
        v = self.get(dotted) if value is None else value
        if not (isinstance(v, list) and len(v) == n and all(_is_number(x) and math.isfinite(x) for x in v)):
            self.fail(dotted, v, f"expected a list of {n} finite numbers")
        return v

    def body(self, dotted: str, name):
        if not isinstance(name, str):
            self.fail(dotted, name, "expected the name of a body")
        if name not in self.data["bodies"]:
            self.fail(dotted, name, f"unknown body (known: {', '.join(self.data['bodies'])})")

    def point(self, dotted: str, value):
        if not (isinstance(value, list) and len(value) == 4 and isinstance(value[0], str)
                and all(_is_number(x) and math.isfinite(x) for x in value[1:])):
            self.fail(dotted, value, "expected [body, x, y, z] with finite coordinates")
        self.body(dotted, value[0])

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
    """Check every field the simulator uses; raise on the first problem.

    The script is checked where it is run (:mod:`mastsway.simulation.script`).
    """
    c = _Checker(model)
    for key in model.data:
        if key not in SECTIONS:
            raise MastswayInputError(f"{c.src}: unknown section [{key}]")
    for key in sorted(REQUIRED):
        c.get(key)
    for key, value in model.data.items():
        if not isinstance(value, list if key == "parameter_spaces" else dict):
            c.fail(key, value, "expected an array of tables" if key == "parameter_spaces" else "expected a table")
    for key in ("bodies", "joints", "chains", "parameters"):
        allowed = (dict, list) if key == "parameters" else dict     # a parameter set, or a table of them
        for name, value in model.data[key].items():
            if not isinstance(value, allowed):
                c.fail(f"{key}.{name}", value, "expected a table")
    units = c.get("units")
    for k, want in (("length", "mm"), ("mass", "kg"), ("force", "N"), ("time", "s")):
        if units.get(k) != want:
            c.fail(f"units.{k}", units.get(k), f"mastsway model files use {want}")
    _check_mast(c)
    c.vector("gravity.vector")
    _check_bodies(c)
    _check_joints(c)
    c.keys("clearance", {"alpha", "penetration_full_damping_deg", "exponent"}
           | {k for k in c.get("clearance") if k.startswith("theta_c_")})
    c.number("clearance.alpha", 0.0)
    c.number("clearance.penetration_full_damping_deg", 0.0, strict=True)
    c.number("clearance.exponent", 0.0, strict=True)
    for key in c.get("clearance"):
        if key.startswith("theta_c_"):
            c.number(f"clearance.{key}", 0.0, maximum=0.2)
    _check_lift(c)
    _check_chains(c)
    _check_motions(c)
    _check_pull(c)
    _check_markers(c)
    _check_parameters(c, model)
    if "build" in model.data:
        from mastsway.model.build import check_build

        check_build(model.data["build"], c.src)
    if "joint_model" in model.data:
        from mastsway.model.joint_model import check_constants

        check_constants(model.data["joint_model"], c.src)
    if "capacity" in model.data:
        _check_capacity(c)
    if c.get("criterion", required=False) is not None:
        c.number("criterion.window_s", 0.0, strict=True)
        marker = c.get("criterion.marker", required=False)
        if marker is not None and not isinstance(marker, (str, dict)):
            c.fail("criterion.marker", marker, "expected a marker name or a table of weights")
    for name, values in (c.get("parameter_analysis", required=False) or {}).items():
        if not (isinstance(values, list) and all(_is_number(v) and math.isfinite(v) for v in values)):
            c.fail(f"parameter_analysis.{name}", values, "expected a list of finite numbers")
    for key in ("rtol", "fit_rtol", "fit_accuracy", "atol_angle", "atol_slide", "atol_rate", "max_step", "static_tol"):
        c.number(f"solver.{key}", 0.0, strict=True)
    if c.get("solver.fit_max_step", required=False) is not None:
        c.number("solver.fit_max_step", 0.0, strict=True, maximum=1.0)
    if c.get("solver.fit_method", required=False) not in (None, *FIT_METHOD_CHOICES):
        c.fail("solver.fit_method", c.get("solver.fit_method"), f"must be one of {', '.join(FIT_METHOD_CHOICES)}")
    for key, most in (("rtol", 1e-2), ("fit_rtol", 0.1), ("static_tol", 1e-6), ("max_step", 1.0)):
        if c.number(f"solver.{key}") > most:
            c.fail(f"solver.{key}", c.get(f"solver.{key}"),
                   f"must be <= {most:g}: the stated accuracy of the results needs it")
    for key, (unit, loose, most) in ATOL_BOUNDS.items():
        value = c.number(f"solver.{key}")
        if value > most:
            c.fail(f"solver.{key}", c.get(f"solver.{key}"), f"must be <= {most:g} {unit}: a larger absolute "
                   f"tolerance is larger than the quantity it controls")
        if value > loose:
            warnings.warn(f"{c.src}: solver.{key} = {value:g} is looser than {loose:g} {unit}: results may "
                          f"miss the accuracy the README states", UserWarning)


def _check_mast(c: _Checker) -> None:
    if c.get("mast", required=False) is None:
        return
    c.keys("mast", {"name", "type", "class", "rated_load", "heights", "default_parameters", "description"})
    kind = c.get("mast.type", required=False)
    if kind is not None and kind not in MAST_TYPES:
        c.fail("mast.type", kind, f"expected one of {', '.join(MAST_TYPES)}")
    if c.get("mast.rated_load", required=False) is not None:
        c.number("mast.rated_load", 0.0, strict=True)
    heights = c.get("mast.heights", required=False)
    if heights is not None and not (isinstance(heights, list) and heights
                                    and all(_is_number(h) and math.isfinite(h) for h in heights)):
        c.fail("mast.heights", heights, "expected a list of heights in mm")


def ground_body(data: dict) -> str:
    """The grounded body (the reach carriage)."""
    return next(n for n, b in data["bodies"].items() if b.get("grounded"))


def _check_bodies(c: _Checker) -> None:
    bodies = c.get("bodies")
    grounded = [n for n, b in bodies.items() if isinstance(b, dict) and b.get("grounded")]
    if len(grounded) != 1:
        c.fail("bodies", sorted(bodies), "exactly one body needs grounded = true (the reach carriage)")
    if "load" not in bodies:
        raise MastswayInputError(f"{c.src}: missing field 'bodies.load'")
    for name, body in bodies.items():
        c.keys(f"bodies.{name}", {"mass", "cm", "grounded", "inertia_y", "inertia_y_per_kg", "attached_to"})
        c.number(f"bodies.{name}.mass", 0.0, strict=(name != "load"))
        c.vector(f"bodies.{name}.cm")
        if body.get("grounded"):
            continue
        key = "inertia_y_per_kg" if name == "load" else "inertia_y"
        c.number(f"bodies.{name}.{key}", 0.0, strict=True)
        if "attached_to" in body:
            c.body(f"bodies.{name}.attached_to", body["attached_to"])


def _check_joints(c: _Checker) -> None:
    joints = c.get("joints")
    ground = ground_body(c.data)
    moved = {ground}
    for name, joint in joints.items():
        where = f"joints.{name}"
        c.keys(where, {"type", "parent", "child", "location", "slide", "torsion", "rollers"})
        kind = c.get(f"{where}.type")
        if kind not in JOINT_TYPES:
            c.fail(f"{where}.type", kind, f"expected one of {', '.join(JOINT_TYPES)}")
        parent, child = c.get(f"{where}.parent"), c.get(f"{where}.child")
        c.body(f"{where}.parent", parent)
        c.body(f"{where}.child", child)
        if parent not in moved:
            c.fail(f"{where}.parent", parent, "list a body's own joint before the joints that hang from it")
        if child in moved:
            c.fail(f"{where}.child", child, "this body already hangs from another joint (the mast is a tree)")
        moved.add(child)
        c.vector(f"{where}.location")
        slide = joint.get("slide")
        if kind == "revolute" and slide is not None:
            c.fail(f"{where}.slide", slide, "a revolute joint does not slide")
        if kind != "revolute" and slide not in SLIDES:
            c.fail(f"{where}.slide", slide, f"expected one of {', '.join(SLIDES)}")
        if kind == "translational" and slide != "free_lift":
            c.fail(f"{where}.slide", slide, "a translational joint is the free-lift piston: slide = 'free_lift'")
        if kind != "translational":
            _check_torsion(c, name, joint)
        if slide == "stage":
            if "rollers" in joint:
                r = c.vector(f"{where}.rollers", 2)
                if r[0] - r[1] <= 0:
                    c.fail(f"{where}.rollers", r, "the parent's upper roller must sit above the child's lower roller")
            elif c.get("lift.d_max", required=False) is None:
                c.fail(f"{where}.rollers", None, "a stage needs its rollers [upper roller z on the parent, "
                                                 "lower roller z on the stage] (mm)")
        elif "rollers" in joint:
            c.fail(f"{where}.rollers", joint["rollers"], "only stages (slide = 'stage') run on rollers")
    for name, body in c.get("bodies").items():
        if name not in moved and body.get("attached_to") not in moved:
            c.fail(f"bodies.{name}", name, "no joint moves this body (make it a joint's child or give attached_to)")
    kinds = [j.get("slide") for j in joints.values()]
    if kinds.count("free") != 1:
        c.fail("joints", sorted(joints), "exactly one joint needs slide = 'free' (the fork carriage on its chain)")
    if kinds.count("stage") < 1:
        c.fail("joints", sorted(joints), "a mast needs at least one stage joint (slide = 'stage')")


def _check_torsion(c: _Checker, name: str, joint: dict) -> None:
    t = joint.get("torsion")
    if t is None:
        return
    where = f"joints.{name}.torsion"
    c.keys(where, {"clearance", "damping", "ramp_deg"})
    clr = t.get("clearance")
    if clr is not None and clr != "overlap":
        c.number(f"{where}.clearance", 0.0, maximum=0.2)
    if clr == "overlap" and joint.get("slide") != "stage":
        c.fail(f"{where}.clearance", clr, "only stages have a roller overlap; give theta_c in rad")
    if "damping" in t and not isinstance(t["damping"], bool):
        c.fail(f"{where}.damping", t["damping"], "expected true or false")
    if "ramp_deg" in t:
        c.number(f"{where}.ramp_deg", 0.0, strict=True)


def _check_lift(c: _Checker) -> None:
    scheme = c.get("lift.scheme", required=False) or "hilo"
    if scheme not in LIFT_SCHEMES:
        c.fail("lift.scheme", scheme, f"expected one of {', '.join(LIFT_SCHEMES)}")
    h_min = c.number("lift.h_min")
    h_max = c.number("lift.h_max")
    if c.get("lift.d_max", required=False) is not None:
        c.number("lift.d_max", 0.0, strict=True)
    if scheme == "hilo":
        h_f = c.number("lift.h_f")
        if not h_min < h_f < h_max:
            c.fail("lift.h_f", h_f, f"need h_min ({h_min:g}) < h_f < h_max ({h_max:g})")
        band = c.number("lift.handover_band", 0.0, strict=True, required=False)
        room = 2.0 * min(h_f - h_min, h_max - h_f)
        if band is not None and band > room:
            c.fail("lift.handover_band", band, f"must be <= {room:g} mm (the band h_f +- band/2 "
                                               f"must lie inside [h_min, h_max])")
    elif not h_min < h_max:
        c.fail("lift.h_max", h_max, f"need h_max > h_min ({h_min:g})")
    slides = [j.get("slide") for j in c.get("joints").values()]
    if (scheme == "hilo") != ("free_lift" in slides):
        c.fail("lift.scheme", scheme, "a HiLo mast has a free-lift piston (slide = 'free_lift'), a Tele mast none")
    from mastsway.model.lift import LiftScheme

    lift = LiftScheme.from_data(c.data)
    for name, d_min in lift.minimum_overlaps().items():
        if d_min <= 0:
            c.fail(f"joints.{name}.rollers", c.get(f"joints.{name}.rollers", required=False) or c.get("lift.d_max"),
                   f"at h_max = {h_max:g} mm the roller overlap would be {d_min:g} mm (must stay > 0)")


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
    hilo = (c.get("lift.scheme", required=False) or "hilo") == "hilo"
    for name, expr in (("main", "x_m/2"), ("free_lift", "x_f")):
        if name == "free_lift" and not hilo:
            if "free_lift" in c.get("motions"):
                c.fail("motions.free_lift", c.get("motions.free_lift"), "a Tele mast has no free lift")
            continue
        text = c.get(f"motions.{name}")
        parsed = parse_step(text)
        if not parsed or parsed[0] != "STEP5" or parsed[4].replace(" ", "") != expr or parsed[3] <= parsed[1]:
            c.fail(f"motions.{name}", text, f"expected STEP5(time, t0, 0, t1, {expr}) with t1 > t0")
        _check_step_numbers(c, f"motions.{name}", text, parsed)
    locks = c.get("motions.locks")
    joints = c.data["joints"]
    revolute = [n for n, j in joints.items() if j.get("type") != "translational"]
    if not isinstance(locks, list) or any(j not in revolute for j in locks):
        c.fail("motions.locks", locks, f"expected a list of revolute joints ({', '.join(revolute)})")


def _check_pull(c: _Checker) -> None:
    c.keys("pull", {"body", "point", "direction", "magnitude", "profile"})
    body = c.get("pull.body")
    c.body("pull.body", body)
    if body == ground_body(c.data):
        c.fail("pull.body", body, "the grounded reach carriage cannot be pulled: name a mast body")
    c.vector("pull.point")
    d = c.vector("pull.direction")
    if math.hypot(d[0], d[2]) == 0:
        c.fail("pull.direction", d, "needs an x or z component")
    c.number("pull.magnitude", 0.0)
    parsed = parse_step(c.get("pull.profile"))
    if not parsed or parsed[0] != "STEP5" or parsed[4] != "F" or parsed[3] <= parsed[1]:
        c.fail("pull.profile", c.get("pull.profile"), "expected STEP5(time, t0, 0, t1, F)")
    _check_step_numbers(c, "pull.profile", c.get("pull.profile"), parsed)


def _check_step_numbers(c: _Checker, field: str, text, parsed) -> None:
    _, t0, h0, t1, _ = parsed
    if not all(math.isfinite(v) and abs(v) <= MAX_STEP_VALUE for v in (t0, h0, t1)):
        c.fail(field, text, f"t0, h0 and t1 must be finite numbers of size <= {MAX_STEP_VALUE:g}")
    if t1 - t0 < MIN_STEP_WIDTH:
        c.fail(field, text, f"t1 - t0 = {t1 - t0:.3g} s: at least {MIN_STEP_WIDTH:g} s (a narrower step is an "
                            f"impulse the mast model cannot represent)")


def _check_markers(c: _Checker) -> None:
    markers = c.get("markers")
    if not markers:
        c.fail("markers", markers, "at least one marker is needed")
    for name, value in markers.items():
        c.point(f"markers.{name}", value)


def _check_parameters(c: _Checker, model: MastModel) -> None:
    n = len(model.joint_names)

    def check_set(dotted: str, entry: dict):
        if not isinstance(entry, dict):
            c.fail(dotted, entry, "expected a table with kappa and c")
        for key in ("kappa", "c"):
            v = entry.get(key)
            c.vector(f"{dotted}.{key}", n, v)
            for i, x in enumerate(v):
                if x < 0:
                    c.fail(f"{dotted}.{key}[{i}]", x, "must be >= 0")

    params = c.get("parameters")
    for name, value in params.items():
        if isinstance(value, list):
            for i, entry in enumerate(value):
                check_set(f"parameters.{name}[{i}]", entry)
                for key in ("height", "load"):
                    if not (_is_number(entry.get(key)) and math.isfinite(entry[key])):
                        c.fail(f"parameters.{name}[{i}].{key}", entry.get(key), "not a finite number")
        else:
            check_set(f"parameters.{name}", value)
    default = c.get("mast.default_parameters", required=False)
    default = "table_6_1" if default is None or default == "" else default
    if not isinstance(default, str):
        c.fail("mast.default_parameters", default, f"expected the name of a set in [parameters] ({', '.join(params)})")
    if default == "physical" and "build" not in c.data:
        c.fail("mast.default_parameters", default, "the physical joint model needs a [build]")
    if default != "physical" and default.replace("-", "_").replace(".", "_") not in params:
        c.fail("mast.default_parameters", default, f"no such set in [parameters] ({', '.join(params)})")
    names = model.parameter_names
    for name, value in model.parameter_overrides.items():
        if name not in names:
            raise MastswayInputError.of("sets", f"{name}={value:g}", f"unknown parameter for this mast "
                                        f"(known: {', '.join(names)})")
        if value < 0:
            raise MastswayInputError.of("sets", f"{name}={value:g}", "must be >= 0")


def _check_capacity(c: _Checker) -> None:
    chart = c.get("capacity.chart")
    if not (isinstance(chart, list) and chart and all(
            isinstance(r, list) and len(r) == 2 and all(_is_number(x) and math.isfinite(x) and x >= 0 for x in r)
            for r in chart)):
        c.fail("capacity.chart", chart, "expected [[height_mm, load_kg], ...] with numbers >= 0")
    heights = [r[0] for r in chart]
    if heights != sorted(heights):
        c.fail("capacity.chart", chart, "heights must ascend")


def copy_model(model: MastModel) -> MastModel:
    """An independent copy (overrides included)."""
    return MastModel(copy.deepcopy(model.data), model.source, dict(model.parameter_overrides))
