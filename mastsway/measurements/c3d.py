"""Reader for C3D files (as written by QTM), through the ezc3d library.

Quirks handled (see ``/work/shared/testdata/qtm/SOURCES.md``):

* a sample whose residual word is negative is missing (ezc3d gives NaN; we also
  mask residual < 0 explicitly);
* files of more than 32767 frames, whose signed POINT:FRAMES is wrong (ezc3d
  reads the header's unsigned frame range);
* trimmed takes: the header's first frame is not 1; the time of frame ``k``
  (1-based) is ``(k - 1) / rate`` as in QTM's TSV export, so that the EVENT
  times (stored in the untrimmed time base) line up;
* POINT:UNITS other than mm (m, cm) are converted to mm;
* truncated files, which ezc3d reads silently as shorter takes, are refused by
  comparing the frames read with the header's frame range.
"""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.measurements.recording import Event, Recording

_UNIT_TO_MM = {"mm": 1.0, "m": 1000.0, "cm": 10.0, "dm": 100.0}


def looks_like_c3d(head: bytes) -> bool:
    """True if ``head`` (the first bytes of a file) is a C3D header (byte 2 = 0x50)."""
    return len(head) >= 2 and head[1] == 0x50


def read_c3d(path: str | Path) -> Recording:
    """Read the 3D points of a C3D file (positions mm, time s)."""
    import ezc3d

    from mastsway.files.inputs import MiB, TABLE_LIMIT

    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise MastswayInputError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if not path.is_file():
        raise MastswayInputError(f"{path}: not a regular file: not a C3D recording")
    if size > TABLE_LIMIT:
        raise MastswayInputError(f"{path}: larger than {TABLE_LIMIT / MiB:g} MiB: too large for a recording")
    if size < 512:
        raise MastswayInputError(f"{path}: truncated C3D file ({size} bytes, header is 512)")
    try:
        c3d = ezc3d.c3d(str(path))
    except (OSError, RuntimeError, ValueError) as exc:
        raise MastswayInputError(f"{path}: not a readable C3D file: "
                                 f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
                                 ) from None
    params = c3d["parameters"]
    point = params["POINT"]
    data = c3d["data"]["points"]
    n_frames = data.shape[2]
    declared = _header_frame_count(path)
    if declared is not None and n_frames < declared:
        raise MastswayInputError(f"{path}: truncated C3D file: the header declares "
                                 f"{declared} frames, the file holds {n_frames}")
    if n_frames == 0:
        raise MastswayInputError(f"{path}: no frames")
    rate = float(c3d["header"]["points"]["frame_rate"] or _first(point, "RATE", 0.0))
    if not rate > 0:
        raise MastswayInputError(f"{path}: POINT:RATE {rate:g} must be > 0")
    labels = _labels(params, data.shape[1])
    unit = str(_first(point, "UNITS", "mm")).strip().lower()
    if unit not in _UNIT_TO_MM:
        raise MastswayInputError(f"{path}: POINT:UNITS {unit!r} is not a length unit "
                                 f"(mm, cm, m)")
    scale = _UNIT_TO_MM[unit]
    residuals = c3d["data"]["meta_points"]["residuals"][0]
    positions = {}
    for k, name in enumerate(labels):
        xyz = data[:3, k, :].T * scale
        xyz[residuals[k] < 0] = np.nan
        positions[name] = xyz
    first = int(c3d["header"]["points"]["first_frame"]) + 1  # ezc3d counts from 0
    frames = first + np.arange(n_frames)
    time = (frames - 1) / rate
    return Recording(markers=labels, time=time, positions=positions, rate=rate, kind="3d",
                     events=_events(params), source=str(path), frames=frames,
                     meta={"format": "c3d", "units": unit,
                           "manufacturer": _manufacturer(params)})


def _first(group: dict, name: str, default):
    """The first value of parameter ``name`` in ``group`` (or ``default``)."""
    try:
        value = group[name]["value"]
    except KeyError:
        return default
    if isinstance(value, (list, np.ndarray)):
        return value[0] if len(value) else default
    return value


def _labels(params: dict, n_points: int) -> list[str]:
    """Point labels from POINT:LABELS, LABELS2, ... (blank ones named after their index)."""
    point = params["POINT"]
    labels: list[str] = []
    for key in ["LABELS"] + [f"LABELS{i}" for i in range(2, 100)]:
        if key not in point:
            break
        labels.extend(str(v).strip() for v in point[key]["value"])
    labels = labels[:n_points] + [""] * max(0, n_points - len(labels))
    labels = [lab or f"point{k + 1}" for k, lab in enumerate(labels)]
    seen: dict[str, int] = {}
    unique = []
    for lab in labels:  # C3D does not forbid duplicates; make names unique
        seen[lab] = seen.get(lab, 0) + 1
        unique.append(lab if seen[lab] == 1 else f"{lab}#{seen[lab]}")
    return unique


def _events(params: dict) -> list[Event]:
    """The EVENT group: TIMES holds (minutes, seconds) pairs."""
    group = params.get("EVENT")
    if not group or "TIMES" not in group:
        return []
    times = np.asarray(group["TIMES"]["value"], float).reshape(2, -1)
    labels = list(group.get("LABELS", {}).get("value", []))
    used = int(_first(group, "USED", times.shape[1]))
    events = []
    for k in range(min(used, times.shape[1])):
        name = str(labels[k]).strip() if k < len(labels) else f"event{k + 1}"
        events.append(Event(name, float(60.0 * times[0, k] + times[1, k])))
    return events


def _manufacturer(params: dict) -> dict:
    group = params.get("MANUFACTURER", {})
    return {k: (v["value"].tolist() if isinstance(v["value"], np.ndarray) else v["value"])
            for k, v in group.items() if k != "__METADATA__"}


def _header_frame_count(path: Path) -> int | None:
    """Frames declared by the raw C3D header (last - first + 1), read as unsigned.

    Used only to detect truncation; the byte order is taken from the processor
    type in the parameter section (84 Intel, 85 DEC, 86 MIPS = big-endian).
    """
    with path.open("rb") as fh:
        head = fh.read(512)
        param_block = head[0]
        fh.seek(512 * (param_block - 1) + 3 if param_block >= 1 else 3)
        proc = fh.read(1)
    endian = ">" if proc and proc[0] == 86 else "<"
    first, last = struct.unpack(endian + "HH", head[6:10])
    if last < first or first == 0:
        return None
    return last - first + 1
