"""``mastsway campaign run``, ``predict`` and ``report``: campaigns, parameter maps, reports."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from mastsway.cli.options import dashboard_option


def _fit_function():
    """The identification package's per-configuration campaign fit (module-level, for Dask workers)."""
    from mastsway.errors import MastswayInputError

    try:
        from mastsway.campaign.fitting import fit_configuration  # type: ignore[import-not-found]
    except ImportError:
        raise MastswayInputError("campaign run: mastsway.campaign.fitting.fit_configuration is not "
                                 "available yet in this build") from None
    return fit_configuration


@click.group()
def campaign() -> None:
    """Fit a whole test matrix (Table 5.1) and map the parameters over height and load."""


@campaign.command("run")
@click.argument("file", type=click.Path(dir_okay=False))
@click.option("--out", "out", type=click.Path(file_okay=False), default=None,
              help="Output folder (default: the campaign file's folder / <stem>-results).")
@click.option("--scheduler", default=None,
              help="tls://HOST:PORT of a Dask scheduler, with Dask's TLS configuration (tcp:// works "
                   "unauthenticated; default: a local cluster, TLS on 127.0.0.1).")
@dashboard_option
@click.option("--no-progress", is_flag=True, help="No progress bars (done, elapsed, time left); they are "
                                                        "drawn only when stderr is a terminal.")
def run(file, out, scheduler, no_progress):
    """Fit every configuration (resumably) and write table.csv, table.md and maps/."""
    from mastsway.campaign.runner import run_campaign
    from mastsway.campaign.spec import load_campaign

    from mastsway.campaign.fitting import campaign_criterion
    from mastsway.cli.case_options import case_from_options

    spec = load_campaign(file)
    duration = campaign_criterion(spec).sim_duration
    for conf in spec.configurations:     # every configuration checked (and warned about) before any fit
        case_from_options(conf.height, conf.load, None if spec.model is None else str(spec.model), spec.sets,
                          spec.base_parameters, sway_seconds=duration)
    out = Path(out) if out else spec.folder / f"{Path(file).stem}-results"
    rows = run_campaign(spec, out, _fit_function(), scheduler, on_row=_print_row, note=_note,
                        progress=not no_progress and sys.stderr.isatty())
    click.echo(f"{len(rows)} configurations -> {out / 'table.md'}, {out / 'table.csv'}, {out / 'maps'}")


def _note(line: str) -> None:
    """A stage line on stderr, above any progress bar (tqdm.write keeps the bar whole)."""
    import sys

    from tqdm import tqdm

    tqdm.write(f"campaign: {line}", file=sys.stderr)


def _print_row(row) -> None:
    """One finished fit: J, and the parameters that are not estimates (on a bound, undetermined)."""
    flagged = [f"{n} {' and '.join(row.flags(n))}" for n in row.parameters if row.flags(n)]
    click.echo(f"fitted {row.key}: J = {row.criterion:.4g} mm^2" + (f"; {', '.join(flagged)}" if flagged else ""))


@click.command()
@click.option("--height", type=float, required=True, help="Fork height [mm].")
@click.option("--load", type=float, required=True, help="Load [kg].")
@click.option("--map", "map_file", type=click.Path(dir_okay=False), required=True, help="Parameter map (JSON).")
@click.option("--model", "model_file", type=click.Path(dir_okay=False), default=None, help="Model TOML file.")
@click.option("--set", "sets", multiple=True, help="Override a model-file value, KEY=VALUE.")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False), help="Sway CSV (s, mm).")
@click.option("--plot", "plot", type=click.Path(dir_okay=False), default=None, help="PNG plot of the sway.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def predict(height, load, map_file, model_file, sets, out, plot, as_json):
    """Simulate an unmeasured configuration with parameters from a map (outputs as `simulate`)."""
    import warnings

    from mastsway.campaign.maps import load_map
    from mastsway.cli.case_options import case_from_options
    from mastsway.cli.sim_cmds import check_writable, print_characteristics, run_and_write
    from mastsway.errors import MastswayWarning

    for path, opt in ((out, "--out"), (plot, "--plot")):
        check_writable(path, opt)
    pmap = load_map(map_file)
    warning = pmap.outside(height, load)
    case = case_from_options(height, load, model_file, sets)
    case = case.with_parameters(case.parameters.with_values(pmap.predict(height, load)))
    written = run_and_write(case, out, None, plot, f"Predicted sway, h = {height / 1000:g} m, "
                                                   f"load = {load:g} kg ({pmap.label} map)")
    window = written["window_s"]
    summary = {"height": height, "load": load, "map": map_file, "form": pmap.label, "extrapolated": warning,
               "parameters": written["parameters"], "out": out, "plot": plot, "window_s": window,
               "markers": written["markers"]}
    if warning:
        warnings.warn(f"extrapolating: {warning}", MastswayWarning, stacklevel=1)
    if as_json:
        click.echo(json.dumps(summary, indent=2))
        return
    click.echo(f"predicted h = {height:g} mm, load = {load:g} kg with the {pmap.label} map -> {out}"
               + (f", {plot}" if plot else "") + f"  (f, zeta over the first {window:g} s after release)")
    click.echo("parameters: " + ", ".join(f"{name} = {value:.4g}" for name, value in summary["parameters"].items()))
    print_characteristics(summary["markers"])


@click.command()
@click.argument("campaign_dir", type=click.Path(file_okay=False))
@click.option("--out", "out", type=click.Path(dir_okay=False), default=None, help="HTML file (default DIR/report.html).")
def report(campaign_dir, out):
    """Write one self-contained HTML report of a campaign's results folder."""
    from mastsway.campaign.report import report_data, write_report

    path = write_report(report_data(Path(campaign_dir)), out or Path(campaign_dir) / "report.html")
    click.echo(f"report -> {path}")


COMMANDS = [campaign, predict, report]
