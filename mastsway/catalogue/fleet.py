"""Fleet charts: the sway test over many builds, heights and loads, as a brochure shows it.

For every build (a catalogue build or any built-in mast), every fork height
of its grid and every load its capacity chart allows there, one *cell*: the
sway test with the build's default parameters (the physical joint model for a
catalogue build) and its natural modes.  Per cell:

* ``settling_s``: time after release (s) from which the top marker (the inner
  stage's) stays within +-``band`` mm (default 10 mm) of its rest, over the
  script's sway (0 when it never leaves the band, inf if it never settles);
* ``peak_mm``: the largest |x| of the top marker after release, mm;
* ``f1_hz``: the first natural frequency about the pre-pull equilibrium, Hz.

Cells whose load is above the chart are not run (blank in the maps).  Cells run on a local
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

COLUMNS = ("build", "height_mm", "load_kg", "settling_s", "peak_mm", "f1_hz")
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


def run_cell(cell: Cell, band: float = 10.0) -> dict:
    """One cell's figures (module docstring)."""
    from mastsway.model.loader import load_model
    from mastsway.model.parameters import resolve_parameters
    from mastsway.model.system import build_system
    from mastsway.simulation.modes import natural_modes
    from mastsway.simulation.checkpoint import SwayCheckpoint

    model = load_model(None, [], mast=cell.build)
    system = build_system(model, cell.height, cell.load)
    params = resolve_parameters(model, None, cell.height, cell.load)
    trace = SwayCheckpoint(system).run(params)
    top = list(system.markers)[-1]
    x = trace.deflection[top]
    f1 = float(natural_modes(system, params).frequencies[0])
    return {"build": cell.build, "height_mm": cell.height, "load_kg": cell.load,
            "settling_s": settling_time(trace.time, x, band), "peak_mm": float(np.abs(x).max()), "f1_hz": f1}


def read_cells(path: Path) -> list[dict]:
    """The rows of an earlier (partial) run's cells.csv, or none."""
    if not path.exists():
        return []
    rows = []
    with path.open(newline="") as fh:
        for row in csv.DictReader(fh):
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
              progress=None, scheduler: str | None = None) -> list[dict]:
    """Run every cell not yet in ``out``/cells.csv; the rows.  On a local process pool of
    ``workers``, or on Dask (``scheduler``: "local", "tcp://HOST:PORT" or "serial", as
    :func:`mastsway.campaign.distributed.run_tasks` takes it)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "cells.csv"
    rows = read_cells(path)
    done = {(r["build"], round(r["height_mm"], 3), round(r["load_kg"], 3)) for r in rows}
    todo = [c for c in cells if c.key not in done]

    def record(row):
        rows.append(row)
        write_text(path, _csv(rows), "--out")
        if progress:
            progress(row)

    if scheduler is not None:
        from mastsway.campaign.distributed import run_tasks

        tasks = {f"{c.build}|{c.height!r}|{c.load!r}": (c, band) for c in todo}
        if tasks:
            run_tasks(run_cell, tasks, None if scheduler == "local" else scheduler,
                      on_result=lambda _id, row: record(row), n_workers=max(1, workers))
    elif workers <= 1:
        for c in todo:
            record(run_cell(c, band))
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(run_cell, c, band) for c in todo]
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


def draw_maps(rows: list[dict], out: str | Path) -> list[Path]:
    """One PNG per build: settling time, peak deflection and f1 as heat maps over (height, load)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mastsway.files.outputs import StagedOutputs

    paths = []
    builds = dict.fromkeys(r["build"] for r in rows)
    with StagedOutputs() as staged:
        for name in builds:
            mine = [r for r in rows if r["build"] == name]
            hs = sorted({r["height_mm"] for r in mine})
            ms = sorted({r["load_kg"] for r in mine})
            fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), constrained_layout=True)
            for ax, (key, label) in zip(axes, (("settling_s", "settling into +-10 mm [s]"),
                                               ("peak_mm", "peak deflection [mm]"), ("f1_hz", "f1 [Hz]"))):
                grid = np.full((len(ms), len(hs)), np.nan)
                for r in mine:
                    v = r[key]
                    grid[ms.index(r["load_kg"]), hs.index(r["height_mm"])] = v if math.isfinite(v) else np.nan
                im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
                ax.set_xticks(range(len(hs)), [f"{h / 1000:g}" for h in hs])
                ax.set_yticks(range(len(ms)), [f"{m:g}" for m in ms])
                ax.set_xlabel("fork height [m]")
                ax.set_ylabel("load [kg]")
                ax.set_title(label)
                for (i, j), v in np.ndenumerate(grid):
                    if np.isfinite(v):
                        ax.text(j, i, f"{v:.3g}", ha="center", va="center", color="w", fontsize=8)
                fig.colorbar(im, ax=ax)
            fig.suptitle(name)
            target = Path(out) / f"{name}.png"
            fig.savefig(staged.path(target, "--out"), format="png")
            plt.close(fig)
            paths.append(target)
    return paths


def default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))
