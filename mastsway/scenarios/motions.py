"""The prescribed motions of a scenario, as Profiles of script time in file units.

A base channel (``[base] x``, ``z``, ``pitch``) is written as one of

* an Adams expression string in ``time`` (:mod:`mastsway.physics.expressions`),
  e.g. ``"STEP5(time, 8, 0, 9.5, 500)"``;
* ``{csv = "file.csv", column = "x"}``: a time series (:mod:`mastsway.scenarios.series`),
  the path relative to the scenario file;
* ``{trapezoid = {start = s, distance = mm, speed = mm/s, accel = mm/s^2}}``:
  a move with speed and acceleration limits (accelerate, cruise, decelerate);
* ``{brake = {start = s, speed = mm/s, decel = mm/s^2}}``: travel at ``speed``
  until ``start``, then decelerate at ``decel`` to rest.

Both (and ``[lift]``) take an optional ``jerk_time`` (s, default 0): each
jump of the acceleration becomes a STEP5 ramp of that duration.  A sharp jump
excites the undamped high-frequency chain modes, which the integrator must
then follow for the rest of the run (2.6 times the steps for a reach); real
valves ramp the flow.

Numbers in the tables may be constant expressions of the scenario
parameters (strings).  ``[lift]`` commands the fork height: a trapezoid from
the configuration's height to ``target`` mm.  Units: x, z and distances mm,
pitch rad (positive = tilting forward), time s.

A motion no reach truck performs is refused with one line naming the field:
an acceleration phase (of a trapezoid, a brake or the lift) or a ``jerk_time``
shorter than :data:`MIN_PHASE` (an impulse the mast model cannot represent;
today's Adams ``STEP`` has the same minimum width), and a speed or
acceleration beyond the bounds below, which are generous for any real truck
(reach-truck data sheets give travel speeds up to about 14 km/h = 3900 mm/s
and lift speeds up to about 800 mm/s).  Trapezoid, brake and lift fields are checked
as written; expressions and CSV series at their largest rate and acceleration
(:func:`peak_rates`).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.physics.expressions import MAX_MAGNITUDE, MIN_STEP_WIDTH, Expression
from mastsway.physics.profiles import DEGREE, NCOEF, Profile
from mastsway.scenarios.series import read_series

BASE_CHANNELS = ("x", "z", "pitch")
CHANNEL_UNITS = {"x": "mm", "z": "mm", "pitch": "rad", "lift": "mm"}
MOTION_FORMS = {"trapezoid": ("start", "distance", "speed", "accel"),
                "brake": ("start", "speed", "decel"),
                "csv": ("column",)}
OPTIONAL = {"jerk_time": 0.0}          # s: acceleration ramps of trapezoid, brake and lift (0: jumps)
LIFT_FIELDS = ("target", "speed", "accel", "start")
RAMP_PIECES = 16

#: s, the shortest acceleration phase of a motion and the shortest jerk_time > 0 (as MIN_STEP_WIDTH)
MIN_PHASE = MIN_STEP_WIDTH
#: mm/s, reach-carriage translation (reach, travel, floor rise): 36 km/h
MAX_TRAVEL_SPEED = 10_000.0
#: mm/s^2, reach-carriage translation: 2 g
MAX_TRAVEL_ACCEL = 20_000.0
#: rad/s, chassis pitch (floor, braking dive)
MAX_PITCH_RATE = 0.5
#: rad/s^2, chassis pitch: 20 m/s^2 at 1 m from the pivot
MAX_PITCH_ACCEL = 20.0
#: mm/s, fork lift and lowering
MAX_LIFT_SPEED = 2000.0
#: mm/s^2, fork lift and lowering: 2 g
MAX_LIFT_ACCEL = 20_000.0
#: channel -> (largest speed, largest acceleration) in its unit per s and s^2
RATE_LIMITS = {"x": (MAX_TRAVEL_SPEED, MAX_TRAVEL_ACCEL), "z": (MAX_TRAVEL_SPEED, MAX_TRAVEL_ACCEL),
               "pitch": (MAX_PITCH_RATE, MAX_PITCH_ACCEL), "lift": (MAX_LIFT_SPEED, MAX_LIFT_ACCEL)}


@dataclass(frozen=True)
class Motions:
    """The motions a scenario prescribes for one configuration (Profiles of script time).

    base_x, base_z: reach-carriage translation, mm; base_pitch: its rotation
    about +y, rad, about base_pivot [x, z] mm (model coordinates); lift: the
    fork-height change, mm, added to the configuration's height.  None: not
    prescribed.  ``start``/``end``: first and last time (s) any of them
    accelerates (None when nothing moves).
    """

    base_x: Profile | None = None
    base_z: Profile | None = None
    base_pitch: Profile | None = None
    lift: Profile | None = None
    base_pivot: tuple[float, float] | None = None

    @property
    def profiles(self) -> dict[str, Profile]:
        """The prescribed channels by name (x, z, pitch, lift)."""
        named = {"x": self.base_x, "z": self.base_z, "pitch": self.base_pitch, "lift": self.lift}
        return {k: p for k, p in named.items() if p is not None}

    @property
    def any(self) -> bool:
        return bool(self.profiles)

    def kwargs(self) -> dict:
        """Keyword arguments of ``MastSystem.with_motions``."""
        return {"base_x": self.base_x, "base_z": self.base_z, "base_pitch": self.base_pitch,
                "lift": self.lift, "base_pivot": self.base_pivot}

    def bind(self, system):
        """``system.with_motions(...)`` with these motions; ``system`` itself when there are none."""
        return system.with_motions(**self.kwargs()) if self.any else system

    @property
    def active(self) -> tuple[float, float] | None:
        """(start, end) s of the time span in which some channel accelerates, or None."""
        spans = [s for s in (accelerating_span(p) for p in self.profiles.values()) if s]
        if not spans:
            return None
        return min(s[0] for s in spans), max(s[1] for s in spans)

    def channel(self, name: str, t) -> np.ndarray:
        """Value of channel ``name`` at times t (zero when not prescribed)."""
        prof = self.profiles.get(name)
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return prof.evaluate(t)[0] if prof is not None else np.zeros(t.shape)

    def base_pose(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reach-carriage (x mm, z mm, pitch rad) at times t."""
        return self.channel("x", t), self.channel("z", t), self.channel("pitch", t)

    def to_carriage(self, t, xz: np.ndarray) -> np.ndarray:
        """Global points xz (n, 2) mm at times t (n,) in reach-carriage coordinates, mm.

        The reach carriage moves a model point p to ``pivot + (x, z) + R(pitch)(p - pivot)``
        with R(phi)(x, z) = (c x + s z, -s x + c z) (kernel convention); this
        is its inverse, so a point fixed to the reach carriage keeps its
        model coordinates and a marker's x here includes no base pitch.
        """
        bx, bz, phi = self.base_pose(t)
        px, pz = self.base_pivot if self.base_pivot is not None else (0.0, 0.0)
        dx, dz = xz[:, 0] - px - bx, xz[:, 1] - pz - bz
        c, s = np.cos(phi), np.sin(phi)
        return np.column_stack([px + c * dx - s * dz, pz + s * dx + c * dz])


