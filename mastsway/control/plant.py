"""The plant a sway controller sees: the reach carriage as actuator, a sensor, the linear mast.

Actuator: the reach carriage's x acceleration (mm/s^2) is the input.  The
controller adds a *correction* to the commanded motion (the truck's own reach
or travel command); its limits are on that correction: acceleration |u| <=
``accel`` mm/s^2, sampled jerk |u_k - u_{k-1}| / T <= ``jerk`` mm/s^3 and
correction travel |p| <= ``travel`` mm around the commanded position.

Sensors (one per controller), each with a white-noise density (unit/sqrt(Hz),
one-sided; sampled at f_s its standard deviation is density * sqrt(f_s / 2)):

* ``accel:MARKER``: an accelerometer at a marker point: the point's global x
  acceleration, mm/s^2 (the horizontal axis with its tilt's gravity component
  removed), = carriage acceleration + the marker's acceleration relative to
  the carriage; linear: y = C_m (A^2 x + A B [a, w]) + a (C_m picks positions, so C_m A x is the
  relative velocity and C_m A^2 x + C_m A B u its acceleration);
* ``deflection:MARKER``: the marker's x relative to the reach carriage, mm
  (e.g. a calibrated strain bridge or a laser), linear: y = C_m x;
* ``angle:JOINT``: a joint angle theta_j (j1 -> theta1), rad, a strain-like
  measure at the joint, linear: y = theta_j.

The linear plant is :func:`mastsway.export.statespace.linear_model` with the
``base_x`` input (the reach carriage's acceleration, d'Alembert as gravity
-a e_x; module doc there).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.export.statespace import LinearModel, linear_model
from mastsway.model.parameters import Parameters
from mastsway.model.system import MastSystem

SENSOR_UNITS = {"accel": "mm/s^2", "deflection": "mm", "angle": "rad"}
#: unit/sqrt(Hz): a MEMS accelerometer (~100 ug/sqrt(Hz)), a strain bridge, an angle gauge
DEFAULT_NOISE = {"accel": 1.0, "deflection": 0.05, "angle": 1e-5}
DEFAULT_SENSOR = "accel:mast_frame"


@dataclass(frozen=True)
class Sensor:
    """kind (accel, deflection, angle), location (a marker, or a joint j1..), noise density
    (unit/sqrt(Hz)); unit: that of the measurement."""

    kind: str
    location: str
    noise_density: float

    @property
    def unit(self) -> str:
        return SENSOR_UNITS[self.kind]

    @property
    def name(self) -> str:
        return f"{self.kind}:{self.location}"

    def noise_std(self, sample_rate: float) -> float:
        """Standard deviation of one sample at ``sample_rate`` Hz (unit)."""
        return self.noise_density * math.sqrt(0.5 * sample_rate)


def parse_sensor(text: str, system: MastSystem, noise_density: float | None = None,
                 where: str = "sensor") -> Sensor:
    """``KIND:LOCATION`` (accel:mast_frame, deflection:inner_guide, angle:j3) checked against ``system``."""
    kind, sep, location = str(text).partition(":")
    kind, location = kind.strip(), location.strip()
    if not sep or kind not in SENSOR_UNITS:
        raise MastswayInputError(f"{where} {text!r}: expected KIND:LOCATION with KIND one of "
                                 f"{', '.join(SENSOR_UNITS)} (e.g. {DEFAULT_SENSOR})")
    known = system.joint_names[:system.n_rot] if kind == "angle" else list(system.markers)
    if location not in known:
        what = "joint" if kind == "angle" else "marker (sensor point)"
        raise MastswayInputError(f"{where} {text!r}: unknown {what} {location!r} (known: {', '.join(known)})")
    density = DEFAULT_NOISE[kind] if noise_density is None else float(noise_density)
    if not (math.isfinite(density) and density >= 0):
        raise MastswayInputError(f"{where} noise density {noise_density!r}: must be a number >= 0 {SENSOR_UNITS[kind]}/sqrt(Hz)")
    return Sensor(kind, location, density)


@dataclass(frozen=True)
class Limits:
    """The correction's limits: accel mm/s^2, jerk mm/s^3 (sampled), travel mm around the command."""

    accel: float = 1000.0
    jerk: float = 20000.0
    travel: float = 50.0

    def __post_init__(self):
        for name, unit in (("accel", "mm/s^2"), ("jerk", "mm/s^3"), ("travel", "mm")):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise MastswayInputError(f"limits.{name} = {value!r}: must be a number > 0 {unit}")


