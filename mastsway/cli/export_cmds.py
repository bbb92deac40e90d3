"""``mastsway linearize``, ``fmu`` and ``shape``: the mast for truck and controls engineers."""
from __future__ import annotations

import json
import time

import click

from mastsway.cli.options import with_mast_options


def _floats(text: str | None, option: str) -> list[float]:
    from mastsway.errors import MastswayInputError

    try:
        values = [float(v) for v in (text or "").split(",") if v.strip()]
    except ValueError:
        raise MastswayInputError(f"{option} {text}: expected comma-separated numbers") from None
    if not values:
        raise MastswayInputError(f"{option}: expected comma-separated numbers")
    return values


def _print_modes(label: str, model) -> None:
    """f_n = |lambda|/2pi, f_d = Im(lambda)/2pi and zeta of A's modes; the undamped (K, M) ones beside."""
    modes = "  ".join(f"{f:.4g} / {fd:.4g} Hz (zeta {z:.3g})"
                      for f, fd, z in zip(model.frequencies, model.damped_frequencies, model.damping_ratios))
    overdamped = model.A.shape[0] // 2 - len(model.frequencies)
    click.echo(f"{label} f_n / f_d: {modes}" + (f"  (+{overdamped} overdamped)" if overdamped else ""))
    if len(model.undamped_frequencies):
        click.echo(f"{' ' * len(label)} undamped (K, M; `mastsway modes`): "
                   + "  ".join(f"{f:.4g}" for f in model.undamped_frequencies) + " Hz")


@click.command()
@click.option("--height", type=float, default=None, help="Fork height H, mm (one model).")
@click.option("--load", type=float, default=None, help="Load mass M, kg (one model).")
@click.option("--model", "model_file", type=click.Path(dir_okay=False), default=None,
              help="Mast model TOML (default: the built-in thesis mast).")
@click.option("--mast", "mast", default=None, metavar="NAME", help="A built-in mast by name (`mastsway masts`).")
@click.option("--set", "sets", multiple=True, metavar="NAME=VALUE", help="Override a model value.")
@click.option("--params", default=None, metavar="SET", help="Parameter set: 'table-7.2' or 'table-6.1'.")
@click.option("--map", "map_file", type=click.Path(dir_okay=False), default=None,
              help="Parameter map JSON (campaign maps/): a family of models on --heights x --loads.")
