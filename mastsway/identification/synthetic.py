"""Synthetic measurements for checking a fit: simulate the whole sway-test script
at known parameters and write it as a QTM recording (the measurement engineer's
writer, :func:`mastsway.measurements.synth.write_synthetic_recording`: capture
frame offset and rotation, noise, gaps), then read it back through the
measurement pipeline like any recording."""
from __future__ import annotations

from pathlib import Path

from mastsway.model.parameters import is_parameter_name


def synthesize_recording(path: str | Path, height: float, load: float,
                         parameters: dict[str, float], sets: tuple[str, ...] | list[str] = (),
                         model_file: str | None = None, noise: float = 0.1, seed: int = 0,
                         params: str | None = None):
    """Write a QTM TSV sway test simulated at ``parameters`` (file units; the rest
    from ``params``, the named base set) and return the
    :class:`~mastsway.measurements.synth.SyntheticRecording` (its ``release_time``
    is the true release, s from the file's start)."""
    from mastsway.measurements.synth import write_synthetic_recording
    from mastsway.simulation import run_sway_test

    overrides = list(sets) + [f"{n}={float(v)!r}" for n, v in parameters.items()
                              if is_parameter_name(n)]
    result = run_sway_test(height, load, model_file=model_file, overrides=overrides, params=params)
    return write_synthetic_recording(result, path, noise=noise, seed=seed)
