"""Designing the controller file: one discrete LQG per (height, load) point of a schedule.

Each point gets its own linear plant (the parameters there: a set, or what a
parameter map predicts, as ``mastsway linearize --map`` does) and its own
design (:func:`mastsway.control.design.design`) with the same sensor, rate,
delay, limits and weights.  At run time the closed loop uses the point nearest
the configuration (:meth:`ControllerFile.at`): every point's controller state
is in the same physical coordinates, but blending observers is not done.
"""
from __future__ import annotations

from mastsway.control.controller_file import ControllerFile, from_design
from mastsway.control.design import Weights, design
from mastsway.control.plant import Limits, parse_sensor, plant
from mastsway.errors import MastswayInputError
from mastsway.model.system import build_system


def design_schedule(model, points, sensor: str, noise_density: float | None = None, sample_rate: float = 100.0,
                    delay: float = 0.01, limits: Limits = Limits(), weights: Weights = Weights()) -> ControllerFile:
    """The controller file for ``model`` at ``points`` [(height mm, load kg, Parameters), ...]."""
    if not points:
        raise MastswayInputError("control design: no design point")
    designs, sensor_obj = [], None
    for height, load, parameters in points:
        system = build_system(model, height, load)
        sensor_obj = parse_sensor(sensor, system, noise_density, "--sensor")
        p = plant(system, parameters, sensor_obj)
        try:
            c = design(p, sample_rate, delay, limits, weights)
        except MastswayInputError as exc:
            raise MastswayInputError(f"control design at height {height:g} mm, load {load:g} kg: {exc}") from None
        designs.append((float(height), float(load), parameters.as_dict(), p.first_mode, c))
    return from_design(model, sensor_obj, limits, weights, delay, designs)
