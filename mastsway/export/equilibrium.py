"""The linearisation point of the exports: the sway test's pre-pull equilibrium, clearance zero.

The same set-up as :func:`mastsway.simulation.modes.natural_modes` (clearance
set to zero, the equilibrium before the pull re-solved, pull off, locks
released), returned with the time and switches the kernels need.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mastsway.model.parameters import Parameters
from mastsway.model.system import MastSystem
from mastsway.simulation.sway_test import SwayTest


@dataclass
class Equilibrium:
    """system: the clearance-free configuration; q (ndof,) SI coordinates; time: script time (s)
    just after the locks are released; switches: the kernel switches then, pull off."""

    system: MastSystem
    q: np.ndarray
    time: float
    switches: np.ndarray


def pre_pull_equilibrium(system: MastSystem, parameters: Parameters) -> Equilibrium:
    """Clearance set to zero, the sway test's equilibrium before the pull (as ``modes``)."""
    lin = system.without_clearance()
    test = SwayTest(lin)
    pre, _ = test.equilibria(parameters)
    sw = test.switches
    sw[lin.km.sw_pull] = 0.0
    return Equilibrium(lin, pre[:lin.ndof], test.t_unlock, sw)
