"""Run a campaign: fit every configuration (resumably, on Dask) and write the Table 7.2-like table.

Layout of the output folder ``DIR``::

    DIR/fits/<key>.json     one finished fit per configuration (kept across runs and errors),
                            with measured and simulated traces and f, zeta, A of both
    DIR/evaluations/        the simulations of each fit (resumed fits compute nothing twice)
    DIR/table.csv, DIR/table.md   the campaign table (parameters, 95 % intervals, J, RMS)
    DIR/maps/<form>.json    parameter maps (:mod:`mastsway.campaign.maps`), one per form
    DIR/maps/<form>.loo.json  leave-one-configuration-out errors: log10 parameters and sway
    DIR/maps/joint.fit.json   what the joint map achieved: J summed over the configurations
    DIR/joint/<id>.json       the joint fits (all configurations, and without each one), reused
                              by a resumed run when their inputs are unchanged

``fit_func(campaign_path, key, out) -> row dict`` is a module-level function (so
Dask workers can import it) that fits one configuration and returns
``{"key", "height", "load", "parameters", "intervals", "criterion", "rms"}``
and optionally ``"traces"``, ``"characteristics"``;
:func:`mastsway.campaign.fitting.fit_configuration` is the real one.
"""
from __future__ import annotations

import csv
import hashlib
import json
from contextlib import nullcontext
from dataclasses import asdict
from pathlib import Path
from typing import Any, Callable

import numpy as np

from mastsway.campaign.distributed import TaskRunner
from mastsway.campaign.maps import (FittedPoint, LooSummary, ParameterMap, build_map, check_support, fixed_values,
                                    leave_one_out, loo_summary)
from mastsway.campaign.rows import FLAG_LEGEND, CampaignRow, read_fit, row_from_json  # noqa: F401
from mastsway.campaign.spec import Campaign, Configuration
from mastsway.campaign.tasks import simulate_sway
from mastsway.errors import MastswayInputError
from mastsway.identification.batch import PERSISTENT_FAILURES
from mastsway.campaign.fitting import DERIVED_SPACES, THESIS_SPACES
from mastsway.files.outputs import StagedOutputs, check_output_folder, write_text

#: bump when a fit's result changes for the same inputs: stored fits are redone (2: a fit whose
#: integration check fails at its result refines again at a recalibrated tolerance)
FIT_VERSION = 2

FitFunc = Callable[[str, str, str], dict[str, Any]]


def _file_digest(path: Path | None) -> str | None:
    if path is None:
        return None
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _result_settings(fit) -> dict:
    """The ``[fit]`` settings a fit's result depends on: all but the grid's screening window,
    which changes only its cost."""
    return {k: v for k, v in asdict(fit).items() if k != "screen"}


def fit_fingerprint(campaign: Campaign, conf: Configuration, model_data: dict) -> str:
    """Hash of everything a configuration's fit depends on: the recording's content, the
    parameter space (file content, or the model's Table 7.1), the fit settings, the
    configuration's marker map and release time, the base parameters and the model
    (every value after the campaign's ``sets``).  A stored fit is reused only while it is
    unchanged."""
    space = campaign.fit.space
    space_file = None if space.lower() in THESIS_SPACES + DERIVED_SPACES else campaign.folder / space
    inputs = {"version": FIT_VERSION, "height": conf.height, "load": conf.load,
              "recording": _file_digest(conf.measurement), "markers": conf.markers,
              "release_time": conf.release_time, "fit": _result_settings(campaign.fit),
              "space": _file_digest(space_file) if space_file is not None and space_file.is_file() else space,
              "base_parameters": campaign.base_parameters, "model": model_data}
    return hashlib.sha256(json.dumps(inputs, sort_keys=True, default=str).encode()).hexdigest()[:32]


def fingerprints(campaign: Campaign) -> dict[str, str]:
    """:func:`fit_fingerprint` of every configuration, by key."""
    from mastsway.case import Mast

    mast = Mast.load(campaign.model, campaign.sets)
    return {c.key: fit_fingerprint(campaign, c, mast.model.data) for c in campaign.configurations}


