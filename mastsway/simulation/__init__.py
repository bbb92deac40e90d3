"""Scripted simulations of the sway test (thesis section 4.6)."""
from __future__ import annotations


def run_sway_test(height_mm: float, load_kg: float, *, model_file=None, overrides=(), params=None,
                  rtol: float | None = None):
    """Run the model's script (default: the section 4.6 sway test).

    height_mm: fork height, mm; load_kg: load mass, kg; overrides: ``--set``
    strings; params: "table-7.2", "table-6.1" or None (the model's default).
    Returns a :class:`~mastsway.simulation.results.SimulationResult`.
    """
    from mastsway.model.loader import load_model
    from mastsway.model.parameters import resolve_parameters
    from mastsway.model.system import build_system
    from mastsway.simulation.simulate import Simulation

    model = load_model(model_file, overrides)
    system = build_system(model, height_mm, load_kg)
    parameters = resolve_parameters(model, params, height_mm, load_kg)
    return Simulation(system, parameters, rtol=rtol).run()
