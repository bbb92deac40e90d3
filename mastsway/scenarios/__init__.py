"""Sway in operation: scenarios (script + prescribed motions), their library, results and metrics.

``load_scenario("reach-out")`` or ``load_scenario("my.toml")`` gives a
:class:`Scenario`; ``run_scenario(scenario, system, parameters)`` a
:class:`ScenarioResult` with sway relative to the reach carriage and metrics.
"""
from mastsway.scenarios.results import ScenarioResult
from mastsway.scenarios.run import run_scenario
from mastsway.scenarios.spec import Scenario, library, load_scenario

__all__ = ["Scenario", "ScenarioResult", "library", "load_scenario", "run_scenario"]