def accelerating_span(profile: Profile, rel: float = 1e-9) -> tuple[float, float] | None:
    """(start, end) s of the pieces of ``profile`` with non-zero acceleration, or None."""
    curv = np.abs(profile.coefs[:NCOEF - 2]).max(axis=0)
    scale = max(1.0, float(np.abs(profile.coefs).max()))
    moving = np.flatnonzero(curv > rel * scale)
    if not moving.size:
        return None
    return float(profile.breaks[moving[0]]), float(profile.breaks[moving[-1] + 1])


def peak_rates(profile: Profile, samples: int = 33) -> tuple[tuple[float, float], tuple[float, float]]:
    """((largest |rate|, its time s), (largest |acceleration|, its time s)) of ``profile``.

    Evaluated at ``samples`` evenly spaced points of every piece, its ends
    included (within 0.1 % of the true maxima of a quintic piece's quartic rate
    and cubic acceleration).  Units: the profile's per s and per s^2.
    """
    c, x = profile.coefs, profile.breaks
    width = np.diff(x)
    dt = np.linspace(0.0, 1.0, samples)[:, None] * width[None, :]          # (samples, pieces)
    powers = np.arange(DEGREE, -1, -1)                                     # 5 .. 0
    rate = sum(c[k] * powers[k] * dt ** (powers[k] - 1) for k in range(DEGREE))
    accel = sum(c[k] * powers[k] * (powers[k] - 1) * dt ** (powers[k] - 2) for k in range(DEGREE - 1))
    times = x[:-1][None, :] + dt
    out = []
    for arr in (np.abs(rate), np.abs(accel)):
        i = np.unravel_index(int(np.argmax(arr)), arr.shape)
        out.append((float(arr[i]), float(times[i])))
    return out[0], out[1]


