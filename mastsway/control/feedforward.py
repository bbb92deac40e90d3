"""Feedforward and feedback together: a scenario whose reach-carriage command is input-shaped.

:class:`ShapedScenario` is a scenario (``mastsway.scenarios``) whose base x command is replaced
by the shaped command ``sum_i A_i x_cmd(t - t_i)`` (:meth:`mastsway.export.shaping.Shaper.shape`,
exact); everything else is the scenario's.  Run it open loop or with the controller in the loop
(:mod:`mastsway.control.closed_loop`) like any scenario.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

from mastsway.errors import MastswayInputError
from mastsway.export.shaping import Shaper


@dataclass(frozen=True)
class ShapedScenario:
    """``base`` (a Scenario) with its base x command shaped by ``shaper``."""

    base: object
    shaper: Shaper

    def __getattr__(self, name):               # name, source, steps, script, constants, ...
        return getattr(self.base, name)

    def motions(self, system):
        m = self.base.motions(system)
        if m.base_x is None:
            raise MastswayInputError(f"{self.base.source}: shaping needs a reach-carriage (base x) command")
        return replace(m, base_x=self.shaper.shape(m.base_x))

    def with_last_step(self, duration: float) -> "ShapedScenario":
        from mastsway.control.closed_loop import with_last_step

        return ShapedScenario(with_last_step(self.base, duration), self.shaper)


def shaped(scenario, system, parameters, name: str = "zvd") -> ShapedScenario:
    """``scenario`` with a ZV or ZVD shaper on the first mode of the linear mast at ``system``."""
    from mastsway.export.commands import sway_mode
    from mastsway.export.shaping import design

    f, zeta = sway_mode(system, parameters)
    return ShapedScenario(scenario, design(name, f, zeta))
