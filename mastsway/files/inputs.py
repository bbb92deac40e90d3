"""Input files read with a size limit, and text from files made safe to print.

Every reader of a user file takes its bytes through :func:`read_bytes` or
:func:`read_text`: at most ``limit`` bytes are read (so ``/dev/zero``, a FIFO
that never ends or a wrong multi-gigabyte file costs ``limit`` bytes of memory,
not all of it), and each failure is one :class:`MastswayInputError` line
naming the file.  Text is UTF-8 with or without a byte-order mark.

:func:`printable` escapes control characters (terminal escape codes, NUL) in
names read from a file before they reach a terminal or a plot.
"""
from __future__ import annotations

from pathlib import Path

from mastsway.errors import MastswayInputError

MiB = 1 << 20
#: model, scenario, campaign, parameter-set and space files (TOML), fit and map files (JSON)
SETTINGS_LIMIT = 8 * MiB
#: recordings (QTM TSV, CSV, C3D), motion series
TABLE_LIMIT = 256 * MiB


def read_bytes(path: str | Path, limit: int = SETTINGS_LIMIT, what: str = "file") -> bytes:
    """The bytes of ``path``; a file larger than ``limit`` bytes is refused after reading at
    most ``limit + 1`` of them."""
    try:
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise MastswayInputError(f"{path}: cannot read the {what} ({exc.strerror or type(exc).__name__})") from None
    if len(data) > limit:
        raise MastswayInputError(f"{path}: larger than {limit / MiB:g} MiB: too large for a {what}")
    return data


def read_text(path: str | Path, limit: int = SETTINGS_LIMIT, what: str = "file") -> str:
    """The UTF-8 text of ``path`` (a leading byte-order mark dropped), at most ``limit`` bytes."""
    data = read_bytes(path, limit, what)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise MastswayInputError(f"{path}: not UTF-8 text (byte {exc.start}): not a {what}") from None


def printable(text: str) -> str:
    """``text`` with every non-printable character (ESC, NUL, a tab, a newline) written as
    its Python escape, e.g. ``"\\x1b[2J"``; printable text is returned unchanged."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)
