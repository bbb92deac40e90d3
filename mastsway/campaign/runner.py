"""Run a campaign: fit every configuration (resumably, on Dask) and write the Table 7.2-like table.

Layout of the output folder ``DIR``::

    DIR/fits/<key>.json     one finished fit per configuration (kept across runs and errors)
    DIR/table.csv, DIR/table.md   the campaign table (parameters, 95 % intervals, J, RMS)
    DIR/maps/<form>.json    parameter maps (:mod:`mastsway.campaign.maps`), one per form

``fit_func(campaign_path, key) -> row dict`` is a module-level function (so Dask
workers can import it) that fits one configuration and returns
``{"key", "height", "load", "parameters", "intervals", "criterion", "rms"}``;
the identification package provides it (see the report of issue 5).
"""
from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any, Callable

from mastsway.campaign.distributed import run_tasks
from mastsway.campaign.maps import FittedPoint, build_map, check_support, fixed_values, leave_one_out
from mastsway.campaign.report import CampaignRow
from mastsway.campaign.spec import Campaign

FitFunc = Callable[[str, str], dict[str, Any]]


def row_from_json(d: dict) -> CampaignRow:
    return CampaignRow(d["key"], float(d["height"]), float(d["load"]), {k: float(v) for k, v in d["parameters"].items()},
                       {k: (float(v[0]), float(v[1])) for k, v in d.get("intervals", {}).items()},
                       float(d["criterion"]), float(d.get("rms", float("nan"))))


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def finished_fits(campaign: Campaign, out: Path) -> dict[str, CampaignRow]:
    """Fits already stored under ``out/fits`` for configurations of the campaign."""
    keys = {c.key for c in campaign.configurations}
    rows = {}
    for f in sorted((out / "fits").glob("*.json")):
        if f.stem in keys:
            rows[f.stem] = row_from_json(json.loads(f.read_text(encoding="utf-8")))
    return rows


def run_campaign(campaign: Campaign, out: str | Path, fit_func: FitFunc, scheduler: str | None = None,
                 on_row: Callable[[CampaignRow], None] | None = None) -> list[CampaignRow]:
    """Fit the configurations not yet stored in ``out``; write the table and maps; rows in campaign order.

    The map forms are checked against the configurations before any fit runs,
    so a campaign that cannot support its maps fails at once (one line).
    """
    out = Path(out)
    (out / "fits").mkdir(parents=True, exist_ok=True)
    fake = [FittedPoint(c.height, c.load, {}) for c in campaign.configurations]
    for form in campaign.maps.forms:
        check_support(fake, form, campaign.maps.degree)
    done = finished_fits(campaign, out)
    todo = {c.key: (str(campaign.path), c.key) for c in campaign.configurations if c.key not in done}

    def store(key: str, row: dict) -> None:
        _write_atomic(out / "fits" / f"{key}.json", json.dumps(row, indent=2) + "\n")
        done[key] = row_from_json(row)
        if on_row:
            on_row(done[key])

    run_tasks(fit_func, todo, scheduler, on_result=store)
    rows = [done[c.key] for c in campaign.configurations]
    write_tables(rows, out)
    write_maps(campaign, rows, out)
    return rows


def write_tables(rows: list[CampaignRow], out: Path) -> None:
    """``table.csv`` (value, ci_low, ci_high per parameter) and ``table.md`` (value [low, high])."""
    names = sorted({n for r in rows for n in r.parameters}, key=lambda n: (n[0] != "k", n))
    with open(out / "table.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["height_mm", "load_kg", *[f"{n}{s}" for n in names for s in ("", "_ci_low", "_ci_high")],
                    "J_mm2", "rms_mm"])
        for r in rows:
            cells = []
            for n in names:
                lo, hi = r.intervals.get(n, ("", ""))
                cells += [repr(r.parameters.get(n, "")), lo, hi]
            w.writerow([r.height, r.load, *cells, r.criterion, r.rms])
    lines = ["| h [m] | m [kg] | " + " | ".join(names) + " | J [mm²] | RMS [mm] |",
             "|" + "---|" * (len(names) + 4)]
    for r in rows:
        cells = [f"{r.parameters[n]:.3g}" + (f" [{r.intervals[n][0]:.3g}, {r.intervals[n][1]:.3g}]"
                                             if n in r.intervals else "") for n in names]
        lines.append(f"| {r.height / 1000:g} | {r.load:g} | " + " | ".join(cells)
                     + f" | {r.criterion:.4g} | {r.rms:.3g} |")
    _write_atomic(out / "table.md", "\n".join(lines) + "\n")


def points_of(rows: list[CampaignRow]) -> list[FittedPoint]:
    return [FittedPoint(r.height, r.load, r.parameters, r.intervals) for r in rows]


def write_maps(campaign: Campaign, rows: list[CampaignRow], out: Path) -> dict[str, Path]:
    """One map file per form of the campaign, with its leave-one-out errors alongside (``*.loo.json``)."""
    pts, names = points_of(rows), campaign.maps.parameters
    (out / "maps").mkdir(exist_ok=True)
    paths = {}
    for form in campaign.maps.forms:
        pmap = build_map(pts, form, names, campaign.maps.degree, fixed_values(pts, names))
        pmap.save(out / "maps" / f"{form}.json")
        loo = leave_one_out(pts, lambda r, f=form: build_map(r, f, names, campaign.maps.degree), form)
        _write_atomic(out / "maps" / f"{form}.loo.json", json.dumps(
            {"rms_log10_error": loo.rms_log_error(), "skipped": list(loo.skipped),
             "predictions": [{"height": p.height, "load": p.load, "predicted": p.predicted, "actual": p.actual}
                             for p in loo.predictions]}, indent=2) + "\n")
        paths[form] = out / "maps" / f"{form}.json"
    return paths
