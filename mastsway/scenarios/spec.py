"""Scenario files: what happens to the mast, independent of which mast it is.

A :class:`Scenario` is the PyBaMM "experiment" of mastsway: script steps and
prescribed motions that know no model until they are bound to a
configuration (``scenario.bind(system)`` -> ``system.with_motions(...)``).
A scenario file (TOML, thesis units mm, rad, s)::

    description = "Reach out 600 mm ..."

    [parameters]            # named constants, usable in every expression below
    travel = 600.0          # mm  (a number, or a constant expression of the
    speed = 200.0           # mm/s  parameters above it and of height, h_min,
    duration = "travel / speed"   #  h_max (mm) and load (kg) of the configuration)

    [presets.floor_class]   # named sets of parameter values, one chosen by name
    default = "FM2"
    FM1 = { elevation_per_m = 1.5 }
    FM2 = { elevation_per_m = 2.1667 }

    [script]
    steps = ["DEACTIVATE/GFORCE, pull", "SIMULATE/STATIC", ...]   # as in a model file

    [base]                  # reach-carriage motion (see mastsway.scenarios.motions)
    x = "STEP5(time, 8, 0, 8 + duration, travel)"           # mm
    z = "0"                                                 # mm
    pitch = "0"                                             # rad, positive tilts forward
    pivot = [0.0, 0.0]                                      # mm, centre of the pitch rotation

    [lift]                  # fork-height command: trapezoid from the configuration's height
    target = "height + 1000"    # mm
    speed = 500.0               # mm/s
    accel = 1000.0              # mm/s^2
    start = 8.0                 # s

``--set scenario.NAME=VALUE`` on the command line sets a parameter (a number)
or chooses a preset (``--set scenario.floor_class=DM1``); values resolve in
the order: parameter defaults, chosen presets, ``--set`` values, then the
expressions of the parameters in file order.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

from mastsway.errors import MastswayInputError
from mastsway.physics.expressions import Expression
from mastsway.scenarios.motions import BASE_CHANNELS, ChannelBuilder, Motions

SECTIONS = {"description", "parameters", "presets", "script", "base", "lift"}
BUILTINS = ("height", "h_min", "h_max", "load")
SET_PREFIX = "scenario."
LIBRARY = "library"


@dataclass(frozen=True)
class Preset:
    """A named choice of parameter values: ``options`` name -> {parameter: value}."""

    default: str
    options: dict[str, dict]


@dataclass(frozen=True)
class Scenario:
    """Script steps and prescribed motions, not yet bound to a mast.

    parameters: name -> default (a number or a constant expression string),
    in file order; presets: name -> :class:`Preset`; steps: the script step
    strings; base: channel (x, z, pitch) -> its entry; pivot: [x, z] mm
    entries or None; lift: the ``[lift]`` table or None; settings: the
    ``--set`` values (parameter -> number, preset -> option name).
    """

    name: str
    source: str
    description: str
    parameters: dict
    presets: dict
    steps: list
    base: dict
    pivot: list | None
    lift: dict | None
    folder: Path
    settings: dict = field(default_factory=dict)

    # ------------------------------------------------------------ settings --
    def with_settings(self, items) -> "Scenario":
        """A copy with ``NAME=VALUE`` settings (``scenario.`` prefix optional) applied."""
        settings = dict(self.settings)
        for item in items:
            text = item[len(SET_PREFIX):] if item.startswith(SET_PREFIX) else item
            name, sep, raw = text.partition("=")
            name, raw = name.strip(), raw.strip()
            shown = f"{SET_PREFIX}{text}"
            if not sep or not name:
                raise MastswayInputError.of("sets", shown, f"expected {SET_PREFIX}NAME=VALUE")
            if name in self.presets:
                options = self.presets[name].options
                if raw not in options:
                    raise MastswayInputError.of("sets", shown, f"unknown {name} {raw!r} (known: {', '.join(options)})")
                settings[name] = raw
            elif name in self.parameters:
                try:
                    settings[name] = float(raw)
                except ValueError:
                    raise MastswayInputError.of("sets", shown, "not a number") from None
            else:
                known = ", ".join(list(self.parameters) + list(self.presets)) or "none"
                raise MastswayInputError.of("sets", shown, f"scenario {self.name!r} has no parameter or preset "
                                            f"{name!r} (known: {known})")
        return replace(self, settings=settings)

    # ------------------------------------------------------------ binding --
    def script(self, model) -> list:
        """The parsed script steps for ``model`` (:class:`mastsway.simulation.script.Step`)."""
        from mastsway.simulation.script import parse_script

        return parse_script(self.steps, self.source, model)

    def duration(self, model) -> float:
        """Script time at the end of the last step, s."""
        return float(sum(s.duration for s in self.script(model) if s.kind == "dynamic"))

    def constants(self, system) -> dict[str, float]:
        """Parameter values for ``system`` (numbers; built-ins height, h_min, h_max, load included)."""
        lo, hi = lift_range(system.model)
        values = {"height": float(system.height), "h_min": lo, "h_max": hi, "load": float(system.load)}
        raw = dict(self.parameters)
        for name, preset in self.presets.items():
            raw.update(preset.options[self.settings.get(name, preset.default)])
        raw.update({k: v for k, v in self.settings.items() if k in self.parameters})
        for name, value in raw.items():
            values[name] = _constant(value, f"{self.source}: parameters.{name}", values)
        return values

    def motions(self, system) -> Motions:
        """The prescribed motions for ``system`` (Profiles of script time, file units)."""
        constants = self.constants(system)
        build = ChannelBuilder(self.source, self.folder, constants, self.duration(system.model))
        channels = {name: build.base(name, spec) for name, spec in self.base.items()}
        pivot = None
        if self.pivot is not None:
            pivot = tuple(build.number(v, f"base.pivot[{i}]") for i, v in enumerate(self.pivot))
        lift = build.lift(self.lift, float(system.height), lift_range(system.model)) if self.lift else None
        return Motions(channels.get("x"), channels.get("z"), channels.get("pitch"), lift, pivot)

    def bind(self, system):
        """``system`` with this scenario's motions (``system.with_motions(...)``);
        ``system`` itself when the scenario prescribes none."""
        return self.motions(system).bind(system)

    def summary(self) -> dict:
        """JSON-ready description: name, source, description, parameters, presets."""
        return {"name": self.name, "source": self.source, "description": self.description,
                "parameters": dict(self.parameters),
                "presets": {k: {"default": p.default, "options": p.options} for k, p in self.presets.items()},
                "motions": list(self.base) + (["lift"] if self.lift else [])}


def lift_range(model) -> tuple[float, float]:
    """[h_min, h_max] fork heights of the mast, mm."""
    lift = model.data["lift"]
    return float(lift["h_min"]), float(lift["h_max"])


def _constant(value, where: str, constants: dict) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise MastswayInputError(f"{where} = {value!r}: expected a number or an expression")
    if isinstance(value, (int, float)):
        return float(value)
    expr = Expression.parse(value, where, constants)
    if not expr.is_constant:
        raise MastswayInputError(f"{where} = {value!r}: must not depend on time")
    return float(expr.evaluate(0.0)[0][0])


# ------------------------------------------------------------------ files --
def library() -> dict[str, Path]:
    """The scenarios shipped with mastsway: name -> file."""
    folder = resources.files("mastsway.scenarios").joinpath(LIBRARY)
    return {Path(str(p)).stem: Path(str(p)) for p in sorted(folder.iterdir(), key=lambda p: p.name)
            if p.name.endswith(".toml")}


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A library scenario by name (``reach-out``) or a scenario TOML file."""
    lib = library()
    text = str(name_or_path)
    if text in lib:
        return read_scenario(lib[text], name=text, source=f"scenario {text}")
    path = Path(text)
    if not path.exists() and path.suffix != ".toml":
        raise MastswayInputError.of("scenario", text, f"neither a library scenario "
                                    f"({', '.join(lib)}) nor a file")
    return read_scenario(path)


