"""Sway traces: the common currency of measured and simulated sway tests.

A :class:`SwayTrace` holds the x deflection of the model markers
(``mast_frame``, ``middle_guide``, ``inner_guide``) against time measured from
the release of the pull (thesis section 5.3, step 7).  Measurements (after
preprocessing) and simulations produce the same type, so that the sway
characteristics (section 8.2) and the fit criterion (eq. 7.1) treat both alike.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MODEL_MARKERS = ("mast_frame", "middle_guide", "inner_guide")


@dataclass
class SwayTrace:
    """Marker deflections after release.

    Attributes
    ----------
    time : (N,) array, s, time since the release of the pull (0 = release).
    deflection : dict marker name -> (N,) array, mm, x deflection relative to
        the equilibrium before the pull.
    source : str, where the trace came from (a file name or "simulation").
    """

    time: np.ndarray
    deflection: dict[str, np.ndarray]
    source: str = ""
    meta: dict = field(default_factory=dict)

    @property
    def rate(self) -> float:
        """Sample rate, Hz (from the median time step)."""
        return float(1.0 / np.median(np.diff(self.time)))

    @property
    def markers(self) -> list[str]:
        return list(self.deflection)

    def window(self, duration: float, start: float = 0.0) -> "SwayTrace":
        """The samples with start <= time <= start + duration (s)."""
        sel = (self.time >= start - 1e-9) & (self.time <= start + duration + 1e-9)
        return SwayTrace(self.time[sel], {k: v[sel] for k, v in self.deflection.items()},
                         self.source, dict(self.meta))

    def distance(self, other: "SwayTrace") -> float:
        """The largest deflection difference (mm) from ``other`` over the markers of both
        (same sample times)."""
        return max(float(np.max(np.abs(self.deflection[m] - other.deflection[m])))
                   for m in self.deflection if m in other.deflection)

    def to_csv(self, path) -> None:
        """Write ``time,<marker>,...`` (s, mm) with a header row."""
        names = self.markers
        data = np.column_stack([self.time] + [self.deflection[n] for n in names])
        np.savetxt(path, data, delimiter=",", header=",".join(["time", *names]),
                   comments="", fmt="%.6f")