@dataclass
class Plant:
    """The linear mast with the carriage acceleration as input and one sensor as output.

    model: the full linear model (inputs base_x mm/s^2 and pull N; outputs markers mm, angles
    rad); (C, D): the sensor, y = C x + D [a, w] (a: carriage acceleration mm/s^2, w: the
    disturbance, a force at the load point along the pull direction, N)."""

    model: LinearModel
    sensor: Sensor
    C: np.ndarray
    D: np.ndarray

    @property
    def A(self) -> np.ndarray:
        return self.model.A

    @property
    def B(self) -> np.ndarray:
        """(n, 2): carriage acceleration (per mm/s^2), disturbance force at the load (per N)."""
        return self.model.B

    @property
    def markers(self) -> list[str]:
        return [o for o, u in zip(self.model.outputs, self.model.output_units) if u == "mm"]

    @property
    def performance(self) -> np.ndarray:
        """(n_markers, n) rows of the markers' deflections (mm)."""
        return self.model.C[[self.model.outputs.index(m) for m in self.markers]]

    @property
    def first_mode(self) -> float:
        """Natural frequency of the first oscillating mode, Hz."""
        return float(self.model.frequencies[0]) if self.model.frequencies.size else 0.0

    def state_space(self):
        """(A, B, C, D) as a python-control StateSpace: carriage acceleration in, sensor out."""
        import control

        return control.ss(self.A, self.B, self.C, self.D, inputs=["base_x", "disturbance"],
                          outputs=[self.sensor.name])


def plant(system: MastSystem, parameters: Parameters, sensor: Sensor) -> Plant:
    """The linear plant of ``system`` with ``parameters`` seen through ``sensor``."""
    lm = linear_model(system, parameters, ["base_x", "pull"], ["markers", "angles"])
    if sensor.kind == "angle":
        row = lm.C[[lm.outputs.index("theta" + sensor.location.removeprefix("j"))]]
        C, D = row, np.zeros((1, 2))
    else:
        row = lm.C[[lm.outputs.index(sensor.location)]]
        if sensor.kind == "deflection":
            C, D = row, np.zeros((1, 2))
        else:
            C, D = row @ lm.A @ lm.A, row @ lm.A @ lm.B + np.array([[1.0, 0.0]])   # C_m x'' + a
    return Plant(lm, sensor, C, D)


@dataclass
class ModalPlant:
    """The plant cut down to its first ``modes`` oscillating modes (real modal coordinates: for
    lambda = sigma + i omega with right eigenvector v and left row w, the states Re(w x), Im(w x)
    obey [[sigma, -omega], [omega, sigma]], and x = 2 (Re v a - Im v b)); the modes left out
    enter the sensor as their static gain (D += -C_t A_t^-1 B_t).  What the controller is
    designed on: it then leaves the higher modes alone, which it only knows as a model."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    performance: np.ndarray
    markers: list
    sensor: Sensor
    first_mode: float

    def state_space(self):
        import control

        return control.ss(self.A, self.B, self.C, self.D, inputs=["base_x", "disturbance"],
                          outputs=[self.sensor.name])


def modal_plant(p: Plant, modes: int) -> ModalPlant:
    """``p`` with its ``modes`` lowest oscillating modes (see :class:`ModalPlant`)."""
    lam, V = np.linalg.eig(p.A)
    W = np.linalg.inv(V)
    osc = [i for i in np.argsort(np.abs(lam)) if lam[i].imag > 1e-9 * np.abs(lam).max()]
    if len(osc) < modes:
        raise MastswayInputError(f"design.modes = {modes}: the mast has {len(osc)} oscillating modes")
    keep = osc[:modes]
    rows_a, rows_w, cols = [], [], []
    for i in keep:
        s, w = lam[i].real, lam[i].imag
        rows_a.append(np.array([[s, -w], [w, s]]))
        rows_w += [W[i].real, W[i].imag]
        cols += [2 * V[:, i].real, -2 * V[:, i].imag]
    A = np.zeros((2 * modes, 2 * modes))
    for k, blk in enumerate(rows_a):
        A[2 * k:2 * k + 2, 2 * k:2 * k + 2] = blk
    Wr, Vr = np.array(rows_w), np.column_stack(cols)
    # what the kept modes leave: the rest of the response, at its static gain
    rest = [i for i in range(lam.size) if all(abs(lam[i] - lam[k]) > 1e-9 and abs(lam[i] - np.conj(lam[k])) > 1e-9
                                              for k in keep)]
    Dt = np.zeros_like(p.D, dtype=complex)
    for i in rest:
        Dt -= np.outer(p.C @ V[:, i], W[i] @ p.B) / lam[i]
    return ModalPlant(A, Wr @ p.B, p.C @ Vr, p.D + Dt.real, p.performance @ Vr, p.markers, p.sensor, p.first_mode)
