"""Fleet charts: the sway test over many builds, heights and loads, as a brochure shows it.

For every build (a catalogue build or any built-in mast), every fork height
of its grid and every load its capacity chart allows there, one *cell*: the
sway test with the build's default parameters (the physical joint model for a
catalogue build) and its natural modes.  Per cell:

* ``settling_s``: time after release (s) from which the top marker (the inner
  stage's) stays within +-``band`` mm (default 10 mm) of its rest (0 when it
  never leaves the band).  The free sway is simulated for the script's sway
  time and, while it has not settled, for twice as long, up to ``cap`` s
  (default :data:`SETTLING_CAP`); settled means inside the band for at least
  :data:`HOLD_PERIODS` periods of f1 before the trace ends.  inf: not settled
  within ``sway_s`` ("> cap" in the table and the maps);
* ``peak_mm``: the largest |x| of the top marker after release, mm;
* ``f1_hz``: the first natural frequency about the pre-pull equilibrium, Hz
  (the linear model's validity warnings are not shown: the figure is a label);
* ``sway_s``: the length of the simulated free sway, s.

Cells whose load is above the chart are not run (hatched, "above chart", in the maps).  Cells run on a local
process pool or on Dask (as ``sweep`` does).  Every finished cell is appended to ``cells.csv`` (the file rewritten atomically), so
a run that is stopped resumes where it was: cells already there are skipped.
The maps (``<build>.png``: three heat maps over height x load) and
``table.csv`` (one row per build at its h_max and its chart's load there) are
written at the end.
"""
from __future__ import annotations

import csv
import io
import math
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mastsway.files.outputs import write_text

COLUMNS = ("build", "height_mm", "load_kg", "settling_s", "peak_mm", "f1_hz", "sway_s")
SETTLING_CAP = 120.0   #: s, the longest free sway simulated to find the settling time
HOLD_PERIODS = 2.0     #: periods of f1 inside the band before the trace ends that count as settled
DEFAULT_FRACTIONS = (0.5, 0.75, 1.0)       #: heights as fractions of h_max (rounded to 100 mm)
DEFAULT_LOADS = (0.0, 500.0, 1000.0, 1500.0, 2000.0, 2500.0)   #: kg


@dataclass(frozen=True)
class Cell:
    build: str
    height: float        # mm
    load: float          # kg

    @property
    def key(self) -> tuple[str, float, float]:
        return self.build, round(self.height, 3), round(self.load, 3)


def chart_of(build: str) -> tuple[float, list | None]:
    """(h_max mm, capacity chart or None) of a mast by name."""
    from mastsway.model.loader import load_model

    model = load_model(None, [], mast=build)
    return float(model.data["lift"]["h_max"]), model.data.get("capacity", {}).get("chart")


def plan(builds: list[str], fractions=DEFAULT_FRACTIONS, loads=DEFAULT_LOADS) -> list[Cell]:
    """The cells of a fleet chart: each build's heights x the loads its chart allows there."""
    from mastsway.model.catalogue import allowed_load

    cells = []
    for name in builds:
        h_max, chart = chart_of(name)
        for fr in fractions:
            h = min(h_max, round(fr * h_max / 100.0) * 100.0)
            allowed = allowed_load(chart, h) if chart else None
            for m in loads:
                if allowed is None or m <= allowed + 1e-9:
                    cells.append(Cell(name, h, float(m)))
    return list(dict.fromkeys(cells))


def settling_time(t: np.ndarray, x: np.ndarray, band: float) -> float:
    """Time (s) from which |x| <= band for the rest of the trace (0: never outside; inf: never settles)."""
    outside = np.nonzero(np.abs(x) > band)[0]
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    return float("inf") if last == len(x) - 1 else float(t[last + 1])