def finished_fits(campaign: Campaign, out: Path, prints: dict[str, str] | None = None,
                  note: Callable[[str], None] | None = None) -> dict[str, CampaignRow]:
    """Fits already stored under ``out/fits`` for configurations of the campaign, when their
    inputs are unchanged (``prints``: :func:`fingerprints`); a stale or damaged fit is
    left to be fitted again, and ``note`` says why."""
    prints = fingerprints(campaign) if prints is None else prints
    rows = {}
    for conf in campaign.configurations:
        f = out / "fits" / f"{conf.key}.json"
        if not f.is_file():
            continue
        try:
            d = read_fit(f)
        except MastswayInputError as exc:
            if note:
                note(f"{exc}: fitting {conf.key} again")
            continue
        if d.get("fingerprint") != prints[conf.key]:
            if note:
                note(f"{conf.key}: its recording, space, fit settings or model changed since {f} was "
                     f"fitted: fitting it again")
            continue
        rows[conf.key] = row_from_json(d)
    return rows


def run_campaign(campaign: Campaign, out: str | Path, fit_func: FitFunc, scheduler: str | None = None,
                 on_row: Callable[[CampaignRow], None] | None = None,
                 note: Callable[[str], None] | None = None, progress: bool = False) -> list[CampaignRow]:
    """Fit the configurations not yet stored in ``out`` (or whose inputs changed); write the
    table and maps; rows in campaign order.  ``note`` receives one line per stage (progress
    of the long ones included); ``progress`` draws a bar with the time left on stderr for the
    fits and the joint map's fits.

    The map forms are checked against the configurations before any fit runs,
    so a campaign that cannot support its maps fails at once (one line).
    """
    out = Path(out)
    check_output_folder(out / "fits", "--out")
    fake = [FittedPoint(c.height, c.load, {}) for c in campaign.configurations]
    for form in campaign.maps.forms:
        check_support(fake, form, campaign.maps.degree)
    write_text(out / "campaign.json", json.dumps({"name": campaign.name, "file": str(campaign.path)}, indent=2)
               + "\n")
    prints = fingerprints(campaign)
    done = finished_fits(campaign, out, prints, note)
    todo = {c.key: (str(campaign.path), c.key, str(out)) for c in campaign.configurations if c.key not in done}
    say = note or (lambda _: None)
    say(f"{len(done)} of {len(campaign.configurations)} configurations stored; fitting {len(todo)}"
        + (f" ({', '.join(todo)})" if todo else ""))

    def store(key: str, row: dict) -> None:
        row = {**row, "fingerprint": prints[key]}
        write_text(out / "fits" / f"{key}.json", json.dumps(row, indent=2) + "\n")
        done[key] = row_from_json(row)
        for line in row.get("integration_notes", ()):    # the fit's integration check (FitProblem.run)
            say(f"{key}: {line}")
        if on_row:
            on_row(done[key])

    with TaskRunner(scheduler, progress=progress) as runner:
        runner.run(fit_func, todo, on_result=store, desc="configuration fits")
        rows = [done[c.key] for c in campaign.configurations]
        write_tables(rows, out)
        write_maps(campaign, rows, out, runner, say)
    return rows