@click.option("--heights", default=None, help="Grid heights for --map, mm, comma-separated.")
@click.option("--loads", default=None, help="Grid loads for --map, kg, comma-separated.")
@click.option("--inputs", "inputs", default=None, help="Inputs: pull (N), base_x (mm/s^2); default both.")
@click.option("--outputs", "outputs", default=None,
              help="Output groups: markers (x deflection, mm), angles (theta, rad); default both.")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False),
              help="Matrix file: .npz, .mat or .json.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def linearize(height, load, model_file, mast, sets, params, map_file, heights, loads, inputs, outputs, out,
              as_json):
    """State-space model(s) about the pre-pull equilibrium (clearance zero).

    x' = A x + B u, y = C x + D u; states theta1..R (rad), free slides s_<joint> (mm) and their
    rates, deviations from the equilibrium; damping from the BISTOP terms at
    the equilibrium penetration.  With --map: one model per grid point, for
    interpolation (an LPV family), with each point's frequencies and damping.
    """
    from mastsway.errors import MastswayInputError
    from mastsway.export.files import check_suffix
    from mastsway.export.statespace import INPUTS, OUTPUT_GROUPS, parse_signals

    check_suffix(out)
    if mast is not None:
        if model_file:
            raise MastswayInputError("--model and --mast: give one of them")
        model_file = f"mast:{mast}"
    ins = parse_signals(inputs, INPUTS, "--inputs")
    outs = parse_signals(outputs, OUTPUT_GROUPS, "--outputs")
    if map_file is None:
        if height is None or load is None:
            raise MastswayInputError("linearize: give --height and --load (or --map with --heights and --loads)")
        from mastsway.cli.case_options import case_from_options
        from mastsway.export.statespace import linear_model

        case = case_from_options(height, load, model_file, sets, params)
        lm = linear_model(case.system(), case.resolved_parameters(), ins, outs)
        lm.save(out)
        summary = {"out": out, **lm.metadata()}
        if as_json:
            click.echo(json.dumps(summary, indent=2))
            return
        click.echo(f"linear model h = {height:g} mm, load = {load:g} kg: {len(lm.states)} states, "
                   f"inputs {', '.join(lm.inputs)}, {len(lm.outputs)} outputs -> {out}")
        _print_modes("modes", lm)
        click.echo("f_n = |lambda|/2pi, f_d = Im(lambda)/2pi of A, damping BISTOP's at the static lean; the "
                   "nonlinear sway's frequency and damping depend on its amplitude (`mastsway simulate`)")
        return
    if height is not None or load is not None:
        raise MastswayInputError("linearize --map: give the grid as --heights and --loads, not --height/--load")
    from mastsway.campaign.maps import load_map
    from mastsway.export.lpv import linear_family

    from mastsway.cli.case_options import case_from_options

    pmap = load_map(map_file)
    grid_heights, grid_loads = _floats(heights, "--heights"), _floats(loads, "--loads")
    case = case_from_options(grid_heights[0], grid_loads[0], model_file, sets, params)
    family = linear_family(case, pmap, grid_heights, grid_loads, ins, outs, map_file)
    family.save(out)
    reasons = [r for row in family.outside for r in row if r]
    if reasons:
        import warnings

        from mastsway.errors import MastswayWarning

        warnings.warn(f"extrapolating the map at {len(reasons)} of {family.extrapolated.size} grid points "
                      f"(flagged in {out}): {reasons[0]}", MastswayWarning, stacklevel=1)
    summary = {"out": out, "map": map_file, "heights": family.heights.tolist(), "loads": family.loads.tolist(),
               "points": [{"height": float(h), "load": float(m), "frequencies_hz": m_.frequencies.tolist(),
                           "damping_ratios": m_.damping_ratios.tolist(), "extrapolated": family.outside[i][k]}
                          for i, (h, row) in enumerate(zip(family.heights, family.models))
                          for k, (m, m_) in enumerate(zip(family.loads, row))]}
    if as_json:
        click.echo(json.dumps(summary, indent=2))
        return
    click.echo(f"{family.extrapolated.size} linear models ({len(family.heights)} heights x "
               f"{len(family.loads)} loads) from {map_file} -> {out}")
    for p in summary["points"]:
        _print_modes(f"  h = {p['height']:g} mm, m = {p['load']:g} kg" + (" (extrapolated)" if p["extrapolated"]
                                                                          else ""), family.models[
            list(family.heights).index(p["height"])][list(family.loads).index(p["load"])])


@click.command("fmu")
@with_mast_options
@click.option("--rtol", type=float, default=None,
              help="Integrator relative tolerance inside the FMU (default: the model's [solver].rtol).")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False), help="FMU file (.fmu).")
def fmu(height, load, model_file, sets, params, rtol, out):
    """FMI 2.0 co-simulation FMU of the nonlinear mast (pythonfmu).

    Inputs pull (N) and base_x_accel (mm/s^2), held over each communication
    step; parameters kappa1.., c1.. (N mm/rad, N mm s/rad), load (kg), rtol;
    outputs marker deflections (mm, relative to the reach carriage), joint
    angles (rad), base_x (mm).  Time 0 is the pre-pull equilibrium at the
    height.  The target needs Python with mastsway and pythonfmu installed.
    """
    from mastsway.export.fmu import build_fmu

    path = build_fmu(out, height, load, model_file, sets, params, rtol)
    click.echo(f"FMU (FMI 2.0 co-simulation) h = {height:g} mm, load = {load:g} kg -> {path}")


@click.command("shape")
@with_mast_options
@click.option("--axis", type=click.Choice(["reach", "lift"]), default="reach", show_default=True,
              help="reach: the reach carriage's x; lift: the fork height.")
@click.option("--distance", type=float, required=True, help="Move, mm.")
@click.option("--v-max", "v_max", type=float, required=True, help="Speed limit, mm/s.")
@click.option("--a-max", "a_max", type=float, required=True, help="Acceleration limit, mm/s^2.")
@click.option("--shapers", default="zv,zvd", show_default=True, help="Shapers: zv, zvd.")
@click.option("--frequency", type=float, default=None, help="Sway frequency, Hz (e.g. from a fit; default: the "
              "linear model's first mode).")
@click.option("--damping", type=float, default=None, help="Sway damping ratio with --frequency.")
@click.option("--vary", type=click.Choice(["load", "height"]), default=None,
              help="Robustness: re-run the design-point shapers at other loads or heights.")
