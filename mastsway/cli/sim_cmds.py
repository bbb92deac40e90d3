"""``mastsway simulate``, ``static`` and ``modes``: the core simulator on the command line."""
from __future__ import annotations

import json
import time
from pathlib import Path

import click

from mastsway.cli.case_options import case_from_options
from mastsway.cli.options import with_mast_options


def _setup(height, load, model_file, sets, params, scenario=None):
    """(system, parameters) of the options' case."""
    system, parameters, _ = setup_with_label(height, load, model_file, sets, params, scenario)
    return system, parameters


def setup_with_label(height, load, model_file, sets, params, scenario=None):
    """(system, parameters, "parameters table-6.1 of triplex-hilo-1.6t") of the options' case: the
    words every text output prints, so that a result always says which parameter set made it."""
    case = case_from_options(height, load, model_file, sets, params, scenario=scenario)
    return case.system(), case.resolved_parameters(), case_label(case, params)


def case_label(case, params) -> str:
    """"parameters table-7.2 of triplex-hilo-1.6t" (``--set`` values appended) for ``case``."""
    from mastsway.model.parameters import parameter_set_label

    model = case.model()
    return f"parameters {parameter_set_label(model, params)} of {model.name}"


PLOT_FORMATS = (".png", ".svg", ".pdf")


def check_writable(path: str | None, option: str) -> None:
    """Refuse up front an output that cannot be written (missing or read-only folder) and a
    plot whose suffix names no image format."""
    from mastsway.errors import MastswayInputError
    from mastsway.files.outputs import check_output_file

    check_output_file(path, option)
    if path and option == "--plot" and Path(path).suffix.lower() not in PLOT_FORMATS:
        raise MastswayInputError(f"--plot {path}: unknown image format {Path(path).suffix or '(none)'!r} "
                                 f"(use {', '.join(PLOT_FORMATS)})")


@click.command()
@with_mast_options
@click.option("--out", "out", type=click.Path(dir_okay=False), default=None,
              help="Sway CSV after the release: time,mast_frame,middle_guide,inner_guide (s, mm); "
                   "with --scenario only one that releases a pull (sway-test).")
@click.option("--plot", "plot", type=click.Path(dir_okay=False), default=None, help="PNG plot of the sway.")
@click.option("--full", "full", type=click.Path(dir_okay=False), default=None,
              help="CSV of every output of the whole script (angles, torques, tensions, bodies).")
@click.option("--scenario", "scenario", default=None, metavar="NAME|FILE",
              help="A library scenario (mastsway scenarios) or a scenario TOML: script steps and "
                   "base/lift motions; --set scenario.NAME=VALUE sets its parameters.")
@click.option("--trace", "trace_file", type=click.Path(dir_okay=False), default=None,
              help="With --scenario: CSV of time (s, script) and each marker's x relative to the reach carriage (mm).")
@click.option("--animate", "animate", type=click.Path(dir_okay=False), default=None,
              help="With --scenario: animated GIF of the side view (deflections exaggerated).")
@click.option("--band", "band", type=float, default=10.0, show_default=True,
              help="With --scenario: settling band half-width, mm.")
@click.option("--controller", "controller", type=click.Path(dir_okay=False), default=None,
              help="With --scenario: a sway controller (mastsway control design); prints open and closed loop.")
