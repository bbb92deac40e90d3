"""The controller file (``ctrl.toml``): a discrete controller readable without mastsway.

Plain TOML (Python's ``tomllib``, any TOML reader)::

    format = "mastsway-controller"
    version = 1
    sample_rate_hz = 100.0          # the controller runs every 1 / sample_rate_hz s
    delay_s = 0.01                  # sensor delay the design assumed (delay_samples samples)
    delay_samples = 1
    inputs = ["y", "a_cmd", "u_applied"]          # sensor (its unit), commanded carriage
    input_units = ["mm/s^2", "mm/s^2", "mm/s^2"]  # acceleration, applied correction
    output = "u"                    # correction of the carriage acceleration, mm/s^2, before limits
    output_unit = "mm/s^2"

    [mast]      name, fingerprint (of the model's geometry and masses), model (its source)
    [sensor]    kind, location, unit, noise_density (unit/sqrt(Hz))
    [limits]    accel_mm_s2, jerk_mm_s3, travel_mm (on the correction)
    [design]    the LQG weights (mastsway.control.design.Weights)
    [schedule]  heights_mm, loads_kg: the grid of points (one point: not scheduled)

    [[points]]  height_mm, load_kg, parameters (kappa N mm/rad, c N mm s/rad), first_mode_hz,
                A, B, C, D: x_{k+1} = A x_k + B [y, a_cmd, u_applied]_k,  u_k = C x_k + D [...]_k

Every sample k: u_k = C x_k (+ D w_k; D is zero), the limits give u_applied,k, the
measurement y_k (delayed by the sensor) and a_cmd,k are read, x_{k+1} = A x_k + B w_k.
"""
from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mastsway.control.design import INPUTS, Controller, Weights
from mastsway.control.plant import SENSOR_UNITS, Limits, Sensor
from mastsway.errors import MastswayInputError

FORMAT = "mastsway-controller"
VERSION = 1
#: model sections that say which mast it is (the parameters, the solver and the scripts do not)
GEOMETRY_SECTIONS = ("mast", "units", "gravity", "bodies", "rollers", "joints", "clearance", "chains", "lift",
                     "markers", "motions", "pull")


def mast_fingerprint(model) -> str:
    """Hash of the model's geometry, masses, joints, chains and lift scheme (not its parameters)."""
    data = {k: v for k, v in model.data.items() if k in GEOMETRY_SECTIONS}
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=repr).encode()).hexdigest()[:24]


@dataclass
class SchedulePoint:
    """A controller designed at (height mm, load kg) with ``parameters``; matrices as in :class:`Controller`."""

    height: float
    load: float
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    parameters: dict = field(default_factory=dict)
    first_mode: float = 0.0


@dataclass
class ControllerFile:
    """What ctrl.toml holds (module doc)."""

    mast_name: str
    fingerprint: str
    model_source: str
    sensor: Sensor
    limits: Limits
    sample_rate: float
    delay: float
    delay_samples: int
    weights: Weights
    points: list
    source: str = ""

    @property
    def heights(self) -> list[float]:
        return sorted({p.height for p in self.points})

    @property
    def loads(self) -> list[float]:
        return sorted({p.load for p in self.points})

    def at(self, height: float, load: float) -> SchedulePoint:
        """The schedule's point nearest (height mm, load kg), distances relative to the grid's spans."""
        hs = max(np.ptp(self.heights), 1.0)
        ls = max(np.ptp(self.loads), 1.0)
        return min(self.points, key=lambda p: ((p.height - height) / hs) ** 2 + ((p.load - load) / ls) ** 2)

    def check_mast(self, model) -> None:
        """Refuse a model that is not the mast this controller was designed for."""
        fp = mast_fingerprint(model)
        if fp != self.fingerprint:
            raise MastswayInputError(f"{self.source or 'controller'}: mast.fingerprint = {self.fingerprint!r}: "
                                     f"designed for mast {self.mast_name!r}, not for {model.name!r} "
                                     f"(fingerprint {fp!r})")

    def to_toml(self) -> str:
        lines = [f"# mastsway sway controller: discrete LQG, {self.sample_rate:g} Hz (see mastsway.control.controller_file)",
                 f'format = "{FORMAT}"', f"version = {VERSION}", f"sample_rate_hz = {_num(self.sample_rate)}",
                 f"delay_s = {_num(self.delay)}", f"delay_samples = {self.delay_samples}",
                 f"inputs = {_list(INPUTS)}", f"input_units = {_list([self.sensor.unit, 'mm/s^2', 'mm/s^2'])}",
                 'output = "u"', 'output_unit = "mm/s^2"', "",
                 "[mast]", f"name = {_str(self.mast_name)}", f"fingerprint = {_str(self.fingerprint)}",
                 f"model = {_str(self.model_source)}", "",
                 "[sensor]", f"kind = {_str(self.sensor.kind)}", f"location = {_str(self.sensor.location)}",
                 f"unit = {_str(self.sensor.unit)}", f"noise_density = {_num(self.sensor.noise_density)}", "",
                 "[limits]", f"accel_mm_s2 = {_num(self.limits.accel)}", f"jerk_mm_s3 = {_num(self.limits.jerk)}",
                 f"travel_mm = {_num(self.limits.travel)}", "",
                 "[design]"] + [f"{k} = {_num(v)}" for k, v in vars(self.weights).items()] + [
                 "", "[schedule]", f"heights_mm = {_list(self.heights)}", f"loads_kg = {_list(self.loads)}"]
        for p in self.points:
            lines += ["", "[[points]]", f"height_mm = {_num(p.height)}", f"load_kg = {_num(p.load)}",
                      f"first_mode_hz = {_num(p.first_mode)}",
                      "parameters = {" + ", ".join(f"{k} = {_num(v)}" for k, v in p.parameters.items()) + "}"]
            for name in ("A", "B", "C", "D"):
                rows = ",\n  ".join(_list(r) for r in getattr(p, name))
                lines.append(f"{name} = [\n  {rows},\n]")
        return "\n".join(lines) + "\n"

    def save(self, path: str | Path) -> None:
        from mastsway.files.outputs import write_text

        write_text(path, self.to_toml(), "--out")


