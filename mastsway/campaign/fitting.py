"""The per-configuration fit of a campaign (``mastsway campaign run``, issue 5).

:func:`fit_configuration` is the module-level, picklable function the campaign
runner hands to Dask: it fits one configuration of a campaign file with the
campaign's settings and returns the row of the campaign table, with the
measured and simulated sway (every marker, for the report's fit plots) and the
characteristics f, zeta, A of both (section 8.2).  Each Dask task runs in one
process (workers=1; Dask spreads the configurations), and stores its
simulations in ``<out>/evaluations/<key>.sqlite`` (``out``: the campaign's
output folder; without one, ``<campaign folder>/<stem>-evaluations/``) so that a
retried or resumed task computes nothing twice.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from mastsway.errors import MastswayInputError

THESIS_SPACES = ("thesis", "table-7.1", "table_7_1")
DERIVED_SPACES = ("default", "derived")      # spaces.load_space's names: no file


def store_path(campaign_path: str | Path, key: str, out: str | Path | None = None) -> Path:
    """Where the simulations of configuration ``key`` are stored."""
    if out is not None:
        return Path(out) / "evaluations" / f"{key}.sqlite"
    path = Path(campaign_path)
    return path.parent / f"{path.stem}-evaluations" / f"{key}.sqlite"


def trace_json(time, deflection: dict) -> dict[str, list[float]]:
    """``{"time": [s], marker: [mm], ...}`` (exact float round trip through JSON)."""
    return {"time": [float(t) for t in time], **{m: [float(x) for x in v] for m, v in deflection.items()}}


def characteristics_json(trace: dict[str, list[float]], held: dict[str, float] | None = None) -> dict:
    """Per marker ``[f Hz, zeta -, A mm]`` (damped frequency, damping ratio, deflection before
    release; section 8.2, eqs. 8.1-8.4) of a :func:`trace_json` trace; NaN where the fit fails."""
    from mastsway.measurements.characteristics import characterize_marker

    out = {}
    t = np.asarray(trace["time"])
    for marker, x in trace.items():
        if marker == "time":
            continue
        try:
            c = characterize_marker(t, np.asarray(x), (held or {}).get(marker), marker)
            out[marker] = [float(c.frequency), float(c.damping_ratio), float(c.deflection)]
        except (ValueError, RuntimeError, FloatingPointError):
            out[marker] = [float("nan")] * 3
    return out


def campaign_criterion(campaign) -> "Criterion":  # noqa: F821
    """The eq. 7.1 criterion of a campaign's ``[fit]`` settings (markers weighted 1, window s,
    reference offsets): the same for every per-configuration fit and for the joint map."""
    from mastsway.identification.criterion import Criterion

    return Criterion.from_options({m: 1.0 for m in campaign.fit.markers}, campaign.fit.window,
                                  fit_offset=campaign.fit.fit_offset)


def fit_configuration(campaign_path: str, key: str, out: str | None = None) -> dict:
    """Fit configuration ``key`` of the campaign file: returns ``{"key", "height",
    "load", "parameters", "intervals", "criterion", "rms", "fit_offset", "offsets",
    "undetermined", "at_bound", "evaluations", "integration_error", "fit_accuracy",
    "recalibrated", "integration_bias_share", "integration_notes", "release_time", "sim_sets",
    "traces": {"measured", "simulated"}, "characteristics": {"measured", "simulated"}}``.

    Units and meanings: parameters in file units, J in mm^2 (eq. 7.1), RMS in mm; offsets:
    the fitted reference offsets in mm per fit marker (``[fit] fit_offset``); the
    integration check of :meth:`~mastsway.identification.problem.FitProblem.fit`:
    integration_error, the sway at the result against an rtol 1e-8 integration, and
    fit_accuracy, what the calibration promised, mm (None if the check could not run),
    integration_bias_share, how far the exact sway would move each estimate as a share of
    its interval's half-width, recalibrated, the first result when the fit refined again at
    a tolerance calibrated there (:meth:`~mastsway.identification.problem.FitProblem.run`,
    else None), and integration_notes
    (:meth:`~mastsway.identification.search.FitResult.integration_notes`); release s from the
    recording's start; sim_sets: the ``--set`` strings it simulated with, the calibrated fit
    tolerance included.  The fit's ``space`` is "thesis" (Table 7.1 of the model file),
    "default" or "derived" (:func:`~mastsway.identification.spaces.load_space`) or a
    space file relative to the campaign file.  The simulated trace is the whole measured
    duration at the fitted parameters."""
    from mastsway.campaign.spec import load_campaign
    from mastsway.campaign.tasks import simulate_sway
    from mastsway.identification.measurement import load_measurement
    from mastsway.identification.problem import FitSetup
    from mastsway.identification.store import EvaluationStore

    campaign = load_campaign(campaign_path)
    conf = next((c for c in campaign.configurations if c.key == key), None)
    if conf is None:
        raise MastswayInputError(f"campaign {campaign_path}: no configuration {key!r}")
    measured = load_measurement(conf.measurement, conf.markers or None, release_time=conf.release_time)
    model_file = None if campaign.model is None else str(campaign.model)
    spec = campaign.fit.space
    space = ("table-7.1" if spec.lower() in THESIS_SPACES else spec.lower() if spec.lower() in DERIVED_SPACES
             else campaign.folder / spec)
    setup = FitSetup.create(conf.height, conf.load, criterion=campaign_criterion(campaign),
                            model_file=model_file, sets=tuple(campaign.sets),
                            params=campaign.base_parameters, space=space)
    problem = setup.bind(measured).calibrate()
    with EvaluationStore(store_path(campaign.path, key, out)) as store:
        result = problem.run(campaign.fit.method, store=store, workers=1, screen=campaign.fit.screen)
    # at the fit's own calibrated integrator and tolerance (config.sets; recalibrated at the
    # result if the first one did not hold there), not the model's uncalibrated fit_rtol,
    # which for a light mast is ~0.7 mm off
    config = result.config
    sim = simulate_sway(conf.height, conf.load, result.parameters, float(measured.time[-1]),
                        tuple(config.as_sets()), model_file, campaign.base_parameters)
    traces = {"measured": trace_json(measured.time, measured.deflection),
              "simulated": trace_json(sim["time"], {m: v for m, v in sim.items() if m != "time"})}
    held = measured.meta.get("deflection_before_release")
    return {"key": key, "height": conf.height, "load": conf.load,
            "parameters": result.parameters,
            "intervals": {n: list(v) for n, v in result.identifiability.intervals.items()
                          if n in result.free},
            "criterion": result.criterion, "rms": result.rms,
            "fit_offset": result.fit_offset, "offsets": result.offsets,
            "undetermined": result.undetermined, "at_bound": list(result.at_bound),
            "evaluations": result.evaluations,
            "integration_error": result.integration_error, "fit_accuracy": result.fit_accuracy,
            "recalibrated": result.recalibration, "integration_bias_share": result.bias_shares(),
            "integration_notes": result.integration_notes(),
            "release_time": measured.meta.get("release_time"), "sim_sets": list(config.as_sets()),
            "traces": traces,
            "characteristics": {"measured": characteristics_json(traces["measured"], held),
                                "simulated": characteristics_json(traces["simulated"])}}