@click.option("--seed", "seed", type=int, default=0, show_default=True, help="With --controller: sensor noise seed.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def simulate(height, load, model_file, sets, params, out, plot, full, scenario, trace_file, animate, band,
             controller, seed, as_json):
    """Run the sway-test script and write the sway after release (60 Hz, 10 s),
    or run a scenario (--scenario) and print its sway metrics.

    The printed frequency and damping ratio describe the fit window
    ([criterion].window_s, 6 s after release), as `mastsway characterize` does.
    """
    from mastsway.cli.scenario_cmds import simulate_scenario, split_sets
    from mastsway.errors import MastswayInputError

    for path, opt in ((out, "--out"), (plot, "--plot"), (full, "--full"), (trace_file, "--trace"),
                      (animate, "--animate")):
        check_writable(path, opt)
    sets, scenario_sets = split_sets(sets)
    if not scenario and (trace_file or animate or scenario_sets):
        raise MastswayInputError("--trace, --animate and --set scenario.* need --scenario NAME|FILE")
    if not scenario and not out:
        raise MastswayInputError("--out FILE is required (or run a --scenario)")
    start = time.perf_counter()
    if controller and (not scenario or out or full or trace_file or animate):
        raise MastswayInputError("--controller needs --scenario NAME|FILE and takes --plot, --band, --seed, --json")
    case = case_from_options(height, load, model_file, (*sets, *scenario_sets), params, scenario=scenario)
    if controller:
        from mastsway.cli.control_cmds import simulate_controlled

        return simulate_controlled(case.system(), case.resolved_parameters(), scenario, scenario_sets, controller,
                                   seed, plot, band, as_json)
    label = case_label(case, params)
    if scenario:
        return simulate_scenario(case.system(), case.resolved_parameters(), scenario, scenario_sets, out, plot,
                                 full, trace_file, animate, band, as_json, label)
    summary = run_and_write(case, out, full, plot, f"Sway after release, h = {height / 1000:g} m, "
                                                   f"load = {load:g} kg")
    summary = {"height": height, "load": load, "parameter_set": label, "parameters": summary["parameters"],
               "out": out, "plot": plot,
               "wall_time_s": round(time.perf_counter() - start, 3), "window_s": summary["window_s"],
               "markers": summary["markers"]}
    if as_json:
        click.echo(json.dumps(summary, indent=2))
        return
    click.echo(f"sway test h = {height:g} mm, load = {load:g} kg, {label} -> {out}" + (f", {plot}" if plot else "")
               + f"  (f, zeta over the first {summary['window_s']:g} s after release)")
    print_characteristics(summary["markers"])


def run_and_write(case, out: str, full: str | None, plot: str | None, title: str) -> dict:
    """Run ``case``'s script and write its sway CSV ``out`` (s, mm), the ``full`` CSV of every output
    and the ``plot`` (all or none of them); the summary: parameters (file units), window_s (s),
    markers (:func:`characteristics_summary`)."""
    from mastsway.files.outputs import StagedOutputs

    result = case.simulation().run()
    trace = result.sway()
    with StagedOutputs() as staged:   # all outputs appear together, only once all succeeded
        trace.to_csv(staged.path(out, "--out"))
        if full:
            result.to_csv(staged.path(full, "--full"))
        if plot:
            from mastsway.plotting import plot_sway

            plot_sway(trace, staged.path(plot, "--plot"), title)
    window = result.system.model.data["criterion"]["window_s"]
    return {"parameters": result.parameters.as_dict(), "window_s": window,
            "markers": characteristics_summary(trace.window(window), result.full_pull_deflection())}


def print_characteristics(markers: dict) -> None:
    """The table of :func:`characteristics_summary`: f (Hz), zeta (-), deflection (mm) per marker."""
    click.echo(f"{'marker':<14}{'frequency [Hz]':>16}{'damping ratio':>15}{'deflection [mm]':>17}")
    for m, c in markers.items():
        if c.get("oscillates") is False:
            click.echo(f"{m:<14}{'overdamped / no oscillation':>31}{c['deflection']:>17.2f}")
            continue
        click.echo(f"{m:<14}{_fmt(c['frequency']):>16}{_fmt(c['damping_ratio']):>15}{c['deflection']:>17.2f}")


def _fmt(x) -> str:
    return "-" if x is None else f"{x:.4g}"


def characteristics_summary(trace, deflection: dict) -> dict:
    """Per marker: frequency (Hz), damping ratio (-), deflection before release (mm)."""
    from mastsway.measurements.characteristics import characterize_marker

    out = {}
    for m in trace.markers:
        c = characterize_marker(trace.time, trace.deflection[m], deflection.get(m), m)
        out[m] = {"frequency": c.frequency if c.oscillates else None,
                  "damping_ratio": c.damping_ratio if c.oscillates else None,
                  "deflection": c.deflection, "settling_time": c.settling_time, "oscillates": c.oscillates}
    return out


