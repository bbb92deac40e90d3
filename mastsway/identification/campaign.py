"""The per-configuration fit of a campaign (``mastsway campaign run``, issue 5).

:func:`fit_configuration` is the module-level, picklable function the campaign
runner hands to Dask: it fits one configuration of a campaign file with the
campaign's settings and returns the row of the campaign table.  Each Dask task
runs in one process (workers=1; Dask spreads the configurations), and stores
its simulations in ``<campaign folder>/<campaign stem>-evaluations/<key>.sqlite``
so that a retried or resumed task computes nothing twice.
"""
from __future__ import annotations

from pathlib import Path

from mastsway.errors import MastswayInputError

THESIS_SPACES = ("thesis", "table-7.1", "table_7_1")


def store_path(campaign_path: str | Path, key: str) -> Path:
    """Where the simulations of configuration ``key`` are stored."""
    path = Path(campaign_path)
    return path.parent / f"{path.stem}-evaluations" / f"{key}.sqlite"


def fit_configuration(campaign_path: str, key: str) -> dict:
    """Fit configuration ``key`` of the campaign file: returns ``{"key", "height",
    "load", "parameters", "intervals", "criterion", "rms", "undetermined",
    "evaluations"}`` (file units, J in mm^2, RMS in mm).  The fit's ``space`` is
    "thesis" (Table 7.1 of the model file) or a space file relative to the
    campaign file."""
    from mastsway.campaign.spec import load_campaign
    from mastsway.identification.batch import BatchEvaluator, SimConfig
    from mastsway.identification.criterion import Criterion
    from mastsway.identification.measurement import load_measurement
    from mastsway.identification.search import fit
    from mastsway.identification.spaces import load_space
    from mastsway.identification.store import EvaluationStore
    from mastsway.model.parameters import resolve_parameters

    campaign = load_campaign(campaign_path)
    conf = next((c for c in campaign.configurations if c.key == key), None)
    if conf is None:
        raise MastswayInputError(f"campaign {campaign_path}: no configuration {key!r}")
    criterion = Criterion.from_options({m: 1.0 for m in campaign.fit.markers}, campaign.fit.window)
    objective = criterion.bind(load_measurement(conf.measurement, conf.markers or None))
    config = SimConfig(conf.height, conf.load, criterion.sim_duration,
                       None if campaign.model is None else str(campaign.model), tuple(campaign.sets))
    model = config.model()
    base = resolve_parameters(model, campaign.base_parameters, conf.height, conf.load)
    spec = campaign.fit.space
    space = "table-7.1" if spec.lower() in THESIS_SPACES else campaign.folder / spec
    resolved = load_space(space, model, conf.height, conf.load).resolve(base)
    with EvaluationStore(store_path(campaign.path, key)) as store, \
            BatchEvaluator(config, store, workers=1) as evaluator:
        result = fit(evaluator, objective, resolved, campaign.fit.method)
    return {"key": key, "height": conf.height, "load": conf.load,
            "parameters": result.parameters,
            "intervals": {n: list(v) for n, v in result.identifiability.intervals.items()
                          if n in result.free},
            "criterion": result.criterion, "rms": result.rms,
            "undetermined": result.undetermined, "evaluations": result.evaluations}
