"""The measured sway trace a fit compares against.

A recording (QTM TSV, C3D or CSV of marker positions) goes through the
measurement pipeline of :mod:`mastsway.measurements` (read, map markers, fill
gaps, find the pull and the release, subtract the pre-pull equilibrium;
thesis section 5.3).  A CSV that already is a sway trace -- ``time`` in s since
the release and one column of x deflection (mm) per model marker, as
``mastsway simulate --out`` writes it -- is read as it is with ``sway_csv=True``.
"""
from __future__ import annotations

from pathlib import Path

from mastsway.errors import MastswayInputError
from mastsway.trace import MODEL_MARKERS, SwayTrace


def load_measurement(path: str | Path, marker_map: str | dict | None = None, axis: str = "x",
                     release_time: float | None = None, sway_csv: bool = False) -> SwayTrace:
    """The measured sway after release (time s since release, deflection mm per
    model marker).  ``marker_map``: "mast_frame=NAME,..." or a dict; ``axis``:
    the sway direction in the capture frame; ``release_time``: s from the
    recording's start, to override the detected release."""
    if sway_csv:
        return read_sway_csv(path, marker_map)
    from mastsway.measurements.io import read_recording
    from mastsway.measurements.preprocess import extract_sway, parse_marker_map

    mapping = parse_marker_map(marker_map) if isinstance(marker_map, str) or marker_map is None \
        else dict(marker_map)
    return extract_sway(read_recording(path), mapping or None, axis=axis,
                        release_time=release_time, window=None).trace


def read_sway_csv(path: str | Path, marker_map: str | dict | None = None) -> SwayTrace:
    """A sway-trace CSV: header ``time,<marker>,...`` (s since release, mm), read by
    the measurement CSV reader and cut by :func:`trace_from_recording` from the
    release (time 0) on; columns renamed by ``marker_map`` ("model=NAME,...").
    Declared a trace by the caller, so :func:`is_sway_trace` is not asked."""
    from dataclasses import replace

    from mastsway.measurements.io import read_recording
    from mastsway.measurements.preprocess import trace_from_recording

    rec = read_recording(path)
    rename = _rename(marker_map)
    columns = list(rec.markers)
    models = {rename.get(n, n): n for n in columns if rename.get(n, n) in MODEL_MARKERS}
    rec = replace(rec, markers=list(models), positions={m: rec.positions[n]
                                                        for m, n in models.items()})
    if rec.kind != "1d" or not models:  # declared a trace: no is_sway_trace guess
        raise MastswayInputError(f"{path}: not a sway trace (need a 'time' column in s "
                                 f"since the release and one column per model marker: "
                                 f"{', '.join(MODEL_MARKERS)})")
    trace = trace_from_recording(rec, window=None)
    trace.meta["columns"] = columns
    return trace


def _rename(marker_map: str | dict | None) -> dict[str, str]:
    """{recorded name: model marker} from "model=NAME,..." or {model: NAME}."""
    if not marker_map:
        return {}
    if isinstance(marker_map, str):
        from mastsway.measurements.preprocess import parse_marker_map

        marker_map = parse_marker_map(marker_map)
    return {name: model for model, name in marker_map.items()}