@click.command()
@with_mast_options
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def static(height, load, model_file, sets, params, as_json):
    """Equilibria before the pull and under the full pull (SIMULATE/STATIC)."""
    from mastsway.model.system import MM
    from mastsway.physics import kernel as K
    from mastsway.simulation.checkpoint import SwayCheckpoint

    system, parameters, label = setup_with_label(height, load, model_file, sets, params)
    test = SwayCheckpoint(system)
    pre, pulled = test.equilibria(parameters)
    sw = test.switches
    slides = K.motion_values(test.t_unlock, system.km, sw)
    n, r = system.ndof, system.n_rot
    x_pre = K.point_positions(pre[:n], slides, system.km)
    x_pull = K.point_positions(pulled[:n], slides, system.km)
    out = {"height": height, "load": load, "parameter_set": label, "parameters": parameters.as_dict(),
           "markers": {m: {"x_pre_pull": x_pre[r, 0] / MM, "z_pre_pull": x_pre[r, 1] / MM,
                           "deflection": (x_pull[r, 0] - x_pre[r, 0]) / MM}
                       for m, r in system.markers.items()},
           "joints": system.joint_names,
           "joint_angles": {"pre_pull": [float(v) for v in pre[:r]],
                            "full_pull": [float(v) for v in pulled[:r]]},
           "fork_slide": {"pre_pull": pre[r] / MM, "full_pull": pulled[r] / MM},
           "units": {"x_pre_pull": "mm", "z_pre_pull": "mm", "deflection": "mm", "joint_angles": "rad",
                     "fork_slide": "mm"}}
    if as_json:
        click.echo(json.dumps(out, indent=2))
        return
    click.echo(f"equilibria h = {height:g} mm, load = {load:g} kg, {label}")
    click.echo(f"{'marker':<14}{'x pre-pull [mm]':>17}{'deflection [mm]':>17}")
    for m, v in out["markers"].items():
        click.echo(f"{m:<14}{v['x_pre_pull']:>17.3f}{v['deflection']:>17.3f}")
    joints = system.model.data["joints"]
    click.echo(f"{'joint':<32}{'angle pre-pull [rad]':>22}{'full pull [rad]':>17}")
    for name, a, b in zip(out["joints"], out["joint_angles"]["pre_pull"], out["joint_angles"]["full_pull"]):
        joint = f"{name} ({joints.get(name, {}).get('parent', '?')}-{joints.get(name, {}).get('child', '?')})"
        click.echo(f"{joint:<32}{a:>22.4e}{b:>17.4e}")


@click.command()
@with_mast_options
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
def modes(height, load, model_file, sets, params, as_json):
    """Natural frequencies and mode shapes about the pre-pull equilibrium (clearance zero)."""
    from mastsway.simulation.modes import natural_modes

    system, parameters, label = setup_with_label(height, load, model_file, sets, params)
    result = natural_modes(system, parameters)
    if as_json:
        click.echo(json.dumps(result.as_json() | {"parameter_set": label}, indent=2))
        return
    click.echo(f"undamped modes of (K, M) about the pre-pull equilibrium, clearance zero, no damping; "
               f"h = {system.height:g} mm, load = {system.load:g} kg, {label}")
    click.echo(f"{'mode':<6}{'f [Hz]':>10}   marker x shape ({', '.join(result.marker_shapes)})")
    for i, f in enumerate(result.frequencies):
        shape = ", ".join(f"{v[i]:+.3f}" for v in result.marker_shapes.values())
        click.echo(f"{i + 1:<6}{f:>10.4f}   {shape}")
    click.echo("with the linearised BISTOP damping at the static lean (the `mastsway linearize` model):")
    click.echo(f"{'mode':<6}{'f_n [Hz]':>10}{'f_d [Hz]':>10}{'zeta':>10}")
    for i, (fn, fd, z) in enumerate(zip(result.damped_natural, result.damped, result.damping_ratios)):
        click.echo(f"{i + 1:<6}{fn:>10.4f}{fd:>10.4f}{z:>10.4g}")
    if result.overdamped:
        click.echo(f"(+{result.overdamped} overdamped)")
    click.echo("f_n = |lambda|/2pi, f_d = Im(lambda)/2pi; the nonlinear sway's frequency and damping depend "
               "on its amplitude (clearance, BISTOP ramp): `mastsway simulate` gives them")