def settle(test, params, marker: str, band: float, f1: float, cap: float = SETTLING_CAP):
    """(settling time s or inf, the top marker's trace (t, x mm)) of the free sway of ``test``
    (a :class:`~mastsway.simulation.checkpoint.SwayCheckpoint`): the script's sway time, doubled while
    not settled (:data:`HOLD_PERIODS` periods of ``f1`` Hz inside the band before the end), up
    to ``cap`` s."""
    duration = min(test.sway_duration, cap)
    hold = HOLD_PERIODS / f1 if f1 > 0 else 0.0
    while True:
        trace = test.run(params, duration)
        t, x = trace.time, trace.deflection[marker]
        ts = settling_time(t, x, band)
        if ts == 0.0 or ts <= t[-1] - hold:
            return ts, t, x
        if duration >= cap:
            return math.inf, t, x
        duration = min(cap, 2.0 * duration)


def run_cell(cell: Cell, band: float = 10.0, cap: float = SETTLING_CAP) -> dict:
    """One cell's figures (module docstring)."""
    import warnings

    from mastsway.case import Case
    from mastsway.simulation.checkpoint import SwayCheckpoint
    from mastsway.simulation.modes import LinearValidityWarning, natural_modes

    case = Case.from_files(None, height=cell.height, load=cell.load, mast=cell.build)
    system, params = case.system(), case.resolved_parameters()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LinearValidityWarning)
        f1 = float(natural_modes(system, params).frequencies[0])
    top = list(system.markers)[-1]
    ts, t, x = settle(SwayCheckpoint(system), params, top, band, f1, cap)
    return {"build": cell.build, "height_mm": cell.height, "load_kg": cell.load,
            "settling_s": ts, "peak_mm": float(np.abs(x).max()), "f1_hz": f1, "sway_s": float(t[-1])}


def read_cells(path: Path) -> list[dict]:
    """The rows of an earlier (partial) run's cells.csv, or none (rows of an older file
    without every column are left out: they are run again)."""
    if not path.exists():
        return []
    rows = []
    with path.open(newline="") as fh:
        for row in csv.DictReader(fh):
            if all(row.get(k) not in (None, "") for k in COLUMNS):
                rows.append({"build": row["build"], **{k: float(row[k]) for k in COLUMNS[1:]}})
    return rows


def _csv(rows: list[dict], columns=COLUMNS) -> str:
    out = io.StringIO()
    w = csv.DictWriter(out, fieldnames=list(columns), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(r[k]) if isinstance(r[k], float) else r[k]) for k in columns})
    return out.getvalue()


