"""Module-level task functions that Dask workers import (see :mod:`mastsway.campaign.distributed`)."""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np


@lru_cache(maxsize=16)
def _system(model_file: str | None, sets: tuple[str, ...], height: float, load: float):
    """The case and its mast system for one configuration, built once per worker process."""
    from mastsway.case import Case

    case = Case.from_files(Path(model_file) if model_file else None, height=height, load=load, sets=sets)
    return case, case.system()


@lru_cache(maxsize=16)
def _checkpoint(model_file: str | None, sets: tuple[str, ...], height: float, load: float):
    """The configuration's :class:`SwayCheckpoint`, its fork raise run once per worker process (the
    raise does not depend on the 8 parameters, bit for bit)."""
    from mastsway.simulation.checkpoint import SwayCheckpoint

    return SwayCheckpoint(_system(model_file, sets, height, load)[1])


def simulate_sway(height: float, load: float, values: dict[str, float], duration: float,
                  sets: tuple[str, ...] = (), model_file: str | None = None,
                  base: str = "table-6.1") -> dict[str, np.ndarray]:
    """Sway after release at (height mm, load kg) with ``values`` over ``base``.

    Returns ``{"time": s since release, marker: deflection mm, ...}`` (60 Hz),
    a pure function of its arguments.
    """
    from mastsway.case import ParameterValues

    key = (model_file, tuple(sets), float(height), float(load))
    case = _system(*key)[0]
    parameters = ParameterValues(base, case.parameters.values).with_values(values).resolve(
        case.mast.model, height, load)
    trace = _checkpoint(*key).run(parameters, duration=duration)
    return {"time": np.asarray(trace.time), **{m: np.asarray(trace.deflection[m]) for m in trace.markers}}
