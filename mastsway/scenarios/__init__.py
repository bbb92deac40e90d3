"""Sway in operation: scenarios (script + prescribed motions), their library, results and metrics.

``load_scenario("reach-out")`` or ``load_scenario("my.toml")`` gives a
:class:`Scenario`; ``run_scenario(scenario, system, parameters)`` a
:class:`ScenarioResult` with sway relative to the reach carriage and metrics.
"""
import importlib

__all__ = ["Scenario", "ScenarioResult", "library", "load_scenario", "run_scenario"]
_HOME = {"Scenario": "spec", "library": "spec", "load_scenario": "spec", "ScenarioResult": "results",
         "run_scenario": "run"}


def __getattr__(name: str):
    """Import on first use: results and metrics pull in scipy.signal, which a plain
    ``simulate`` does not need (start-up time)."""
    if name in _HOME:
        return getattr(importlib.import_module(f"mastsway.scenarios.{_HOME[name]}"), name)
    raise AttributeError(f"module 'mastsway.scenarios' has no attribute {name!r}")