def acceleration_steps(jumps, t_end: float, speed0: float = 0.0, jerk_time: float = 0.0) -> Profile:
    """Position (u, from 0 at t = 0) of a motion whose acceleration jumps by ``da`` at ``time``.

    ``jumps``: [(time s, da u/s^2), ...]; ``speed0``: speed at t = 0, u/s.  With
    ``jerk_time`` tj > 0 s each jump becomes a STEP5 ramp of that duration
    centred on it and the whole motion is delayed by tj/2, so it starts at the
    first jump time: final speed and distance are those of the sharp motion
    when the jumps add up to zero, the speed and acceleration limits hold, and
    the acceleration is continuous (C2 motion; finite jerk, as valves give).
    """
    jumps = [(float(t) + 0.5 * jerk_time, float(da)) for t, da in jumps if da != 0.0]

    def fun(t):
        t = np.asarray(t, dtype=float)
        x, v, a = speed0 * t, np.full(t.shape, speed0), np.zeros(t.shape)
        for tk, da in jumps:
            if jerk_time > 0.0:
                w = jerk_time
                d = np.clip((t - tk + 0.5 * w) / w, 0.0, 1.0)
                tau = np.clip(t - tk - 0.5 * w, 0.0, None)
                s = d ** 3 * (10 - 15 * d + 6 * d * d)
                i1 = d ** 4 * (2.5 - 3 * d + d * d)
                i2 = d ** 5 * (0.5 - 0.5 * d + d * d / 7)
                x, v, a = x + da * (w * w * i2 + w * i1 * tau + 0.5 * tau ** 2), v + da * (w * i1 + tau), a + da * s
            else:
                tau = np.clip(t - tk, 0.0, None)
                x, v, a = x + 0.5 * da * tau ** 2, v + da * tau, a + da * (t >= tk)
        return x, v, a

    # 16 quintic pieces per ramp (each ramp is degree 7 in x): acceleration within ~1e-4 relative
    ramp = np.linspace(-0.5, 0.5, RAMP_PIECES + 1) if jerk_time else np.zeros(1)
    edges = np.concatenate([[0.0, t_end], *[tk + ramp * jerk_time for tk, _ in jumps]])
    return Profile.from_function(fun, edges[(edges >= 0.0) & (edges <= t_end)])


def trapezoid_jumps(start: float, distance: float, speed: float, accel: float) -> list[tuple[float, float]]:
    """Acceleration jumps (s, u/s^2) of a move by ``distance`` with speed and acceleration limits
    (accelerate, cruise, decelerate; a triangle when too short to reach ``speed``)."""
    sign = 1.0 if distance >= 0 else -1.0
    d = abs(distance)
    if d == 0:
        return []
    t_acc = speed / accel
    t_cruise = d / speed - t_acc
    if t_cruise < 0:
        t_acc, t_cruise = (d / accel) ** 0.5, 0.0
    a = sign * accel
    return [(start, a), (start + t_acc, -a), (start + t_acc + t_cruise, -a), (start + 2 * t_acc + t_cruise, a)]


def trapezoid_phase(distance: float, speed: float, accel: float) -> float:
    """Duration (s) of the acceleration phase of a trapezoid move by ``distance``
    (a triangle's when the move is too short to reach ``speed``)."""
    return min(speed / accel, (abs(distance) / accel) ** 0.5)


def brake_profile(start: float, speed: float, decel: float, t_end: float, jerk_time: float = 0.0) -> Profile:
    """Travel at ``speed`` (mm/s) from time 0, from ``start`` s decelerate at ``decel`` (mm/s^2) to rest.

    Sharp (``jerk_time`` 0): x = speed t, then speed t - decel (t - start)^2 / 2 until
    t_stop = start + speed/decel, then held (exact pieces); otherwise the
    deceleration ramps in and out over ``jerk_time`` s (:func:`acceleration_steps`).
    """
    t_stop = start + speed / decel
    if jerk_time > 0.0:
        return acceleration_steps([(start, -decel), (t_stop, decel)], t_end, speed, jerk_time)
    breaks, pieces = [], []
    if start > 0:
        breaks.append(0.0)
        pieces.append([0.0, speed, 0.0])
    breaks += [start, t_stop]
    pieces.append([-0.5 * decel, speed, speed * start])
    coefs = np.zeros((NCOEF, len(pieces)))
    coefs[3:] = np.array(pieces).T
    return Profile(np.array(breaks), coefs)


