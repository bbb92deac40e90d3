"""``mastsway scenarios`` and the scenario branch of ``mastsway simulate``: sway in operation."""
from __future__ import annotations

import json
import textwrap
import time
from pathlib import Path

import click

from mastsway.errors import MastswayInputError


@click.command("scenarios")
@click.option("--json", "as_json", is_flag=True, help="Print the library as JSON.")
@click.option("--show", "show", default=None, metavar="NAME",
              help="Print a library scenario's TOML (to copy: mastsway scenarios --show brake > my.toml).")
def scenarios(as_json, show):
    """List the scenario library: `mastsway simulate --scenario NAME|FILE` runs one."""
    from mastsway.scenarios.spec import library, load_scenario

    lib = library()
    if show:
        if show not in lib:
            raise MastswayInputError(f"--show {show}: no such library scenario (known: {', '.join(lib)})")
        click.echo(lib[show].read_text(), nl=False)
        return
    items = [load_scenario(name).summary() | {"file": str(path)} for name, path in lib.items()]
    if as_json:
        click.echo(json.dumps(items, indent=2))
        return
    for it in items:
        click.echo(f"{it['name']:<12} {textwrap.shorten(it['description'], 100, placeholder=' ...')}")
        if it["parameters"]:
            click.echo(" " * 13 + "parameters: " + ", ".join(f"{k}={v}" for k, v in it["parameters"].items()))
        for pname, preset in it["presets"].items():
            click.echo(" " * 13 + f"preset {pname}: {'|'.join(preset['options'])} (default {preset['default']})")


def split_sets(sets) -> tuple[list[str], list[str]]:
    """(model --set items, scenario.NAME=VALUE items)."""
    from mastsway.scenarios.spec import SET_PREFIX

    scen = [s for s in sets if s.strip().startswith(SET_PREFIX)]
    return [s for s in sets if s not in scen], scen


def simulate_scenario(system, parameters, scenario_arg: str, scenario_sets, out, plot, full, trace,
                      animate, band, as_json, label: str = "") -> None:
    """Run a library scenario or scenario file on ``system`` and report its sway metrics;
    ``label`` names the parameter set in the output."""
    from mastsway.scenarios import load_scenario, run_scenario
    from mastsway.scenarios.results import peak_summary

    from mastsway.case import check_script
    from mastsway.files.outputs import StagedOutputs
    from mastsway.simulation.script import pull_release

    if animate and Path(animate).suffix.lower() != ".gif":
        raise MastswayInputError(f"--animate {animate}: expected a .gif file")
    if not band > 0:
        raise MastswayInputError(f"--band {band:g}: must be > 0 mm")
    start = time.perf_counter()
    scenario = load_scenario(scenario_arg).with_settings(scenario_sets)
    steps = scenario.script(system.model)
    check_script(system.model, steps)
    if out and pull_release(steps, float(system.km.pull_prof[0])) is None:
        raise MastswayInputError(f"--out {out}: scenario {scenario.name!r} releases no pull, so it has no "
                                 f"sway after a release; use --trace FILE for the sway in operation")
    res = run_scenario(scenario, system, parameters, band=band)
    sim = res.simulation
    factor = None
    with StagedOutputs() as staged:   # all outputs appear together, only once all succeeded
        if out:
            sim.sway().to_csv(staged.path(out, "--out"))
        if full:
            sim.to_csv(staged.path(full, "--full"))
        if trace:
            res.write_trace(staged.path(trace, "--trace"))
        if plot:
            from mastsway.scenarios.plots import plot_scenario

            plot_scenario(res, staged.path(plot, "--plot"))
        if animate:
            from mastsway.scenarios.plots import animate_scenario

            factor = animate_scenario(res, staged.path(animate, "--animate"))
    summary = res.summary() | {"parameter_set": label, "parameters": parameters.as_dict(), "trace": trace, "plot": plot,
                               "animation": animate, "exaggeration": factor,
                               "wall_time_s": round(time.perf_counter() - start, 3)}
    if as_json:
        click.echo(json.dumps(summary, indent=2))
        return
    written = ", ".join(p for p in (out, trace, plot, animate, full) if p)
    click.echo(f"scenario {scenario.name}, h = {system.height:g} mm, load = {system.load:g} kg"
               + (f", {label}" if label else "") + ": motion "
               f"{res.window[0]:g}-{res.window[1]:g} s" + (f" -> {written}" if written else ""))
    click.echo(peak_summary(res.metrics))
    click.echo(f"(x deflection relative to the reach carriage from {res.window[0]:g} s; residual and "
               f"settling (band ±{band:g} mm) after {res.window[1]:g} s; peak floor: relative to the "
               f"floor, the chassis' pitch kept)")


COMMANDS = [scenarios]
