"""The numerical settings of a case: the ``[solver]`` table, typed.

Units: tolerances are relative (-) except ``atol_angle`` (rad), ``atol_slide`` (mm) and
``atol_rate`` (rad/s, mm/s for a slide); ``max_step`` and ``fit_max_step`` in s;
``fit_accuracy`` and ``static_tol`` as described below.  Values keep the type the model
file gave them, so that :meth:`SolverSettings.as_dict` is the table as read.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping

#: the loosest settings under which the accuracy the documentation states still holds (scripted
#: runs: sway within 0.04 mm of an rtol 1e-8 run at rtol 1e-4; fits: sway within fit_accuracy mm)
LIMITS = {"rtol": 1e-3, "fit_accuracy": 0.1}
#: the settings a fit's calibration chooses (:meth:`SolverSettings.calibrated`), in that order
CALIBRATED = ("fit_method", "fit_rtol")


@dataclass(frozen=True)
class SolverSettings:
    """The integrators' and the static solver's settings (a model file's ``[solver]``).

    rtol: relative tolerance of scripted runs; atol_angle (rad), atol_slide (mm), atol_rate
    (rad/s, mm/s): absolute tolerances; max_step: largest step of scripted runs, s;
    static_tol: relative residual of SIMULATE/STATIC; fit_rtol: relative tolerance of fit
    evaluations (a calibration tightens it); fit_accuracy: the sway accuracy a fit's
    calibration holds, mm; fit_max_step: largest step of fit evaluations, s; fit_method: the
    fit's integrator ("rosenbrock", "rodas", "bdf" or "auto"); extra: further keys of the
    table, kept as given.
    """

    rtol: float
    atol_angle: float
    atol_slide: float
    atol_rate: float
    max_step: float
    static_tol: float
    fit_rtol: float
    fit_accuracy: float
    fit_method: str = "auto"
    fit_max_step: float | None = None
    extra: tuple[tuple[str, Any], ...] = ()

    @classmethod
    def from_table(cls, table: Mapping[str, Any]) -> "SolverSettings":
        """The settings of a validated ``[solver]`` table (the loader checked every value)."""
        names = {f.name for f in dataclasses.fields(cls)} - {"extra"}
        given = {k: v for k, v in table.items() if k in names}
        extra = tuple((k, v) for k, v in table.items() if k not in names)
        return cls(**given, extra=extra)

    def as_dict(self) -> dict[str, Any]:
        """The ``[solver]`` table (``fit_max_step`` left out when not set)."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "extra"}
        if out["fit_max_step"] is None:
            del out["fit_max_step"]
        return {**out, **dict(self.extra)}

    def calibrated(self, fit_method: str, fit_rtol: float) -> "SolverSettings":
        """These settings with a fit's calibrated integrator and tolerance."""
        return dataclasses.replace(self, fit_method=fit_method, fit_rtol=fit_rtol)

    def changes(self, base: "SolverSettings") -> tuple[str, ...]:
        """``solver.NAME=VALUE`` strings (a model file's ``--set`` form) that turn ``base`` into
        these settings: what a result records of its integrator settings (a calibration's
        integrator and tolerance both, once either differs)."""
        mine, theirs = self.as_dict(), base.as_dict()
        changed = [k for k, v in mine.items() if theirs.get(k) != v or type(theirs.get(k)) is not type(v)]
        if any(k in CALIBRATED for k in changed):
            changed += [k for k in CALIBRATED if k not in changed]
        changed.sort(key=lambda k: CALIBRATED.index(k) if k in CALIBRATED else -1)   # a calibration's last
        return tuple(f"solver.{k}={mine[k]}" if isinstance(mine[k], str) else f"solver.{k}={mine[k]!r}"
                     for k in changed)

    def looser_than_limits(self, keys: tuple[str, ...]) -> list[str]:
        """Warnings (one line each) for the settings of ``keys`` looser than :data:`LIMITS`."""
        out = []
        for key in keys:
            value, limit = getattr(self, key), LIMITS[key]
            if value > limit:
                out.append(f"solver.{key} = {value:g} is looser than {limit:g}: results may miss the "
                           f"accuracy the documentation states")
        return out
