"""Lift schemes: how the stage and free-lift strokes follow from the fork height.

A mast's stages are synchronised by chains: every stage rises the same
relative stroke x_m above the one it runs in (the thesis' couplers, Table 4.6).
A chain anchored on body A, running over a pulley on body B to body C keeps
its length when C moves twice as far as B relative to A; that is the ratio of
every chain below, so each chain-lifted member rises x_m relative to the
member its pulley sits on.

* **HiLo** (thesis eqs. 3.6, 3.7): the free-lift cylinder on the inner stage
  lifts the fork carriage by 2 x_f (chain over the piston) up to the free-lift
  height h_f with the stages retracted; then the main cylinder extends the
  stages.  With S stages above the mast frame the inner stage rises S x_m, so
  ``x_f = (min(h, h_f) - h_min)/2`` and ``x_m = max(0, h - h_f)/S``
  (S = 2 for the thesis' Triplex: eq. 3.7, h = 2 x_m + h_f).
  A fork-height *motion* that crosses h_f hands over smoothly
  (:meth:`LiftScheme.handover_free_stroke`): over the band h_f +- w/2
  (``[lift] handover_band`` w, default 200 mm) the free-lift share of the fork
  speed falls from 1 to 0 as a quintic smoothstep, so neither stroke's rate
  jumps; the sharp split of eqs. 3.6, 3.7 would jump the inner stage from rest
  to v/S and the piston from v/2 to rest at the same instant (an impulse the
  model cannot represent: the forks bounce on the free-lift chain).
  ASSUMPTION: real masts cushion the free-lift cylinder into its end stop while
  the main cylinder takes over the flow; the thesis has no hand-over (its raise
  runs the two strokes one after the other, each from rest).
* **Tele**: no free lift; the fork carriage hangs on a chain anchored on the
  stage below the inner stage, over the inner stage's top pulley, so it rises
  x_m relative to the inner stage while the stages extend:
  ``h = h_min + (S + 1) x_m`` (Duplex: 2 x_m, Triplex: 3 x_m).

The fork carriage's slide itself is a free coordinate held by its chain: the
ratio is a consequence of the chain routing in the model file, which the
tests check (constant chain length, fork height against time).  A stage's
roller overlap is ``d = d_max - x_m`` (eq. 3.4), d_max from the joint's
rollers (or the thesis' [lift] d_max).  All lengths in mm.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mastsway.errors import MastswayInputError

DEFAULT_HANDOVER_BAND = 200.0      #: mm, width of the HiLo hand-over band around h_f


@dataclass
class Strokes:
    """Piston strokes for a fork height, mm: free lift x_f and each stage's relative stroke x_m."""

    x_f: float
    x_m: float


@dataclass(frozen=True)
class LiftScheme:
    """scheme "hilo" or "tele"; h_min, h_f (HiLo), h_max mm; stage roller overlaps d_max (mm) by joint."""

    scheme: str
    h_min: float
    h_max: float
    h_f: float | None
    d_max: dict
    handover_band: float = DEFAULT_HANDOVER_BAND

    @classmethod
    def from_data(cls, data: dict) -> "LiftScheme":
        lift = data["lift"]
        d_max = {name: (j["rollers"][0] - j["rollers"][1]) if "rollers" in j else lift["d_max"]
                 for name, j in data["joints"].items() if j.get("slide") == "stage"}
        scheme = lift.get("scheme", "hilo")
        return cls(scheme, float(lift["h_min"]), float(lift["h_max"]),
                   float(lift["h_f"]) if scheme == "hilo" else None, d_max,
                   float(lift.get("handover_band", DEFAULT_HANDOVER_BAND)))

    @property
    def stages(self) -> int:
        """S: the stages above the mast frame."""
        return len(self.d_max)

    def check_height(self, height: float, what: str = "height") -> None:
        """Refuse a fork height (mm) outside [h_min, h_max]; ``what``: the field that gave it."""
        if not self.h_min <= height <= self.h_max:
            raise MastswayInputError.of(what, f"{height:g}", f"outside this mast's [h_min, h_max] = "
                                        f"[{self.h_min:g}, {self.h_max:g}] mm")

    def strokes(self, height: float) -> Strokes:
        """Free-lift and stage strokes (mm) that put the forks at ``height`` mm."""
        self.check_height(height)
        if self.scheme == "hilo":
            return Strokes((min(height, self.h_f) - self.h_min) / 2, max(0.0, height - self.h_f) / self.stages)
        return Strokes(0.0, (height - self.h_min) / (self.stages + 1))

    def affine(self, height: float) -> tuple[tuple[float, float], tuple[float, float]]:
        """((slope, intercept) of x_f, (slope, intercept) of x_m) in h on the regime holding ``height``."""
        s = self.stages
        if self.scheme == "tele":
            return (0.0, 0.0), (1.0 / (s + 1), -self.h_min / (s + 1))
        if height < self.h_f:
            return (0.5, -self.h_min / 2), (0.0, 0.0)
        return (0.0, (self.h_f - self.h_min) / 2), (1.0 / s, -self.h_f / s)

    def overlap(self, joint: str, height: float) -> float:
        """Roller overlap d of stage joint ``joint`` at fork height ``height``, mm (eq. 3.4)."""
        return self.d_max[joint] - self.strokes(height).x_m

    def minimum_overlaps(self) -> dict[str, float]:
        """Each stage's roller overlap at h_max, mm (must stay > 0)."""
        return {j: self.overlap(j, self.h_max) for j in self.d_max}

    def handover_half_width(self, start: float) -> float:
        """Half-width b (mm) of the hand-over band for a motion from fork height ``start`` mm:
        half of ``handover_band``, narrowed so that the band never holds the start (whose
        strokes are the sharp split's), so the blend starts from the configuration's strokes."""
        return min(0.5 * self.handover_band, abs(start - self.h_f))

    def handover_free_stroke(self, h, dh, ddh, half: float):
        """Free-lift stroke x_f (mm), its rate and acceleration along a fork-height motion.

        h, dh, ddh: fork height (mm), its rate (mm/s) and acceleration (mm/s^2), arrays;
        half: the band's half-width b (mm, > 0).  With u = (h - h_f + b) / 2b clipped to
        [0, 1], the free-lift share of the fork speed is s = 1 - u^3 (10 - 15 u + 6 u^2):
        ``dx_f/dh = s/2`` and ``x_m = (h - h_min - 2 x_f) / S`` (so the fork height stays
        exactly h).  Outside the band this is eqs. 3.6, 3.7; x_f ends at (h_f - h_min)/2
        at h_f + b, as the sharp split does at h_f.  x_f is C3 in h: along a C2 height
        command every stroke is C2 in time (continuous acceleration, no rate jumps).
        Returns (x_f, dx_f/dt, d2x_f/dt2).
        """
        h, dh, ddh = (np.asarray(a, dtype=float) for a in (h, dh, ddh))
        width = 2.0 * half
        u = np.clip((h - self.h_f + half) / width, 0.0, 1.0)
        below = self.h_f - half - self.h_min
        # x_f = below/2 + (W/2) (u - int_0^u smoothstep),  int_0^u smoothstep = u^4 (2.5 - 3 u + u^2)
        x_f = 0.5 * np.where(h <= self.h_f - half, h - self.h_min,
                             below + width * (u - u ** 4 * (2.5 - 3.0 * u + u * u)))
        share = 1.0 - u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)
        dshare = -30.0 * u * u * (1.0 - u) ** 2 / width            # d share / dh, 1/mm
        return x_f, 0.5 * share * dh, 0.5 * (dshare * dh * dh + share * ddh)
