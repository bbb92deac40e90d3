"""Run a scenario on one mast configuration: bind, simulate, post-process."""
from __future__ import annotations

from mastsway.scenarios.metrics import DEFAULT_BAND
from mastsway.scenarios.results import ScenarioResult
from mastsway.scenarios.spec import Scenario


def run_scenario(scenario: Scenario, system, parameters, rtol: float | None = None,
                 band: float = DEFAULT_BAND) -> ScenarioResult:
    """Simulate ``scenario`` on ``system`` (MastSystem) with ``parameters`` (Parameters).

    ``rtol``: integrator tolerance (default: the model's [solver].rtol);
    ``band``: settling band half-width, mm.
    """
    from mastsway.simulation.simulate import Simulation

    motions = scenario.motions(system)
    sim = Simulation(motions.bind(system), parameters, scenario.script(system.model), rtol).run()
    return ScenarioResult.from_simulation(scenario.name, scenario.constants(system), motions, sim, band)
