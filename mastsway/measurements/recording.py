"""The in-memory form of a motion-capture recording, whatever file it came from.

A :class:`Recording` holds what the readers (QTM 3D/6DOF TSV, C3D, plain CSV)
have in common: the marker (or rigid-body) names in file order, the time of
every frame in seconds, the marker positions in millimetres in the capture
(QTM global) frame with NaN where a marker was not seen, and the frame rate.
Preprocessing (:mod:`mastsway.measurements.preprocess`) turns it into a
:class:`mastsway.trace.SwayTrace` following the test procedure of thesis
section 5.3.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mastsway.errors import MastswayInputError


@dataclass(frozen=True)
class Event:
    """A labelled instant in a recording (QTM EVENT line or C3D EVENT group).

    name : label; time : s in the file's time base; frame : frame number or None.
    """

    name: str
    time: float
    frame: int | None = None


@dataclass(frozen=True)
class Gap:
    """A run of consecutive missing samples of one marker.

    start : index of the first missing sample (0-based row index);
    length : number of missing samples; duration (s) = length / rate.
    """

    start: int
    length: int

    @property
    def stop(self) -> int:
        """Index one past the last missing sample."""
        return self.start + self.length


@dataclass
class Recording:
    """A motion-capture recording.

    Attributes
    ----------
    markers : names in file order (for a 6DOF export: the rigid bodies, whose
        positions serve as markers).
    time : (N,) s, the file's time of every frame (QTM: time since the start of
        the untrimmed measurement, so a trimmed export does not start at 0).
    positions : marker name -> (N, 3) mm in the capture frame, NaN for gaps.
    rate : frame rate, Hz.
    kind : "3d", "6dof" or "1d" (a plain CSV with one coordinate per marker,
        stored in the x column with y = z = 0).
    bodies : rigid-body names of a 6DOF export (empty otherwise).
    events : events in the file.
    source : the path the recording was read from.
    frames : (N,) frame numbers as written in the file (1-based in QTM).
    rotations : body name -> (N, 3, 3) rotation matrices of a 6DOF export.
    meta : header fields and reader notes (format, gap convention, ...).
    """

    markers: list[str]
    time: np.ndarray
    positions: dict[str, np.ndarray]
    rate: float
    kind: str = "3d"
    bodies: list[str] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    source: str = ""
    frames: np.ndarray | None = None
    rotations: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        """Names from the file are made printable (control characters such as terminal escape
        codes become their escapes, e.g. ``\\x1b``): they reach terminals, plots and reports."""
        from mastsway.files.inputs import printable

        if all(n.isprintable() for n in (*self.markers, *self.bodies, *(e.name for e in self.events))):
            return
        self.markers = [printable(n) for n in self.markers]
        self.bodies = [printable(n) for n in self.bodies]
        self.positions = {printable(n): v for n, v in self.positions.items()}
        self.rotations = {printable(n): v for n, v in self.rotations.items()}
        self.events = [Event(printable(e.name), e.time, e.frame) for e in self.events]
        if isinstance(self.meta.get("residuals"), dict):
            self.meta = {**self.meta, "residuals": {printable(n): v for n, v in self.meta["residuals"].items()}}

    @property
    def n_frames(self) -> int:
        """Number of frames (rows)."""
        return int(self.time.shape[0])

    @property
    def duration(self) -> float:
        """Time from the first to the last frame, s."""
        return float(self.time[-1] - self.time[0]) if self.n_frames else 0.0

    def marker(self, name: str) -> np.ndarray:
        """The (N, 3) positions (mm) of marker ``name``; a clear error if absent."""
        try:
            return self.positions[name]
        except KeyError:
            shown = ", ".join(repr(m) for m in self.markers[:12]) or "none"
            more = f" and {len(self.markers) - 12} more" if len(self.markers) > 12 else ""
            raise MastswayInputError(f"{self.source}: marker {name!r} is not in the file "
                                     f"(markers: {shown}{more})") from None

    def missing(self, name: str) -> np.ndarray:
        """(N,) bool, True where marker ``name`` has no position."""
        return np.isnan(self.marker(name)).any(axis=1)

    def gaps(self, name: str) -> list[Gap]:
        """The runs of missing samples of marker ``name``, in time order."""
        return find_gaps(self.missing(name))


def find_gaps(missing: np.ndarray) -> list[Gap]:
    """Runs of True in a boolean array, as :class:`Gap` objects."""
    padded = np.concatenate(([False], np.asarray(missing, bool), [False]))
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    starts, stops = edges[0::2], edges[1::2]
    return [Gap(int(a), int(b - a)) for a, b in zip(starts, stops)]