COMMANDS = [simulate, static, modes]


@click.command()
@click.option("--json", "as_json", is_flag=True, help="Print JSON: a list of masts.")
@click.option("--show", "show", default=None, metavar="NAME",
              help="Print the model file of one mast: a catalogue build's generated model, or a kept file.")
def masts(as_json, show):
    """List the mast catalogue: every build of Table 1.1 (docs/catalogue.md), then the kept
    built-in masts. Each build's h_max is its catalogue height; capacity is its chart."""
    from mastsway.model.catalogue import build_names, entry
    from mastsway.model.library import builtin_mast_text, catalogue

    if show:
        from mastsway.errors import MastswayInputError

        try:
            text = builtin_mast_text(show)[0]
        except MastswayInputError:
            raise MastswayInputError(f"--show {show!r}: unknown mast (see `mastsway masts`)") from None
        click.echo(text, nl=False)
        return
    builds = [entry(n) for n in build_names()]
    kept = [{**{k: e[k] for k in ("name", "type", "class", "stages", "h_min", "h_max", "rated_load")},
             "h_f": _kept_h_f(e["name"]), "capacity": _kept_capacity(e["name"]), "kept": True,
             "heights": e["heights"],
             "description": e["description"]} for e in catalogue()]
    if as_json:
        click.echo(json.dumps(builds + kept, indent=2))
        return
    click.echo(f"{'build':<28}{'type':<14}{'class':<9}{'stages':>6}{'h_max':>7}{'h_f':>6}{'closed':>7}"
               f"{'rated':>7}{'at h_max':>9}")
    for e in builds:
        at_top = e["capacity"][-1][1]
        h_f = "-" if e["h_f"] is None else f"{e['h_f']:g}"
        click.echo(f"{e['name']:<28}{e['type']:<14}{e['class']:<9}{e['stages']:>6}{e['h_max']:>7g}{h_f:>6}"
                   f"{e['closed_height']:>7g}{e['rated_load']:>7g}{at_top:>9g}")
    click.echo(f"\n{len(builds)} builds (heights mm, loads kg; 'at h_max': the capacity chart's load there).")
    click.echo("Kept built-in masts (model files, Table 6.1 defaults; rated and the chart's load at h_max, kg):")
    for e in kept:
        heights = ", ".join(f"{h / 1000:g}" for h in e["heights"])
        at_top = f"{e['capacity'][-1][1]:g}" if e["capacity"] else "-"
        click.echo(f"  {e['name']:<22}{e['type'] or '-':<14}{e['class'] or '-':<9}{e['stages']:>3}"
                   f"{e['h_max']:>8g}{e['rated_load']:>7g}{at_top:>6}  heights [m] {heights}")


def _kept_capacity(name: str):
    """A kept mast's capacity chart ([[height_mm, load_kg], ...]) or None."""
    import tomllib

    from mastsway.model.library import builtin_mast_text

    return tomllib.loads(builtin_mast_text(name)[0]).get("capacity", {}).get("chart")


def _kept_h_f(name: str):
    import tomllib

    from mastsway.model.library import builtin_mast_text

    lift = tomllib.loads(builtin_mast_text(name)[0])["lift"]
    return float(lift["h_f"]) if lift.get("scheme", "hilo") == "hilo" else None


COMMANDS.append(masts)
