"""The one place a command turns its mast options into a :class:`~mastsway.case.Case`."""
from __future__ import annotations

from mastsway.case import Case


def case_from_options(height: float, load: float, model_file: str | None = None, sets=(),
                      params: str | None = None, *, scenario: str | None = None,
                      sway_seconds: float | None = None) -> Case:
    """The validated case of ``--height --load --model/--mast --set --params`` (``--mast NAME``
    arrives as ``model_file = "mast:NAME"``, see :func:`~mastsway.cli.options.with_mast_options`);
    ``scenario``: ``--scenario`` (its ``--set scenario.NAME=VALUE`` settings are split from the
    model's); ``sway_seconds``: a fit's simulated seconds after release (its solver warnings are
    a fit's)."""
    from mastsway.scenarios.spec import SET_PREFIX

    scenario_sets = tuple(s for s in sets if s.strip().startswith(SET_PREFIX))
    model_sets = tuple(s for s in sets if s not in scenario_sets)
    return Case.from_files(None if model_file is None else str(model_file), height=height, load=load,
                           sets=model_sets, params=params, scenario=scenario,
                           scenario_settings=scenario_sets, sway_seconds=sway_seconds)
