"""Reader for Qualisys Track Manager (QTM) TSV exports, 3D and 6DOF.

The layouts handled (all seen in real QTM files, see
``/work/shared/testdata/qtm/SOURCES.md``):

* a block of ``KEY<TAB>value...`` header lines (``NO_OF_FRAMES`` ... ``MARKER_NAMES``,
  optionally ``FILE_VERSION``, ``TRAJECTORY_TYPES``, ``EVENT`` lines; a 6DOF export has
  ``NO_OF_BODIES``/``BODY_NAMES``/``BODY_FILTERS``/``..._ORIGIN`` and ``DATA_INCLUDED 6D``);
* an optional column-header row (``Frame Time NAME X NAME Y ...``, often with a
  trailing tab), and optional Frame/Time columns;
* gaps written as empty cells (newer QTM) or as ``0.000 0.000 0.000`` (older QTM);
* trimmed exports, whose first frame is not 1 and whose time does not start at 0;
* 6DOF bodies of 16 columns (X Y Z Roll Pitch Yaw Residual Rot[0..8], rotation
  matrix column-major) plus one empty separator column, all empty when the body
  was not tracked.

Positions are millimetres, times seconds, angles degrees (QTM's defaults; the
files do not state units).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.measurements.recording import Event, Recording

_KEY_RE = re.compile(r"^[A-Z][A-Z0-9_]*(\t|$)")
_NUMERIC_RE = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")
_DECIMAL_COMMA_RE = re.compile(r"^[+-]?\d*,\d+([eE][+-]?\d+)?$")
#: the fields of one body in a QTM 6DOF TSV, in order
SIXDOF_FIELDS = ("X", "Y", "Z", "Roll", "Pitch", "Yaw", "Residual",
                 *(f"Rot[{i}]" for i in range(9)))


def looks_like_qtm_tsv(head: str) -> bool:
    """True if ``head`` (the start of a text file) begins like a QTM TSV export."""
    first = head.lstrip("\ufeff").split("\n", 1)[0]
    return first.startswith(("NO_OF_FRAMES\t", "FILE_VERSION\t"))


def read_qtm_tsv(path: str | Path) -> Recording:
    """Read a QTM 3D or 6DOF TSV export (positions mm, time s)."""
    path = Path(path)
    return parse_qtm_tsv(read_text(path), str(path))


def read_text(path: Path) -> str:
    """The text of ``path`` (UTF-8 with or without BOM, else Windows-1252)."""
    from mastsway.files.inputs import TABLE_LIMIT, read_bytes

    raw = read_bytes(path, TABLE_LIMIT, "recording")
    if not raw.strip():
        raise MastswayInputError(f"{path}: the file is empty")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("cp1252", errors="replace")


@dataclass
class _Header:
    """The key lines of a QTM TSV: key -> fields (trailing empty fields dropped)."""

    fields: dict[str, list[str]]
    events: list[Event]
    n_lines: int
    key_line: dict[str, int]

    def get(self, key: str, default: list[str] | None = None) -> list[str]:
        return self.fields.get(key, default if default is not None else [])


def parse_qtm_tsv(text: str, source: str) -> Recording:
    """Parse the text of a QTM TSV export; ``source`` names it in error messages."""
    lines = text.lstrip("\ufeff").split("\n")
    lines = [ln[:-1] if ln.endswith("\r") else ln for ln in lines]
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise MastswayInputError(f"{source}: the file is empty")
    header = _parse_header(lines, source)
    included = (header.get("DATA_INCLUDED") or ["3D"])[0].strip().upper()
    if included not in ("3D", "6D"):
        raise MastswayInputError(f"{source}: line {header.key_line['DATA_INCLUDED']}: "
                                 f"DATA_INCLUDED {included!r} is not supported (3D or 6D)")
    kind = "6dof" if included == "6D" else "3d"
    rate = _header_number(header, "FREQUENCY", source)
    if not rate > 0:
        raise MastswayInputError(f"{source}: line {header.key_line['FREQUENCY']}: "
                                 f"FREQUENCY {rate:g} must be > 0")
    n_declared = int(_header_number(header, "NO_OF_FRAMES", source))
    names_key = "BODY_NAMES" if kind == "6dof" else "MARKER_NAMES"
    if names_key not in header.fields:
        raise MastswayInputError(f"{source}: the QTM header has no {names_key} line")
    names = header.get(names_key)
    count_key = "NO_OF_BODIES" if kind == "6dof" else "NO_OF_MARKERS"
    if count_key in header.fields:
        n_names = int(_header_number(header, count_key, source))
        if n_names != len(names):
            raise MastswayInputError(
                f"{source}: line {header.key_line[names_key]}: {names_key} lists {len(names)} "
                f"names but {count_key} is {n_names}")
    if not names:
        raise MastswayInputError(f"{source}: line {header.key_line[names_key]}: "
                                 f"{names_key} lists no names")
    if len(set(names)) != len(names):
        raise MastswayInputError(f"{source}: line {header.key_line[names_key]}: "
                                 f"duplicate names in {names_key}")

    row = header.n_lines
    columns: list[str] | None = None
    if row < len(lines) and lines[row] and not _is_number_or_empty(lines[row].split("\t")[0]):
        columns = lines[row].split("\t")
        while columns and columns[-1] == "":
            columns.pop()
        row += 1
    first_data_line = row + 1  # 1-based line number of the first data row
    data_lines = lines[row:]
    if n_declared == 0 or not data_lines:
        raise MastswayInputError(f"{source}: no frames (NO_OF_FRAMES {n_declared}, "
                                 f"{len(data_lines)} data rows)")

    layout = _layout(kind, names, columns, data_lines[0], source, first_data_line)
    table = _parse_table(data_lines, layout.width, source, first_data_line, columns)
    if table.shape[0] != n_declared:
        raise MastswayInputError(
            f"{source}: truncated or inconsistent: NO_OF_FRAMES is {n_declared} but the file "
            f"has {table.shape[0]} data rows")

    frames = table[:, layout.frame_col].astype(int) if layout.frame_col is not None else None
    time = _frame_times(table, layout, frames, rate)
    if np.any(~np.isfinite(time)) or np.any(np.diff(time) <= 0):
        raise MastswayInputError(f"{source}: the Time column is not strictly increasing")

    meta = {"format": "qtm-tsv", "header": header.fields,
            "has_column_header": columns is not None,
            "has_frame_time_columns": layout.time_col is not None}
    if kind == "3d":
        positions, convention = _marker_positions(table, names, layout.columns)
        meta["gap_convention"] = convention
        meta["trajectory_types"] = header.get("TRAJECTORY_TYPES") or None
        return Recording(markers=list(names), time=time, positions=positions, rate=rate,
                         kind="3d", events=header.events, source=source, frames=frames,
                         meta=meta)
    positions, rotations, residuals = _body_poses(table, names, layout)
    meta["residuals"] = residuals
    return Recording(markers=list(names), time=time, positions=positions, rate=rate,
                     kind="6dof", bodies=list(names), events=header.events, source=source,
                     frames=frames, rotations=rotations, meta=meta)


def _frame_times(table: np.ndarray, layout: "_Layout", frames: np.ndarray | None,
                 rate: float) -> np.ndarray:
    """Time of every row, s.  QTM's Time column is rounded to 5 decimals; where it agrees
    with (frame - 1) / rate to that rounding, the exact value is used."""
    exact = (frames - 1) / rate if frames is not None else None
    if layout.time_col is None:
        return exact if exact is not None else np.arange(table.shape[0]) / rate
    written = table[:, layout.time_col].copy()
    if exact is not None and np.all(np.abs(written - exact) <= 1e-5 * (1 + 1e-6)):
        return exact
    if exact is None:
        uniform = written[0] + np.arange(len(written)) / rate
        if np.all(np.abs(written - uniform) <= 1e-5 * (1 + 1e-6)):
            return uniform
    return written


def _parse_header(lines: list[str], source: str) -> _Header:
    """Read the ``KEY<TAB>value`` lines at the top of the file."""
    if not _KEY_RE.match(lines[0]) or not lines[0].startswith(("NO_OF_FRAMES", "FILE_VERSION")):
        raise MastswayInputError(f"{source}: line 1: not a QTM TSV header (expected 'NO_OF_FRAMES<TAB>n')")
    fields: dict[str, list[str]] = {}
    key_line: dict[str, int] = {}
    events: list[Event] = []
    n = 0
    while n < len(lines) and _KEY_RE.match(lines[n]):
        key, *values = lines[n].split("\t")
        while values and values[-1] == "":
            values.pop()
        if key == "EVENT":
            events.append(_parse_event(values, source, n + 1))
        else:
            fields[key] = values
            key_line[key] = n + 1
        n += 1
    for key in ("NO_OF_FRAMES", "FREQUENCY"):
        if key not in fields:
            raise MastswayInputError(f"{source}: the QTM header has no {key} line")
    return _Header(fields, events, n, key_line)


def _parse_event(values: list[str], source: str, line: int) -> Event:
    """An ``EVENT<TAB>name<TAB>frame<TAB>time`` line."""
    try:
        name, frame, time = values[0], values[1], values[2]
        return Event(name, float(time), int(float(frame)))
    except (IndexError, ValueError):
        raise MastswayInputError(f"{source}: line {line}: EVENT line must be "
                                 f"'EVENT<TAB>name<TAB>frame<TAB>time'") from None


def _header_number(header: _Header, key: str, source: str) -> float:
    """The first field of header line ``key`` as a number."""
    values = header.get(key)
    line = header.key_line[key]
    if not values:
        raise MastswayInputError(f"{source}: line {line}: {key} has no value")
    return _number(values[0], source, f"line {line}: {key}")


def _number(cell: str, source: str, where: str) -> float:
    """``cell`` as a float, or a one-line error naming ``where``."""
    cell = cell.strip()
    if _NUMERIC_RE.match(cell) or cell.lower() in ("nan", "inf", "-inf"):
        return float(cell)
    if _DECIMAL_COMMA_RE.match(cell):
        raise MastswayInputError(
            f"{source}: {where}: {cell!r} uses a decimal comma; export with '.' as the "
            f"decimal separator")
    raise MastswayInputError(f"{source}: {where}: {cell!r} is not a number")


def _is_number_or_empty(cell: str) -> bool:
    cell = cell.strip()
    return cell == "" or bool(_NUMERIC_RE.match(cell)) or bool(_DECIMAL_COMMA_RE.match(cell))


@dataclass
class _Layout:
    """Where the columns are: optional Frame/Time, then each name's columns.

    ``columns[k]`` maps a field name ("X", "Y", "Z", "Roll", ..., "Rot[8]") to its
    column index for marker/body ``k``.
    """

    width: int
    frame_col: int | None
    time_col: int | None
    columns: list[dict[str, int]]


def _layout(kind: str, names: list[str], columns: list[str] | None, first_row: str,
            source: str, first_line: int) -> _Layout:
    """Locate the Frame/Time columns and each marker's (or body's) columns."""
    fields = ("X", "Y", "Z") if kind == "3d" else SIXDOF_FIELDS
    if columns is not None:
        frame_col = 0 if columns and columns[0] == "Frame" else None
        time_col = next((i for i, c in enumerate(columns[:2]) if c == "Time"), None)
        starts = []
        for name in names:
            try:
                starts.append(columns.index(f"{name} X"))
            except ValueError:
                raise MastswayInputError(
                    f"{source}: line {first_line - 1}: the column header has no column "
                    f"{name + ' X'!r} for {name!r}") from None
        if kind == "3d":
            cols = [{f: s + k for k, f in enumerate(fields)} for s in starts]
            return _Layout(max(starts) + 3, frame_col, time_col, cols)
        cols = []
        for start, stop in zip(starts, starts[1:] + [len(columns)]):
            col = {"X": start}
            col.update({columns[j]: j for j in range(start + 1, stop) if columns[j]})
            missing = [f for f in ("Y", "Z") if f not in col]
            if missing:
                raise MastswayInputError(f"{source}: line {first_line - 1}: body column "
                                         f"{columns[start]!r} is not followed by Y and Z")
            cols.append(col)
        return _Layout(len(columns), frame_col, time_col, cols)
    # no column-header row: infer Frame/Time (and a 6DOF separator) from the field count
    cells = first_row.split("\t")
    counts = {len(cells)} | ({len(cells) - 1} if cells[-1] == "" else set())
    per_name = len(fields)
    for extra in (2, 0):
        for stride in ((3,) if kind == "3d" else (per_name + 1, per_name)):
            full = extra + stride * len(names)
            if full in counts or full - (stride - per_name) in counts:
                cols = [{f: extra + stride * k + j for j, f in enumerate(fields)}
                        for k in range(len(names))]
                width = extra + stride * (len(names) - 1) + per_name
                return _Layout(width, 0 if extra else None, 1 if extra else None, cols)
    raise MastswayInputError(
        f"{source}: line {first_line}: {len(cells)} fields do not fit {len(names)} "
        f"{'markers' if kind == '3d' else 'bodies'} ({per_name} values each, with or "
        f"without Frame and Time)")


def _parse_table(lines: list[str], width: int, source: str, first_line: int,
                 columns: list[str] | None) -> np.ndarray:
    """The data rows as an (N, width) float array; empty cells become NaN."""
    out = np.empty((len(lines), width))
    nan = math.nan
    for i, line in enumerate(lines):
        cells = line.split("\t")
        if len(cells) < width:
            raise MastswayInputError(
                f"{source}: line {first_line + i}: truncated row: {len(cells)} fields, "
                f"expected {width}")
        if len(cells) > width and any(c.strip() for c in cells[width:]):
            raise MastswayInputError(
                f"{source}: line {first_line + i}: {len(cells)} fields, expected {width}")
        try:
            out[i] = [float(c) if c else nan for c in cells[:width]]
        except ValueError:
            for j, c in enumerate(cells[:width]):
                if c:
                    col = f" ({columns[j]!r})" if columns and j < len(columns) else ""
                    _number(c, source, f"line {first_line + i}, column {j + 1}{col}")
            raise  # pragma: no cover - _number raised already
    return out


def _marker_positions(table: np.ndarray, names: list[str],
                      columns: list[dict[str, int]]) -> tuple[dict[str, np.ndarray], str]:
    """Marker name -> (N, 3) mm with NaN gaps (empty cells or 0,0,0 triplets)."""
    positions: dict[str, np.ndarray] = {}
    n_zero = n_empty = 0
    for name, col in zip(names, columns):
        xyz = table[:, [col["X"], col["Y"], col["Z"]]]
        empty = np.isnan(xyz).any(axis=1)
        zero = (xyz == 0.0).all(axis=1)
        n_empty += int(empty.sum())
        n_zero += int(zero.sum())
        xyz[empty | zero] = np.nan
        positions[name] = xyz
    convention = "zeros" if n_zero and not n_empty else "empty" if n_empty and not n_zero \
        else "mixed" if n_zero else "none"
    return positions, convention


def _body_poses(table: np.ndarray, names: list[str], layout: _Layout):
    """6DOF bodies: position (N, 3) mm, rotation (N, 3, 3), residual (N,) mm; NaN gaps."""
    positions, rotations, residuals = {}, {}, {}
    for name, col in zip(names, layout.columns):
        xyz = table[:, [col["X"], col["Y"], col["Z"]]]
        missing = np.isnan(xyz).any(axis=1)
        if all(f"Rot[{i}]" in col for i in range(9)):
            rot = table[:, [col[f"Rot[{i}]"] for i in range(9)]].reshape(-1, 3, 3)
            rot = np.transpose(rot, (0, 2, 1)).copy()  # stored column-major
            missing |= np.isnan(rot).any(axis=(1, 2)) | (rot == 0).all(axis=(1, 2))
            rot[missing] = np.nan
            rotations[name] = rot
        xyz[missing] = np.nan
        positions[name] = xyz
        if "Residual" in col:
            residuals[name] = np.where(missing, np.nan, table[:, col["Residual"]])
    return positions, rotations, residuals