def read_scenario(path: Path, name: str | None = None, source: str | None = None) -> Scenario:
    """Read and check a scenario file (structure; values are checked when bound)."""
    source = source or str(path)
    from mastsway.files.inputs import read_text

    try:
        text = read_text(path, what="scenario file")
    except MastswayInputError as exc:
        raise MastswayInputError(str(exc).replace(str(path), source, 1)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise MastswayInputError(f"{source}: malformed TOML: {exc}") from None
    check = _Check(source)
    unknown = set(data) - SECTIONS
    if unknown:
        check.fail(f"unknown section [{sorted(unknown)[0]}] (a scenario has {', '.join(sorted(SECTIONS))})")
    script = check.table(data, "script", required=True)
    if "steps" not in script:
        check.fail("missing field 'script.steps'")
    parameters = check.table(data, "parameters")
    for pname in parameters:
        if not pname.isidentifier() or pname.lower() == "time" or pname in BUILTINS:
            check.fail(f"parameters.{pname}: not a usable name (an identifier other than time, "
                       f"{', '.join(BUILTINS)})")
    presets = {pname: check.preset(pname, spec, parameters)
               for pname, spec in check.table(data, "presets").items()}
    base = dict(check.table(data, "base"))
    pivot = base.pop("pivot", None)
    extra = set(base) - set(BASE_CHANNELS)
    if extra:
        check.fail(f"unknown field 'base.{sorted(extra)[0]}' (expected x, z, pitch, pivot)")
    if pivot is not None and (not isinstance(pivot, list) or len(pivot) != 2):
        check.fail(f"base.pivot = {pivot!r}: expected [x, z] in mm")
    lift = check.table(data, "lift") or None
    description = data.get("description", "")
    if not isinstance(description, str):
        check.fail("description: expected a string")
    return Scenario(name or Path(path).stem, source, description.strip(), dict(parameters), presets,
                    list(script["steps"]) if isinstance(script["steps"], list) else script["steps"],
                    base, pivot, lift, Path(path).resolve().parent)


class _Check:
    def __init__(self, source: str):
        self.source = source

    def fail(self, reason: str):
        raise MastswayInputError(f"{self.source}: {reason}")

    def table(self, data: dict, key: str, required: bool = False) -> dict:
        if key not in data:
            if required:
                self.fail(f"missing section [{key}]")
            return {}
        if not isinstance(data[key], dict):
            self.fail(f"{key} = {data[key]!r}: expected a table [{key}]")
        return data[key]

    def preset(self, name: str, spec, parameters: dict) -> Preset:
        if not isinstance(spec, dict) or not isinstance(spec.get("default"), str):
            self.fail(f"presets.{name}: expected a table with default = \"OPTION\" and one table per option")
        options = {k: v for k, v in spec.items() if k != "default"}
        if spec["default"] not in options:
            self.fail(f"presets.{name}.default = {spec['default']!r}: not one of its options "
                      f"({', '.join(options)})")
        for oname, values in options.items():
            if not isinstance(values, dict):
                self.fail(f"presets.{name}.{oname} = {values!r}: expected a table of parameter values")
            for pname in values:
                if pname not in parameters:
                    self.fail(f"presets.{name}.{oname}.{pname}: not a parameter of [parameters]")
        return Preset(spec["default"], options)