def trapezoid_profile(start: float, distance: float, speed: float, accel: float, t_end: float,
                      jerk_time: float = 0.0) -> Profile:
    """A move by ``distance`` from ``start`` with speed and acceleration limits, its
    acceleration jumps sharp (:meth:`Profile.trapezoid`) or ramped over ``jerk_time`` s."""
    if jerk_time > 0.0:
        return acceleration_steps(trapezoid_jumps(start, distance, speed, accel), t_end, 0.0, jerk_time)
    return Profile.trapezoid(start, distance, speed, accel)


class ChannelBuilder:
    """Builds the Profiles of one scenario file's motions for one configuration."""

    def __init__(self, source: str, folder: Path, constants: dict[str, float], t_end: float):
        self.source, self.folder, self.constants, self.t_end = source, folder, constants, t_end

    def number(self, value, where: str) -> float:
        """A number or a constant expression of the parameters."""
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise MastswayInputError(f"{self.source}: {where} = {value!r}: expected a number "
                                     f"or an expression of the parameters")
        if isinstance(value, str):
            expr = Expression.parse(value, f"{self.source}: {where}", self.constants)
            if not expr.is_constant:
                raise MastswayInputError(f"{self.source}: {where} = {value!r}: must not depend on time")
            value = float(expr.evaluate(0.0)[0][0])
        if not np.isfinite(value):
            raise MastswayInputError(f"{self.source}: {where} = {value!r}: not finite")
        if abs(value) > MAX_MAGNITUDE:
            raise MastswayInputError(f"{self.source}: {where} = {value!r}: larger than {MAX_MAGNITUDE:g} in size")
        return float(value)

    def positive(self, value, where: str, unit: str) -> float:
        x = self.number(value, where)
        if x <= 0:
            raise MastswayInputError(f"{self.source}: {where} = {_show(value, x)}: must be > 0 {unit}")
        return x

    def base(self, name: str, spec) -> Profile:
        """Profile of base channel ``name`` from its scenario entry."""
        where = f"base.{name}"
        if isinstance(spec, str):
            prof = Expression.parse(spec, f"{self.source}: {where}", self.constants).to_profile(self.t_end)
            return self.within_limits(prof, name, where, spec)
        if isinstance(spec, (int, float)) and not isinstance(spec, bool):
            return Profile.constant(self.number(spec, where))
        if not isinstance(spec, dict):
            raise MastswayInputError(f"{self.source}: {where} = {spec!r}: expected an expression "
                                     f"string or a table (csv, trapezoid, brake)")
        if "csv" in spec:
            self._keys(spec, {"csv", "column"}, where)
            if "column" not in spec:
                raise MastswayInputError(f"{self.source}: missing field '{where}.column'")
            prof = read_series(self.folder / str(spec["csv"]), str(spec["column"]), f"{self.source}: {where}")
            return self.within_limits(prof, name, where, spec)
        forms = [k for k in spec if k in MOTION_FORMS]
        if len(spec) != 1 or len(forms) != 1 or not isinstance(spec[forms[0]], dict):
            raise MastswayInputError(f"{self.source}: {where} = {spec!r}: expected one of "
                                     f"{{csv = ..., column = ...}}, {{trapezoid = {{...}}}}, {{brake = {{...}}}}")
        form = forms[0]
        args = spec[form]
        sub = f"{where}.{form}"
        self._keys(args, set(MOTION_FORMS[form]), sub, required=True, optional=set(OPTIONAL))
        unit = CHANNEL_UNITS[name]
        jerk = self.jerk_time(args, sub)
        start = self.number(args["start"], f"{sub}.start")
        v_max, a_max = RATE_LIMITS[name]
        speed = self.bounded(args["speed"], f"{sub}.speed", f"{unit}/s", v_max)
        if form == "trapezoid":
            distance = self.number(args["distance"], f"{sub}.distance")
            accel = self.bounded(args["accel"], f"{sub}.accel", f"{unit}/s^2", a_max)
            if distance:
                self.long_enough(trapezoid_phase(distance, speed, accel), sub,
                                 f"distance {distance:g} {unit}, accel {accel:g} {unit}/s^2")
            return trapezoid_profile(start, distance, speed, accel, self.t_end, jerk)
        decel = self.bounded(args["decel"], f"{sub}.decel", f"{unit}/s^2", a_max)
        self.long_enough(speed / decel, sub, f"speed {speed:g} {unit}/s, decel {decel:g} {unit}/s^2")
        return brake_profile(start, speed, decel, self.t_end, jerk)

    def bounded(self, value, where: str, unit: str, limit: float) -> float:
        """A number > 0 and <= ``limit`` (a rate of :data:`RATE_LIMITS`)."""
        x = self.positive(value, where, unit)
        if x > limit:
            raise MastswayInputError(f"{self.source}: {where} = {_show(value, x)}: more than any truck "
                                     f"reaches (at most {limit:g} {unit})")
        return x

    def long_enough(self, phase: float, where: str, what: str) -> None:
        """Refuse an acceleration phase shorter than :data:`MIN_PHASE` s."""
        if phase < MIN_PHASE:
            raise MastswayInputError(f"{self.source}: {where}: {what}: the acceleration phase lasts {phase:.3g} s, "
                                     f"less than {MIN_PHASE:g} s (an impulse the mast model cannot represent)")

    def within_limits(self, profile: Profile, name: str, where: str, spec) -> Profile:
        """``profile`` if its largest rate and acceleration are within :data:`RATE_LIMITS`."""
        unit = CHANNEL_UNITS[name]
        (rate, t_rate), (accel, t_accel) = peak_rates(profile)
        v_max, a_max = RATE_LIMITS[name]
        shown = repr(spec) if len(repr(spec)) <= 80 else repr(spec)[:60] + "..."
        if rate > v_max:
            raise MastswayInputError(f"{self.source}: {where} = {shown}: moves at {rate:.4g} {unit}/s at "
                                     f"{t_rate:.4g} s, faster than any truck (at most {v_max:g} {unit}/s)")
        if accel > a_max:
            raise MastswayInputError(f"{self.source}: {where} = {shown}: accelerates at {accel:.4g} {unit}/s^2 "
                                     f"at {t_accel:.4g} s, more than any truck (at most {a_max:g} {unit}/s^2)")
        return profile

    def jerk_time(self, table: dict, where: str) -> float:
        """The optional acceleration ramp time, s (0, or at least :data:`MIN_PHASE`)."""
        value = self.number(table.get("jerk_time", OPTIONAL["jerk_time"]), f"{where}.jerk_time")
        if value < 0:
            raise MastswayInputError(f"{self.source}: {where}.jerk_time = {_show(table['jerk_time'], value)}: "
                                     f"must be >= 0 s")
        if 0 < value < MIN_PHASE:
            raise MastswayInputError(f"{self.source}: {where}.jerk_time = {_show(table['jerk_time'], value)}: "
                                     f"must be 0 (jumps) or at least {MIN_PHASE:g} s")
        return value

    def lift(self, spec: dict, height: float, h_range: tuple[float, float]) -> Profile:
        """Fork-height change (mm) of the ``[lift]`` command from ``height`` mm."""
        self._keys(spec, set(LIFT_FIELDS), "lift", required=True, optional=set(OPTIONAL))
        target = self.number(spec["target"], "lift.target")
        lo, hi = h_range
        if not lo <= target <= hi:
            raise MastswayInputError(f"{self.source}: lift.target = {_show(spec['target'], target)}: outside "
                                     f"the mast's range [{lo:g}, {hi:g}] mm (configuration height {height:g} mm)")
        v_max, a_max = RATE_LIMITS["lift"]
        speed = self.bounded(spec["speed"], "lift.speed", "mm/s", v_max)
        accel = self.bounded(spec["accel"], "lift.accel", "mm/s^2", a_max)
        start = self.number(spec["start"], "lift.start")
        if start < 0:
            raise MastswayInputError(f"{self.source}: lift.start = {_show(spec['start'], start)}: must be >= 0 s")
        distance = target - height
        if distance:
            self.long_enough(trapezoid_phase(distance, speed, accel), "lift",
                             f"distance {distance:g} mm, accel {accel:g} mm/s^2")
        return trapezoid_profile(start, distance, speed, accel, self.t_end, self.jerk_time(spec, "lift"))

    def _keys(self, table: dict, allowed: set, where: str, required: bool = False,
              optional: set = frozenset()) -> None:
        unknown = set(table) - allowed - optional
        if unknown:
            raise MastswayInputError(f"{self.source}: unknown field '{where}.{sorted(unknown)[0]}' "
                                     f"(expected {', '.join(sorted(allowed))})")
        missing = allowed - set(table) if required else set()
        if missing:
            raise MastswayInputError(f"{self.source}: missing field '{where}.{sorted(missing)[0]}'")


def _show(raw, value: float) -> str:
    return f"{value:g}" if not isinstance(raw, str) else f"{raw!r} = {value:g}"
