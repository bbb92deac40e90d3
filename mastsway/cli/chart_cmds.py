"""``mastsway chart``: fleet charts over the catalogue's builds (mastsway.catalogue.fleet)."""
from __future__ import annotations

import json
import math

import click


def _floats(text: str | None, option: str, default):
    from mastsway.errors import MastswayInputError

    if text is None:
        return default
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise MastswayInputError(f"{option} {text!r}: expected comma-separated numbers") from None
    if not values or any(v < 0 for v in values):
        raise MastswayInputError(f"{option} {text!r}: expected numbers >= 0")
    return values


@click.command()
@click.option("--out", "out", type=click.Path(file_okay=False), required=True,
              help="Folder for cells.csv (resumable), table.csv and one heat-map PNG per build.")
@click.option("--mast", "masts", multiple=True, metavar="NAME",
              help="A build or built-in mast (repeatable; default: every catalogue build of --type/--class).")
@click.option("--type", "kind", default=None, help="Only catalogue builds of this type, e.g. triplex-hilo.")
@click.option("--class", "klass", default=None, help="Only catalogue builds of this class, e.g. 2.0t.")
@click.option("--heights", default=None, metavar="F,F,..",
              help="Fork heights as fractions of each build's h_max (default 0.5,0.75,1).")
@click.option("--loads", default=None, metavar="KG,KG,..",
              help="Loads, kg (default 0,500,...,2500); those above a build's chart are skipped.")
@click.option("--band", type=float, default=10.0, show_default=True, help="Settling band half-width, mm.")
@click.option("--settle-cap", "cap", type=click.FloatRange(min=0, min_open=True), default=120.0, show_default=True,
              help="Longest free sway simulated for the settling time, s (a cell not settled by then: '> cap').")
@click.option("--workers", type=int, default=None, help="Local worker processes (default: up to 2).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Run the cells on Dask distributed: 'local' (a local cluster of --workers) or "
                   "tcp://HOST:PORT (an existing cluster); default: --workers processes here.")
@click.option("--no-maps", is_flag=True, help="Only the CSV files, no heat maps.")
@click.option("--json", "as_json", is_flag=True, help="Print the catalogue table as JSON.")
def chart(out, masts, kind, klass, heights, loads, band, cap, workers, scheduler, no_maps, as_json):
    """Fleet chart: the sway test over builds x heights x loads; settling time into +-band,
    peak deflection and first frequency as heat maps per build, and one table over the builds.
    Rerun with the same --out to resume."""
    from mastsway.catalogue import fleet
    from mastsway.errors import MastswayInputError
    from mastsway.model.catalogue import catalogue_builds
    from mastsway.model.library import mast_names
    from mastsway.files.outputs import check_output_folder, write_text

    check_output_folder(out, "--out")
    if masts:
        known = set(catalogue_builds()) | set(mast_names())
        bad = [m for m in masts if m not in known]
        if bad:
            raise MastswayInputError(f"--mast {bad[0]!r}: unknown mast (see `mastsway masts`)")
        names = list(masts)
    else:
        names = [n for n, b in catalogue_builds().items()
                 if (kind is None or b["type"] == kind) and (klass is None or b["class"] == klass)]
        if not names:
            raise MastswayInputError(f"--type {kind!r} --class {klass!r}: no catalogue build matches")
    fractions = _floats(heights, "--heights", fleet.DEFAULT_FRACTIONS)
    if any(not 0 < f <= 1 for f in fractions):
        raise MastswayInputError(f"--heights {heights!r}: fractions of h_max must lie in (0, 1]")
    cells = fleet.plan(names, fractions, _floats(loads, "--loads", fleet.DEFAULT_LOADS))
    rows = fleet.run_chart(cells, out, workers or fleet.default_workers(), band, scheduler=scheduler,
                           cap=cap)
    table = fleet.catalogue_table(rows)
    write_text(f"{out}/table.csv", fleet._csv(table), "--out")
    if not no_maps:
        fleet.draw_maps(rows, out, band)
    if as_json:
        click.echo(json.dumps(table, indent=2))
        return
    click.echo(f"{'build':<28}{'h [mm]':>8}{'m [kg]':>8}{'settling [s]':>13}{'peak [mm]':>11}{'f1 [Hz]':>9}")
    for r in table:
        settling = f"{r['settling_s']:.2f}" if math.isfinite(r["settling_s"]) else f"> {r['sway_s']:g}"
        click.echo(f"{r['build']:<28}{r['height_mm']:>8g}{r['load_kg']:>8g}{settling:>13}"
                   f"{r['peak_mm']:>11.2f}{r['f1_hz']:>9.3f}")
    click.echo(f"{len(rows)} cells -> {out}/cells.csv, {out}/table.csv" + ("" if no_maps else ", heat maps"))


COMMANDS = [chart]
