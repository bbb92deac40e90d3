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

import numpy as np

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
    """A sway-trace CSV: header ``time,<marker>,...`` (s since release, mm)."""
    path = Path(path)
    try:
        lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    except OSError as exc:
        raise MastswayInputError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if len(lines) < 3:
        raise MastswayInputError(f"{path}: not a sway trace (need a header and data rows)")
    names = [c.strip() for c in lines[0].split(",")]
    if names[0].lower() not in ("time", "t"):
        raise MastswayInputError(f"{path}: line 1: the first column must be 'time' (s since release)")
    rename = _rename(marker_map)
    columns = [rename.get(n, n) for n in names[1:]]
    try:
        data = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    except ValueError as exc:
        raise MastswayInputError(f"{path}: not a number in the data rows ({exc})") from None
    if data.shape[1] != len(names) or not np.all(np.isfinite(data)):
        raise MastswayInputError(f"{path}: every row needs {len(names)} numbers")
    t = data[:, 0]
    if np.any(np.diff(t) <= 0):
        raise MastswayInputError(f"{path}: the time column must increase")
    deflection = {c: data[:, i + 1] for i, c in enumerate(columns) if c in MODEL_MARKERS}
    return SwayTrace(t, deflection, str(path), {"columns": names[1:]})


def _rename(marker_map: str | dict | None) -> dict[str, str]:
    """{recorded name: model marker} from "model=NAME,..." or {model: NAME}."""
    if not marker_map:
        return {}
    if isinstance(marker_map, str):
        from mastsway.measurements.preprocess import parse_marker_map

        marker_map = parse_marker_map(marker_map)
    return {name: model for model, name in marker_map.items()}