def run_chart(cells: list[Cell], out: str | Path, workers: int = 1, band: float = 10.0,
              progress=None, scheduler: str | None = None, cap: float = SETTLING_CAP) -> list[dict]:
    """Run every cell not yet in ``out``/cells.csv (a cell that did not settle within a
    shorter sway than ``cap`` s is run again); the rows.  On a local process pool of
    ``workers``, or on Dask (``scheduler``: "local", "tcp://HOST:PORT" or "serial", as
    :func:`mastsway.campaign.distributed.run_tasks` takes it)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "cells.csv"
    rows = [r for r in read_cells(path) if math.isfinite(r["settling_s"]) or r["sway_s"] >= cap - 1e-6]
    done = {(r["build"], round(r["height_mm"], 3), round(r["load_kg"], 3)) for r in rows}
    todo = [c for c in cells if c.key not in done]

    def record(row):
        rows.append(row)
        write_text(path, _csv(rows), "--out")
        if progress:
            progress(row)

    if scheduler is not None:
        from mastsway.campaign.distributed import run_tasks

        tasks = {f"{c.build}|{c.height!r}|{c.load!r}": (c, band, cap) for c in todo}
        if tasks:
            run_tasks(run_cell, tasks, None if scheduler == "local" else scheduler,
                      on_result=lambda _id, row: record(row), n_workers=max(1, workers))
    elif workers <= 1:
        for c in todo:
            record(run_cell(c, band, cap))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(run_cell, c, band, cap) for c in todo]
            for fut in as_completed(futures):
                record(fut.result())
    wanted = {c.key for c in cells}
    return [r for r in rows if (r["build"], round(r["height_mm"], 3), round(r["load_kg"], 3)) in wanted]


def catalogue_table(rows: list[dict]) -> list[dict]:
    """Per build: the cell at its highest height and the largest load run there."""
    best = {}
    for r in rows:
        b = best.get(r["build"])
        if b is None or (r["height_mm"], r["load_kg"]) > (b["height_mm"], b["load_kg"]):
            best[r["build"]] = r
    return list(best.values())


def cell_label(row: dict | None, key: str, above_chart: bool) -> str:
    """The text of one heat-map cell: its value, "> N s" (not settled within N s of sway),
    "above chart" (a load the capacity chart does not allow there) or "not run"."""
    if row is None:
        return "above\nchart" if above_chart else "not run"
    v = row[key]
    if math.isfinite(v):
        return f"{v:.2f}" if key == "f1_hz" else f"{v:.1f}"
    return f"> {row['sway_s']:g} s"


def draw_maps(rows: list[dict], out: str | Path, band: float = 10.0) -> list[Path]:
    """One PNG per build: settling time, peak deflection and f1 as heat maps over (height, load).

    Every cell carries its value; a cell that did not settle within its sway is drawn dark
    with "> N s"; a (height, load) of the grid above the build's capacity chart is hatched
    and labelled "above chart"."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from mastsway.files.outputs import StagedOutputs
    from mastsway.model.catalogue import allowed_load

    paths = []
    builds = dict.fromkeys(r["build"] for r in rows)
    with StagedOutputs() as staged:
        for name in builds:
            mine = [r for r in rows if r["build"] == name]
            hs = sorted({r["height_mm"] for r in mine})
            ms = sorted({r["load_kg"] for r in mine})
            chart = chart_of(name)[1]
            by_cell = {(r["load_kg"], r["height_mm"]): r for r in mine}
            fig, axes = plt.subplots(1, 3, figsize=(13, 1.6 + 0.45 * max(4, len(ms))), constrained_layout=True)
            for ax, (key, label) in zip(axes, (("settling_s", f"settling into +-{band:g} mm [s]"),
                                               ("peak_mm", "peak deflection [mm]"), ("f1_hz", "f1 [Hz]"))):
                grid = np.full((len(ms), len(hs)), np.nan)
                for r in mine:
                    v = r[key]
                    grid[ms.index(r["load_kg"]), hs.index(r["height_mm"])] = v if math.isfinite(v) else np.nan
                cmap = matplotlib.colormaps["viridis"].with_extremes(bad="white")
                im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap=cmap)
                ax.set_xticks(range(len(hs)), [f"{h / 1000:g}" for h in hs])
                ax.set_yticks(range(len(ms)), [f"{m:g}" for m in ms])
                ax.set_xlabel("fork height [m]")
                ax.set_ylabel("load [kg]")
                ax.set_title(label)
                for (i, j), v in np.ndenumerate(grid):
                    r = by_cell.get((ms[i], hs[j]))
                    if r is None:
                        allowed = allowed_load(chart, hs[j]) if chart else None
                        above = chart is not None and (allowed is None or ms[i] > allowed + 1e-9)
                        ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, facecolor="0.92", edgecolor="0.5",
                                               hatch="///", linewidth=0))
                        ax.text(j, i, cell_label(None, key, above), ha="center", va="center",
                                fontsize=8, color="0.2")
                    elif np.isfinite(v):
                        dark = im.norm(v) < 0.6 if np.isfinite(im.norm(v)) else True
                        ax.text(j, i, cell_label(r, key, False), ha="center", va="center", fontsize=8,
                                color="w" if dark else "k")
                    else:
                        ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, facecolor="0.15", linewidth=0))
                        ax.text(j, i, cell_label(r, key, False), ha="center", va="center", fontsize=8, color="w")
                fig.colorbar(im, ax=ax)
            fig.suptitle(name)
            target = Path(out) / f"{name}.png"
            fig.savefig(staged.path(target, "--out"), format="png", dpi=110)
            plt.close(fig)
            paths.append(target)
    return paths


def default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))
