"""Measured or designed motion time series from CSV files (a ``{csv = ..., column = ...}`` motion).

The file has a header row with ``time`` (s, strictly increasing) and the
channel's column (the channel's file unit: mm for x and z, rad for pitch);
the samples become a C2 cubic spline (:meth:`Profile.from_samples`), so the
acceleration the mast feels stays continuous.
"""
from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.physics.expressions import MAX_MAGNITUDE
from mastsway.physics.profiles import Profile

#: the closest samples of a motion series, s (closer ones make spline rates that overflow)
MIN_SAMPLE_STEP = 1e-6


def read_series(path: str | Path, column: str, where: str) -> Profile:
    """The column ``column`` of the CSV file ``path`` against its ``time`` column as a Profile.

    ``where`` names the scenario field that refers to the file (for errors).
    """
    name = str(path)

    def fail(reason: str):
        raise MastswayInputError(f"{name}: {reason} ({where})")

    from mastsway.files.inputs import TABLE_LIMIT, printable, read_bytes

    try:
        raw = read_bytes(path, TABLE_LIMIT, "CSV file")
    except MastswayInputError as exc:
        raise MastswayInputError(f"{exc} ({where})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        fail(f"not UTF-8 text (byte {exc.start})")
    rows = [r for r in csv.reader(io.StringIO(text, newline="")) if r and any(c.strip() for c in r)]
    if not rows:
        fail("empty CSV file")
    header = [c.strip() for c in rows[0]]
    for col in ("time", column):
        if col not in header:
            fail(f"no column {printable(col)!r} (columns: {printable(', '.join(header))[:200]})")
    it, ic = header.index("time"), header.index(column)
    t, y = [], []
    for k, row in enumerate(rows[1:], start=2):
        for idx, col, out in ((it, "time", t), (ic, column, y)):
            raw = row[idx].strip() if idx < len(row) else ""
            try:
                value = float(raw)
            except ValueError:
                fail(f"row {k}: column {col} = {raw!r}: not a number")
            if not np.isfinite(value) or abs(value) > MAX_MAGNITUDE:
                fail(f"row {k}: column {col} = {printable(raw)[:40]!r}: not a finite number of size "
                     f"<= {MAX_MAGNITUDE:g}")
            out.append(value)
    if len(t) < 2:
        fail(f"column {column}: needs at least 2 samples")
    t = np.asarray(t)
    steps = np.diff(t)
    if (steps <= 0).any():
        k = int(np.flatnonzero(steps <= 0)[0])
        fail(f"column time: not strictly increasing at row {k + 3} ({t[k + 1]:g} s after {t[k]:g} s)")
    if steps.min() < MIN_SAMPLE_STEP:
        k = int(np.argmin(steps))
        fail(f"column time: samples {steps[k]:.3g} s apart at row {k + 3} (at least {MIN_SAMPLE_STEP:g} s)")
    return Profile.from_samples(t, np.asarray(y))