@click.option("--values", default=None, help="The loads (kg) or heights (mm) for --vary, comma-separated.")
@click.option("--map", "map_file", type=click.Path(dir_okay=False), default=None,
              help="Parameter map for the --vary points (default: the design point's parameters).")
@click.option("--window", type=float, default=None, help="Residual window after the command, s (default 3 periods).")
@click.option("--out", "out", required=True, type=click.Path(file_okay=False), help="Output folder.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def shape(height, load, model_file, sets, params, axis, distance, v_max, a_max, shapers, frequency, damping,
          vary, values, map_file, window, out, as_json):
    """ZV / ZVD shaped reach or lift commands through the nonlinear mast: residual sway, time cost, robustness.

    Writes OUT/shaping.json, OUT/shaping.png (unshaped and shaped side by side)
    and, with --vary, OUT/robustness.png.
    """
    from pathlib import Path

    from mastsway.errors import MastswayInputError
    from mastsway.export.commands import Command, study
    from mastsway.export.plots import plot_robustness, plot_shaping
    from mastsway.export.statespace import parse_signals
    from mastsway.files.jsonsafe import json_safe
    from mastsway.cli.case_options import case_from_options
    from mastsway.model.parameters import Parameters
    from mastsway.model.system import build_system
    from mastsway.files.outputs import StagedOutputs, check_output_file

    names = parse_signals(shapers, ("zv", "zvd"), "--shapers")
    if (frequency is None) != (damping is None):
        raise MastswayInputError("shape: give --frequency and --damping together (or neither)")
    if (vary is None) != (values is None):
        raise MastswayInputError("shape: give --vary and --values together (or neither)")
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise MastswayInputError(f"--out {out}: is a file, expected a folder")
    if not folder.absolute().parent.is_dir():
        raise MastswayInputError(f"--out {out}: folder {folder.parent} does not exist")
    check_output_file(folder / "shaping.json" if folder.is_dir() else folder, "--out")
    case = case_from_options(height, load, model_file, sets, params)
    system, parameters, model = case.system(), case.resolved_parameters(), case.model()
    command = Command(axis, distance, v_max, a_max)
    command.profile()
    pmap = None
    if map_file:
        from mastsway.campaign.maps import load_map

        pmap = load_map(map_file)
    off = []
    for v in (_floats(values, "--values") if vary else []):
        h, m = (height, v) if vary == "load" else (v, load)
        par = Parameters.from_dict(pmap.predict(h, m), parameters) if pmap else parameters
        off.append((vary, v, build_system(model, h, m), par))
    mode = (frequency, damping) if frequency is not None else None
    began = time.perf_counter()

    def progress(text: str) -> None:
        click.echo(f"shape: simulating {text} ({time.perf_counter() - began:.0f} s)", err=True)

    result = study(system, parameters, command, names, mode, window, off_design=off, progress=progress)
    summary = json_safe(result.as_json())
    with StagedOutputs("--out") as staged:      # all files or none, never through a link
        staged.folder(folder)
        staged.text(folder / "shaping.json", json.dumps(summary, indent=2) + "\n")
        plot_shaping(result, staged.path(folder / "shaping.png"))
        if off:
            plot_robustness(result, staged.path(folder / "robustness.png"))
    if as_json:
        click.echo(json.dumps(summary, indent=2))
        return
    click.echo(f"{axis} {distance:g} mm at h = {height:g} mm, m = {load:g} kg: shapers on "
               f"{result.frequency:.4g} Hz, zeta {result.damping_ratio:.3g} ({result.mode_source}) -> {folder}")
    click.echo(f"{'command':<10}{'duration [s]':>14}{'time cost [s]':>15}{'residual [mm]':>15}{'of unshaped':>13}"
               f"   ({result.marker})")
    for r in summary["runs"]:
        click.echo(f"{r['name']:<10}{r['duration_s']:>14.3f}{r['time_cost_s']:>15.3f}"
                   f"{r['residual_mm'][result.marker]:>15.3f}{100 * r['residual_ratio']:>12.1f}%")
    for row in result.robustness:
        click.echo(f"  {row['vary']} {row['value']:g}: f = {row['frequency_hz']:.4g} Hz, residual "
                   + ", ".join(f"{n.upper()} {100 * row[f'ratio_{n.upper()}']:.1f}%" for n in names)
                   + " of unshaped")


COMMANDS = [linearize, fmu, shape]
