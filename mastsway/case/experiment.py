"""What a case runs: the model's script, a scenario, or a fit's sway test."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Experiment:
    """The experiment of a case.

    scenario: a library scenario name or a scenario TOML file (None: the model's
    ``[script]``, the sway test of thesis section 4.6); settings: the scenario's
    ``scenario.NAME=VALUE`` settings; sway_seconds: for a fit, the seconds of sway after
    the release that each candidate simulates (the criterion's window and shift), s.
    """

    scenario: str | None = None
    settings: tuple[str, ...] = ()
    sway_seconds: float | None = None

    @property
    def kind(self) -> str:
        """``"scenario"``, ``"fit"`` (the sway test's first seconds, at the fit's tolerances) or ``"script"``."""
        if self.scenario is not None:
            return "scenario"
        return "fit" if self.sway_seconds is not None else "script"

    @property
    def solver_limits(self) -> tuple[str, ...]:
        """The solver settings whose looseness matters to this experiment (see
        :data:`~mastsway.case.solver_settings.LIMITS`)."""
        return ("fit_accuracy",) if self.kind == "fit" else ("rtol",)
