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

from mastsway.errors import MastswayInputError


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

    @classmethod
    def from_data(cls, data: dict) -> "LiftScheme":
        lift = data["lift"]
        d_max = {name: (j["rollers"][0] - j["rollers"][1]) if "rollers" in j else lift["d_max"]
                 for name, j in data["joints"].items() if j.get("slide") == "stage"}
        scheme = lift.get("scheme", "hilo")
        return cls(scheme, float(lift["h_min"]), float(lift["h_max"]),
                   float(lift["h_f"]) if scheme == "hilo" else None, d_max)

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