def _num(x) -> str:
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"not finite: {x}")
    return repr(x)


def _str(s) -> str:
    return json.dumps(str(s))


def _list(values) -> str:
    return "[" + ", ".join(_str(v) if isinstance(v, str) else _num(v) for v in values) + "]"


def from_design(model, sensor: Sensor, limits: Limits, weights: Weights, delay: float,
                designs: list[tuple[float, float, dict, float, Controller]]) -> ControllerFile:
    """A file from designs [(height, load, parameters, first_mode_hz, Controller), ...] of ``model``."""
    c0 = designs[0][4]
    points = [SchedulePoint(h, m, c.A, c.B, c.C, c.D, dict(par), f1) for h, m, par, f1, c in designs]
    return ControllerFile(model.name, mast_fingerprint(model), model.source, sensor, limits, c0.sample_rate,
                          float(delay), c0.delay_samples, weights, points)


def read_controller(path: str | Path) -> ControllerFile:
    """Read and check ctrl.toml; a problem is one line naming the file and the field."""
    src = str(path)

    def fail(reason: str):
        raise MastswayInputError(f"{src}: {reason}")

    try:
        data = tomllib.loads(Path(path).read_text())
    except OSError as exc:
        fail(f"cannot read the controller file ({exc.strerror})")
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        fail(f"malformed TOML: {exc}")
    if data.get("format") != FORMAT or data.get("version") != VERSION:
        fail(f"format = {data.get('format')!r}, version = {data.get('version')!r}: not a {FORMAT} file "
             f"of version {VERSION}")

    def section(name):
        value = data.get(name)
        if not isinstance(value, dict):
            fail(f"missing section [{name}]")
        return value

    def number(table, key, where, positive=True):
        value = table.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or (positive and value <= 0):
            fail(f"{where}{key} = {value!r}: expected a number{' > 0' if positive else ''}")
        return float(value)

    rate = number(data, "sample_rate_hz", "")
    delay = number(data, "delay_s", "", positive=False)
    d = data.get("delay_samples")
    if not isinstance(d, int) or isinstance(d, bool) or d < 0:
        fail(f"delay_samples = {d!r}: expected an integer >= 0")
    mast, sens, lim, des = section("mast"), section("sensor"), section("limits"), section("design")
    for key in ("name", "fingerprint"):
        if not isinstance(mast.get(key), str):
            fail(f"mast.{key} = {mast.get(key)!r}: expected a string")
    if sens.get("kind") not in SENSOR_UNITS or not isinstance(sens.get("location"), str):
        fail(f"sensor.kind = {sens.get('kind')!r}: expected one of {', '.join(SENSOR_UNITS)} with a location")
    sensor = Sensor(sens["kind"], sens["location"], number(sens, "noise_density", "sensor.", positive=False))
    try:
        limits = Limits(lim.get("accel_mm_s2"), lim.get("jerk_mm_s3"), lim.get("travel_mm"))
        weights = Weights(**{k: float(v) for k, v in des.items()})
    except MastswayInputError as exc:
        fail(str(exc).replace("limits.accel", "limits.accel_mm_s2").replace("limits.jerk", "limits.jerk_mm_s3")
             .replace("limits.travel", "limits.travel_mm"))
    except (TypeError, ValueError) as exc:
        fail(f"[design]: {exc}")
    raw_points = data.get("points")
    if not isinstance(raw_points, list) or not raw_points:
        fail("missing [[points]]: the file holds no controller")
    points = []
    for i, p in enumerate(raw_points):
        where = f"points[{i}]."
        mats = {}
        for name in ("A", "B", "C", "D"):
            try:
                m = np.array(p.get(name), dtype=float)
            except (TypeError, ValueError):
                fail(f"{where}{name}: not a matrix of numbers")
            if m.ndim != 2 or not np.isfinite(m).all():
                fail(f"{where}{name}: not a finite matrix")
            mats[name] = m
        n = mats["A"].shape[0]
        shapes = {"A": (n, n), "B": (n, len(INPUTS)), "C": (1, n), "D": (1, len(INPUTS))}
        for name, shape in shapes.items():
            if mats[name].shape != shape:
                fail(f"{where}{name}: shape {mats[name].shape}, expected {shape}")
        points.append(SchedulePoint(number(p, "height_mm", where), number(p, "load_kg", where, positive=False),
                                    mats["A"], mats["B"], mats["C"], mats["D"], dict(p.get("parameters", {})),
                                    number(p, "first_mode_hz", where, positive=False)))
    return ControllerFile(mast["name"], mast["fingerprint"], str(mast.get("model", "")), sensor, limits, rate,
                          delay, d, weights, points, src)