def write_tables(rows: list[CampaignRow], out: Path) -> None:
    """``table.csv`` (value, ci_low, ci_high, flag per parameter; flag: "at_bound",
    "undetermined", both joined by ";", or empty) and ``table.md`` (value [low, high], a value
    on a bound of the space or undetermined marked as explained under the table)."""
    names = sorted({n for r in rows for n in r.parameters}, key=lambda n: (n[0] != "k", n))
    with StagedOutputs("--out") as staged:
        with staged.path(out / "table.csv").open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["height_mm", "load_kg",
                        *[f"{n}{s}" for n in names for s in ("", "_ci_low", "_ci_high", "_flag")],
                        "J_mm2", "rms_mm"])
            for r in rows:
                cells = []
                for n in names:
                    lo, hi = r.intervals.get(n, ("", ""))
                    cells += [repr(r.parameters.get(n, "")), lo, hi, ";".join(f.replace(" ", "_") for f in r.flags(n))]
                w.writerow([r.height, r.load, *cells, r.criterion, r.rms])
        lines = ["| h [m] | m [kg] | " + " | ".join(names) + " | J [mm²] | RMS [mm] |",
                 "|" + "---|" * (len(names) + 4)]
        for r in rows:
            cells = [f"{r.parameters[n]:.3g}{r.mark(n)}" + (f" [{r.intervals[n][0]:.3g}, {r.intervals[n][1]:.3g}]"
                                                            if n in r.intervals else "") for n in names]
            lines.append(f"| {r.height / 1000:g} | {r.load:g} | " + " | ".join(cells)
                         + f" | {r.criterion:.4g} | {r.rms:.3g} |")
        if any(r.at_bound or r.undetermined for r in rows):
            lines += ["", FLAG_LEGEND + "."]
        staged.text(out / "table.md", "\n".join(lines) + "\n")


def points_of(rows: list[CampaignRow]) -> list[FittedPoint]:
    return [FittedPoint(r.height, r.load, r.parameters, r.intervals) for r in rows]


def measured_traces(fits: dict[str, dict]) -> dict[str, dict[str, np.ndarray]]:
    """``{key: {"time": s, marker: mm}}``: the measured sway stored with each fit of ``fits``
    (key -> :func:`read_fit`), where it has one."""
    traces = {}
    for key, fit in fits.items():
        tr = fit.get("traces", {}).get("measured")
        if tr:
            traces[key] = {k: np.asarray(v, float) for k, v in tr.items()}
    return traces


def sway_rms(measured: dict[str, np.ndarray], simulated: dict[str, np.ndarray], markers, window: float) -> float:
    """RMS (mm) of simulated - measured over the markers and 0 <= t <= ``window`` s after release
    (sqrt of eq. 7.1 per sample); the simulation is sampled at the measured times."""
    t = measured["time"]
    sel = (t >= -1e-9) & (t <= window + 1e-9)
    res = [np.interp(t[sel], simulated["time"], simulated[m]) - measured[m][sel] for m in markers if m in measured]
    return float(np.sqrt(np.mean(np.concatenate(res) ** 2)))


def loo_sway_errors(campaign: Campaign, loo: LooSummary, rows: list[CampaignRow],
                    measured: dict[str, dict[str, np.ndarray]],
                    sim_sets: dict[str, list[str]] | None = None) -> dict[str, float | str]:
    """RMS sway error (mm, fit window, fit markers) of each left-out configuration simulated with the
    parameters the map built without it predicts (unmapped ones: median of the others), or why
    that simulation failed (a map may extrapolate to a mast with no equilibrium); ``measured``:
    :func:`measured_traces`; ``sim_sets``: each configuration's fit's ``--set`` strings, its
    calibrated integrator and tolerance included (default: the campaign's sets)."""
    sim_sets = sim_sets or {}
    by_hm = {(r.height, r.load): r for r in rows}
    tasks = {}
    for p in loo.predictions:
        row = by_hm[(p.height, p.load)]
        if row.key not in measured:
            continue
        others = [q for q in points_of(rows) if (q.height, q.load) != (p.height, p.load)]
        values = {**fixed_values(others, campaign.maps.parameters), **p.predicted}
        duration = float(measured[row.key]["time"][-1])
        sets = sim_sets.get(row.key) or campaign.sets    # its fit's calibrated integrator settings
        tasks[row.key] = (p.height, p.load, values, duration, tuple(sets),
                          None if campaign.model is None else str(campaign.model), campaign.base_parameters)
    errors: dict[str, float | str] = {}
    for key, args in tasks.items():   # a few 0.1 s simulations: cheaper here than on a cluster
        try:
            errors[key] = sway_rms(measured[key], simulate_sway(*args), campaign.fit.markers, campaign.fit.window)
        except PERSISTENT_FAILURES as exc:
            errors[key] = f"its predicted parameters do not simulate ({exc})"
    return errors


