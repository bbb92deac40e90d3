"""``read_recording``: open any supported recording, recognised by its content.

QTM TSV (3D or 6DOF), C3D and plain CSV are told apart by their first bytes,
not only by the file extension, so a renamed export still loads and a file that
is none of these gets a one-line error naming it.
"""
from __future__ import annotations

from pathlib import Path

from mastsway.errors import MastswayInputError
from mastsway.measurements.c3d import looks_like_c3d, read_c3d
from mastsway.measurements.csv_reader import looks_like_csv, read_csv_recording
from mastsway.measurements.qtm_tsv import looks_like_qtm_tsv, read_qtm_tsv
from mastsway.measurements.recording import Recording


def detect_format(path: str | Path) -> str:
    """"qtm-tsv", "c3d" or "csv" from the content of ``path``."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            head = fh.read(4096)
    except OSError as exc:
        raise MastswayInputError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if not head.strip():
        raise MastswayInputError(f"{path}: the file is empty")
    text = head.decode("utf-8", errors="replace")
    if looks_like_qtm_tsv(text):
        return "qtm-tsv"
    if looks_like_c3d(head) and b"\x00" in head:
        return "c3d"
    if looks_like_csv(text):
        return "csv"
    # the file is not a recording: say what was expected, never echo what it holds
    ext = path.suffix.lower()
    if ext == ".c3d":
        raise MastswayInputError(f"{path}: not a C3D file (byte 2 is not 0x50)")
    if ext == ".tsv":
        raise MastswayInputError(f"{path}: line 1: not a QTM TSV header (expected 'NO_OF_FRAMES<TAB>n')")
    raise MastswayInputError(f"{path}: line 1: not a recording (expected a QTM TSV export starting with "
                             f"'NO_OF_FRAMES', a C3D file, or a CSV whose first column is 'time')")


def read_recording(path: str | Path) -> Recording:
    """Read a QTM TSV, C3D or CSV recording (positions mm, time s)."""
    fmt = detect_format(path)
    reader = {"qtm-tsv": read_qtm_tsv, "c3d": read_c3d, "csv": read_csv_recording}[fmt]
    return reader(path)
