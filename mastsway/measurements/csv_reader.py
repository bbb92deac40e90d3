"""Reader for plain CSV recordings: a time column (s) and one column per marker.

Accepted layouts (comma, semicolon or tab separated, one header row, ``#``
comment lines ignored):

* ``time,<marker>,<marker>,...`` -- one coordinate per marker (mm), already the
  sway coordinate; the recording has kind ``"1d"``.  The CSV that
  ``mastsway simulate`` writes (``time,mast_frame,middle_guide,inner_guide``,
  time s since release, x deflection mm) is of this kind.
* ``time,<name> X,<name> Y,<name> Z,...`` -- three coordinates per marker (mm),
  kind ``"3d"``.

Empty cells are gaps (NaN).  Decimal commas are refused with a clear message.
"""
from __future__ import annotations

import csv
import io
import re
from pathlib import Path

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.measurements.qtm_tsv import _number, read_text
from mastsway.measurements.recording import Recording

_TIME_NAMES = re.compile(r"^\s*(t|time)\s*([\[(]\s*s\s*[\])]|_s)?\s*$", re.IGNORECASE)


def looks_like_csv(head: str) -> bool:
    """True if the first non-comment line of ``head`` starts with a time column name."""
    for line in head.lstrip("\ufeff").splitlines():
        if line.strip() and not line.startswith("#"):
            first = re.split(r"[,;\t]", line, maxsplit=1)[0].strip().strip('"')
            return bool(_TIME_NAMES.match(first))
    return False


def read_csv_recording(path: str | Path) -> Recording:
    """Read a plain CSV recording (time s, positions mm)."""
    path = Path(path)
    source = str(path)
    text = read_text(path)
    lines = [(n + 1, ln) for n, ln in enumerate(text.lstrip("\ufeff").splitlines())
             if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise MastswayInputError(f"{source}: the file is empty")
    header_line, header = lines[0]
    delimiter = _delimiter(header)
    names = [c.strip() for c in next(csv.reader([header], delimiter=delimiter))]
    if not names or not _TIME_NAMES.match(names[0]):
        raise MastswayInputError(f"{source}: line {header_line}: the first column must be "
                                 f"'time' (s), found {names[0] if names else ''!r}")
    columns = names[1:]
    if not columns or any(not c for c in columns):
        raise MastswayInputError(f"{source}: line {header_line}: need named marker columns "
                                 f"after 'time'")
    if len(set(columns)) != len(columns):
        raise MastswayInputError(f"{source}: line {header_line}: duplicate column names")
    rows = lines[1:]
    if not rows:
        raise MastswayInputError(f"{source}: no frames (only a header row)")
    table = np.empty((len(rows), len(names)))
    reader = csv.reader(io.StringIO("\n".join(ln for _, ln in rows)), delimiter=delimiter)
    for i, ((line_no, _), cells) in enumerate(zip(rows, reader)):
        if len(cells) != len(names):
            hint = " (decimal commas? use '.' as the decimal separator)" \
                if delimiter == "," and len(cells) > len(names) else ""
            raise MastswayInputError(f"{source}: line {line_no}: {len(cells)} fields, "
                                     f"expected {len(names)}{hint}")
        table[i] = [_number(c, source, f"line {line_no}, column {j + 1} ({names[j]!r})")
                    if c.strip() else np.nan for j, c in enumerate(cells)]
    time = table[:, 0]
    if np.any(~np.isfinite(time)) or np.any(np.diff(time) <= 0):
        raise MastswayInputError(f"{source}: the time column is not strictly increasing "
                                 f"and complete")
    if len(time) < 2:
        raise MastswayInputError(f"{source}: need at least two rows to know the rate")
    rate = float(1.0 / np.median(np.diff(time)))
    markers, positions, kind = _markers(columns, table[:, 1:])
    return Recording(markers=markers, time=time, positions=positions, rate=rate, kind=kind,
                     source=source, meta={"format": "csv", "delimiter": delimiter})


def _delimiter(header: str) -> str:
    """The field separator of a CSV header row (tab, semicolon or comma)."""
    for delim in ("\t", ";", ","):
        if delim in header:
            return delim
    return ","


def _markers(columns: list[str], values: np.ndarray):
    """Group ``NAME X/Y/Z`` triplets into 3D markers, else one coordinate per marker."""
    triplets = len(columns) % 3 == 0 and all(
        columns[k].endswith(f" {axis}") and columns[k][:-2] == columns[k - k % 3][:-2]
        for k, axis in zip(range(len(columns)), "XYZ" * (len(columns) // 3)))
    if triplets:
        names = [columns[k][:-2] for k in range(0, len(columns), 3)]
        positions = {n: values[:, 3 * k:3 * k + 3].copy() for k, n in enumerate(names)}
        return names, positions, "3d"
    positions = {}
    for k, name in enumerate(columns):
        xyz = np.zeros((values.shape[0], 3))
        xyz[:, 0] = values[:, k]
        xyz[np.isnan(values[:, k])] = np.nan
        positions[name] = xyz
    return list(columns), positions, "1d"