def sway_entry(error: float | str | None) -> dict:
    """``{"sway_rms_mm": mm or None}``, with ``"sway_failure"`` when the simulation failed."""
    return {"sway_rms_mm": None, "sway_failure": error} if isinstance(error, str) else {"sway_rms_mm": error}


def form_map(campaign: Campaign, rows: list[CampaignRow], out: Path, form: str,
             runner: TaskRunner, note: Callable[[str], None] | None = None
             ) -> tuple[ParameterMap, LooSummary, dict | None]:
    """The map of one form over all fitted configurations, its leave-one-out summary and, for the
    joint map, what its fit achieved (J summed over the configurations, mm^2)."""
    pts, names, degree = points_of(rows), campaign.maps.parameters, campaign.maps.degree
    if form != "joint":
        pmap = build_map(pts, form, names, degree, fixed_values(pts, names))
        return pmap, leave_one_out(pts, lambda r: build_map(r, form, names, degree), form), None
    from mastsway.campaign.joint import fit_joint_maps

    full, without = fit_joint_maps(campaign, pts, out, runner, note)
    loo = loo_summary(pts, [w if isinstance(w, str) else w.map for w in without], form)
    summary = {"criterion_mm2": full.criterion, "start_criterion_mm2": full.start_criterion,
               "point_fits_criterion_mm2": float(sum(r.criterion for r in rows)),
               "per_configuration": {r.key: {"joint_mm2": j, "point_fit_mm2": r.criterion}
                                     for r, j in zip(rows, full.per_configuration)},
               "evaluations": full.evaluations, "message": full.message}
    return full.map, loo, summary


def write_maps(campaign: Campaign, rows: list[CampaignRow], out: Path,
               runner: TaskRunner | None = None, note: Callable[[str], None] | None = None) -> dict[str, Path]:
    """One map file per form of the campaign, with its leave-one-out errors alongside (``*.loo.json``):
    log10 parameter errors and, where the fits stored their measured sway, the RMS sway error (mm).
    The joint map's fit is summarised in ``joint.fit.json``; its fits run on ``runner`` (default:
    in this process)."""
    (out / "maps").mkdir(exist_ok=True)
    keys = {(r.height, r.load): r.key for r in rows}
    fits = {r.key: read_fit(out / "fits" / f"{r.key}.json") for r in rows}
    measured = measured_traces(fits)
    sim_sets = {key: fit.get("sim_sets") for key, fit in fits.items()}
    paths = {}
    with TaskRunner("serial") if runner is None else nullcontext(runner) as runner:
        for form in campaign.maps.forms:
            if note:
                note(f"{form} map: fitting" + (f" (the map and {len(rows)} leave-one-out maps, each a joint fit "
                                               f"over the recordings; this is the long stage)"
                                               if form == "joint" else ""))
            pmap, loo, summary = form_map(campaign, rows, out, form, runner, note)
            pmap.save(out / "maps" / f"{form}.json")
            if summary is not None:
                write_text(out / "maps" / f"{form}.fit.json", json.dumps(summary, indent=2) + "\n")
            if note:
                note(f"{form} map: simulating the {len(loo.predictions)} leave-one-out predictions")
            sway = loo_sway_errors(campaign, loo, rows, measured, sim_sets)
            write_text(out / "maps" / f"{form}.loo.json", json.dumps(
                {"rms_log10_error": loo.rms_log_error(), "skipped": list(loo.skipped),
                 "sway_window_s": campaign.fit.window, "sway_markers": list(campaign.fit.markers),
                 "predictions": [{"height": p.height, "load": p.load, "predicted": p.predicted, "actual": p.actual,
                                  **sway_entry(sway.get(keys[(p.height, p.load)]))}
                                 for p in loo.predictions]}, indent=2) + "\n")
            paths[form] = out / "maps" / f"{form}.json"
    return paths
