"""Measured or designed motion time series from CSV files (a ``{csv = ..., column = ...}`` motion).

The file has a header row with ``time`` (s, strictly increasing) and the
channel's column (the channel's file unit: mm for x and z, rad for pitch);
the samples become a C2 cubic spline (:meth:`Profile.from_samples`), so the
acceleration the mast feels stays continuous.
"""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.physics.profiles import Profile


def read_series(path: str | Path, column: str, where: str) -> Profile:
    """The column ``column`` of the CSV file ``path`` against its ``time`` column as a Profile.

    ``where`` names the scenario field that refers to the file (for errors).
    """
    name = str(path)

    def fail(reason: str):
        raise MastswayInputError(f"{name}: {reason} ({where})")

    try:
        with open(path, newline="") as fh:
            rows = [r for r in csv.reader(fh) if r and any(c.strip() for c in r)]
    except OSError as exc:
        fail(f"cannot read the CSV file ({exc.strerror})")
    if not rows:
        fail("empty CSV file")
    header = [c.strip() for c in rows[0]]
    for col in ("time", column):
        if col not in header:
            fail(f"no column {col!r} (columns: {', '.join(header)})")
    it, ic = header.index("time"), header.index(column)
    t, y = [], []
    for k, row in enumerate(rows[1:], start=2):
        for idx, col, out in ((it, "time", t), (ic, column, y)):
            raw = row[idx].strip() if idx < len(row) else ""
            try:
                value = float(raw)
            except ValueError:
                fail(f"row {k}: column {col} = {raw!r}: not a number")
            if not np.isfinite(value):
                fail(f"row {k}: column {col} = {raw!r}: not finite")
            out.append(value)
    if len(t) < 2:
        fail(f"column {column}: needs at least 2 samples")
    t = np.asarray(t)
    steps = np.diff(t)
    if (steps <= 0).any():
        k = int(np.flatnonzero(steps <= 0)[0])
        fail(f"column time: not strictly increasing at row {k + 3} ({t[k + 1]:g} s after {t[k]:g} s)")
    return Profile.from_samples(t, np.asarray(y))
