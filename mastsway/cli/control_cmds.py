"""``mastsway control design|check`` and the ``--controller`` branch of ``mastsway simulate``."""
from __future__ import annotations

import json

import click
import numpy as np

from mastsway.cli.options import mast_options


def _mast_grid_options(func):
    """--height/--load (one point) or --map with --heights/--loads, and --model --mast --set --params."""
    for option in reversed(mast_options[2:]):       # --model --mast --set --params
        func = option(func)
    func = click.option("--load", type=float, default=None, help="Load mass M, kg (one design point).")(func)
    func = click.option("--height", type=float, default=None, help="Fork height H, mm (one design point).")(func)
    return func


def _floats(text, option):
    from mastsway.cli.export_cmds import _floats as floats

    return floats(text, option)


def _model(model_file, mast, sets):
    from mastsway.errors import MastswayInputError
    from mastsway.model.loader import load_model

    if mast is not None:
        if model_file:
            raise MastswayInputError("--model and --mast: give one of them")
        model_file = f"mast:{mast}"
    return load_model(model_file, list(sets))


def _points(model, height, load, params, map_file, heights, loads):
    """[(height, load, Parameters)] of one point or of the --map grid."""
    from mastsway.errors import MastswayInputError
    from mastsway.model.parameters import Parameters, resolve_parameters

    if heights is None and loads is None and map_file is None:
        if height is None or load is None:
            raise MastswayInputError("control design: give --height and --load (or --heights and --loads, "
                                     "with --map or --params)")
        return [(height, load, resolve_parameters(model, params, height, load))]
    if height is not None or load is not None or heights is None or loads is None:
        raise MastswayInputError("control design: a schedule takes --heights and --loads (not --height/--load)")
    grid = [(h, m) for h in sorted(set(_floats(heights, "--heights"))) for m in sorted(set(_floats(loads, "--loads")))]
    if map_file is None:                  # the parameter set at every point
        return [(h, m, resolve_parameters(model, params, h, m)) for h, m in grid]
    from mastsway.campaign.maps import load_map

    pmap = load_map(map_file)
    return [(h, m, Parameters.from_dict(pmap.predict(h, m), resolve_parameters(model, params, h, m)))
            for h, m in grid]


@click.group("control")
def control():
    """Active sway damping: design a discrete controller, check its robustness."""


@control.command("design")
@_mast_grid_options
@click.option("--sensor", default="accel:mast_frame", show_default=True, metavar="KIND:WHERE",
              help="accel:MARKER (global x acceleration, mm/s^2), deflection:MARKER (x relative to the reach "
                   "carriage, mm) or angle:JOINT (rad).")
@click.option("--noise", type=float, default=None,
              help="Sensor noise density, unit/sqrt(Hz) (default: accel 1, deflection 0.05, angle 1e-5).")
@click.option("--rate", type=float, default=100.0, show_default=True, help="Sample rate, Hz.")
@click.option("--delay", type=float, default=0.01, show_default=True, help="Sensor delay, s (whole samples).")
@click.option("--accel-limit", type=float, default=1000.0, show_default=True, help="Correction acceleration limit, mm/s^2.")
@click.option("--jerk-limit", type=float, default=20000.0, show_default=True, help="Correction jerk limit, mm/s^3.")
@click.option("--travel-limit", type=float, default=50.0, show_default=True,
              help="Correction travel around the commanded position, mm.")
@click.option("--deflection-ref", type=float, default=30.0, show_default=True,
              help="LQR: the marker deflection (mm) that costs as much as the reference correction.")
@click.option("--rho", type=float, default=1.0, show_default=True, help="LQR: weight of the correction's acceleration.")
@click.option("--modes", type=int, default=1, show_default=True,
              help="Oscillating modes the design model keeps (0: every mode).")
@click.option("--filter-hz", type=float, default=None,
              help="Corner of the Butterworth low-pass on the measurement, Hz (0: none) "
                   "[default: 1; deflection sensors 0].")
@click.option("--disturbance", type=float, default=None,
              help="Observer: the unknown load-point force's standard deviation per sample, N (lower: a slower, "
                   "more robust observer) [default: 50; deflection sensors 20].")
@click.option("--washout-hz", type=float, default=None,
              help="Corner of the first-order high-pass (washout) on the measurement, Hz (0: none) "
                   "[default: 0; deflection sensors 0.2].")
@click.option("--map", "map_file", type=click.Path(dir_okay=False), default=None,
              help="Parameter map JSON (campaign maps/): one design per --heights x --loads point.")
@click.option("--heights", default=None, help="Schedule heights, mm, comma-separated (parameters from --map or --params).")
@click.option("--loads", default=None, help="Schedule loads, kg, comma-separated.")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False), help="Controller file (.toml).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def design_cmd(height, load, model_file, mast, sets, params, sensor, noise, rate, delay, accel_limit, jerk_limit,
               travel_limit, deflection_ref, rho, modes, filter_hz, washout_hz, disturbance, map_file, heights, loads,
               out, as_json):
    """Design a discrete LQG sway controller (Kalman predictor + LQR, ZOH-sampled, sensor delay
    as states) on the linear mast; the reach carriage's acceleration is the actuator."""
    import numpy as np

    from mastsway.control.design import default_weights
    from mastsway.control.plant import Limits
    from mastsway.control.schedule import design_schedule
    from mastsway.errors import MastswayInputError
    from mastsway.files.outputs import check_output_file

    check_output_file(out, "--out")
    limits = Limits(accel_limit, jerk_limit, travel_limit)
    try:
        weights = default_weights(sensor.partition(":")[0].strip(), deflection_ref=deflection_ref, rho=rho,
                                  modes=modes, filter_hz=filter_hz, washout_hz=washout_hz, disturbance=disturbance)
    except MastswayInputError as exc:
        raise MastswayInputError(str(exc).replace("design.deflection_ref", "--deflection-ref")
                                 .replace("design.rho", "--rho").replace("design.modes", "--modes")
                                 .replace("design.filter_hz", "--filter-hz")
                                 .replace("design.washout_hz", "--washout-hz")
                                 .replace("design.disturbance", "--disturbance")) from None
    model = _model(model_file, mast, sets)
    points = _points(model, height, load, params, map_file, heights, loads)
    cfile = design_schedule(model, points, sensor, noise, rate, delay, limits, weights)
    cfile.save(out)
    summary = {"out": out, "mast": cfile.mast_name, "sensor": cfile.sensor.name, "sample_rate_hz": rate,
               "delay_samples": cfile.delay_samples, "limits": vars(limits),
               "points": [{"height": p.height, "load": p.load, "first_mode_hz": p.first_mode,
                           "states": int(p.A.shape[0])} for p in cfile.points]}
    if as_json:
        click.echo(json.dumps(summary, indent=2))
        return
    click.echo(f"sway controller for {cfile.mast_name}: {len(cfile.points)} point(s), sensor {cfile.sensor.name}, "
               f"{rate:g} Hz, delay {cfile.delay_samples} sample(s), limits {accel_limit:g} mm/s^2, "
               f"{jerk_limit:g} mm/s^3, +-{travel_limit:g} mm -> {out}")
    for p in cfile.points:
        click.echo(f"  h = {p.height:g} mm, load = {p.load:g} kg: first mode {p.first_mode:.3f} Hz, "
                   f"{p.A.shape[0]} controller states, |eig(A)| max {np.abs(np.linalg.eigvals(p.A)).max():.4f}")


@control.command("check")
@click.argument("controller_file", type=click.Path(dir_okay=False))
@click.option("--model", "model_file", type=click.Path(dir_okay=False), default=None,
              help="Mast model TOML (default: the built-in thesis mast).")
@click.option("--mast", "mast", default=None, metavar="NAME", help="A built-in mast by name (`mastsway masts`).")
@click.option("--set", "sets", multiple=True, metavar="NAME=VALUE", help="Override a model value.")
@click.option("--params", default=None, metavar="SET",
              help="Nominal parameters at every configuration (default: those each point was designed with).")
@click.option("--map", "map_file", type=click.Path(dir_okay=False), default=None,
              help="Parameter map JSON: the nominal parameters at every configuration.")
@click.option("--loads", default=None, help="Loads to check besides the schedule's, kg, comma-separated.")
@click.option("--vary", type=float, default=0.3, show_default=True,
              help="Relative change of every kappa and c (alone and together), e.g. 0.3 = +-30 %.")
@click.option("--scenario", "scenario", default="reach-out", show_default=True, metavar="NAME|FILE",
              help="The command whose settling is compared (a reach-carriage motion).")
@click.option("--band", type=float, default=10.0, show_default=True, help="Settling band half-width, mm.")
@click.option("--fit", "fit_file", type=click.Path(dir_okay=False), default=None,
              help="A fit's result.json: its 95 % intervals (as factors of the fitted values) replace "
                   "+-vary for the parameters it determined.")
@click.option("--nonlinear", type=int, default=0, show_default=True, metavar="N",
              help="Run the N worst linear cases again in the nonlinear mast, with the limits and noise.")
@click.option("--json", "as_json", is_flag=True, help="Print every case and the worst as JSON.")
def check_cmd(controller_file, model_file, mast, sets, params, map_file, loads, vary, scenario, band, fit_file,
              nonlinear, as_json):
    """Robustness: the controller's sampled linear loop over the schedule's heights and loads
    (and --loads) and over parameter sets at +-vary; reports the worst case and any instability."""
    from mastsway.control.controller_file import read_controller
    from mastsway.control.robustness import check, check_nonlinear, fit_intervals, worst, worst_cases
    from mastsway.errors import MastswayInputError
    from mastsway.model.parameters import Parameters, resolve_parameters
    from mastsway.scenarios import load_scenario

    if not (0 < vary < 1):
        raise MastswayInputError(f"--vary {vary:g}: must lie in (0, 1)")
    if not band > 0:
        raise MastswayInputError(f"--band {band:g}: must be > 0 mm")
    if nonlinear < 0:
        raise MastswayInputError(f"--nonlinear {nonlinear}: must be a whole number >= 0")
    ctrl = read_controller(controller_file)
    model = _model(model_file, mast, sets)
    ctrl.check_mast(model)
    pmap = None
    if map_file:
        from mastsway.campaign.maps import load_map

        pmap = load_map(map_file)

    def nominal_at(h, m):
        if pmap is not None:
            return Parameters.from_dict(pmap.predict(h, m), resolve_parameters(model, params, h, m))
        if params is not None:
            return resolve_parameters(model, params, h, m)
        return Parameters.from_dict(ctrl.at(h, m).parameters, resolve_parameters(model, None, h, m))

    extra = _floats(loads, "--loads") if loads else []
    first = ctrl.points[0]
    names = [k for k in nominal_at(first.height, first.load).as_dict() if k.startswith(("kappa", "c"))]
    intervals = fit_intervals(fit_file, names) if fit_file else None
    sc = load_scenario(scenario)
    cases = check(model, ctrl, sc, nominal_at, extra, vary, band, intervals=intervals)
    w = worst(cases)
    unstable = [c for c in cases if not c.stable]
    nl = check_nonlinear(model, ctrl, sc, [c for c in worst_cases(cases, nonlinear) if c.stable], nominal_at,
                         vary, band, intervals) if nonlinear else []
    if as_json:
        click.echo(json.dumps({"controller": controller_file, "vary": vary, "scenario": scenario,
                               "intervals": intervals, "cases": [c.as_dict() for c in cases],
                               "worst": w.as_dict(), "unstable": [c.as_dict() for c in unstable],
                               "nonlinear": [c.as_dict() for c in nl]}, indent=2))
        return

    def fmt(x):
        return "never" if x is None else f"{x:.2f}"

    configs = sorted({(c.height, c.load) for c in cases})
    click.echo(f"{len(cases)} cases: {len(configs)} configuration(s) x {len(cases) // len(configs)} parameter sets "
               f"(+-{vary:.0%}), scenario {scenario}, band +-{band:g} mm; the sampled linear loop, no limits")
    if unstable:
        click.echo(f"UNSTABLE in {len(unstable)} case(s):")
        for c in unstable:
            click.echo(f"  h = {c.height:g} mm, load = {c.load:g} kg, {c.label}: spectral radius {c.spectral_radius:.5f}")
    ratios = [c.ratio for c in cases if c.ratio is not None]
    click.echo(f"worst: h = {w.height:g} mm, load = {w.load:g} kg, {w.label}: settling open {fmt(w.settling_open)} s, "
               f"closed {fmt(w.settling_closed)} s" + (f", {w.ratio:.1f}x sooner" if w.ratio else "")
               + f"; spectral radius {w.spectral_radius:.5f}")
    if ratios:
        click.echo(f"settling ratio open / closed over the stable cases: min {min(ratios):.1f}, "
                   f"median {float(np.median(ratios)):.1f}")
    if intervals:
        click.echo("95 % intervals from " + fit_file + ": " + ", ".join(
            f"{k} x{lo:.3g}..x{hi:.3g}" for k, (lo, hi) in intervals.items()) + f"; the others +-{vary:.0%}")
    for c in nl:
        a = c.actuator
        click.echo(f"nonlinear: h = {c.case.height:g} mm, load = {c.case.load:g} kg, {c.case.label}: settling open "
                   f"{fmt(c.settling_open)} s, closed {fmt(c.settling_closed)} s"
                   + (f", {c.ratio:.1f}x sooner" if c.ratio else "")
                   + f"; correction {a['peak_acceleration']:.0f} mm/s^2, {a['travel']:.1f} mm, final error "
                     f"{a['final_position_error']:.2f} mm")


def simulate_controlled(system, parameters, scenario_arg, scenario_sets, controller_file, seed, plot, band,
                        as_json) -> None:
    """``mastsway simulate --scenario NAME --controller ctrl.toml``: open and closed loop side by side."""
    from mastsway.case import check_script
    from mastsway.control.closed_loop import compare
    from mastsway.control.controller_file import read_controller
    from mastsway.errors import MastswayInputError
    from mastsway.scenarios import load_scenario

    if not band > 0:
        raise MastswayInputError(f"--band {band:g}: must be > 0 mm")
    ctrl = read_controller(controller_file)
    ctrl.check_mast(system.model)
    scenario = load_scenario(scenario_arg).with_settings(scenario_sets)
    check_script(system.model, scenario.script(system.model))
    runs = compare(scenario, system, parameters, ctrl, seed=seed, band=band)
    if plot:
        from mastsway.control.plots import plot_loops
        from mastsway.files.outputs import StagedOutputs

        with StagedOutputs() as staged:
            plot_loops(runs["open_loop"], runs["closed_loop"], staged.path(plot, "--plot"), band,
                       f"{scenario.name}, h = {system.height:g} mm, load = {system.load:g} kg")
    out = {"scenario": scenario.name, "height": system.height, "load": system.load, "controller": controller_file,
           "seed": seed, "band": band, "motion_end": runs["closed_loop"].result.window[1]}
    out.update({k: r.summary() for k, r in runs.items()})
    if as_json:
        from mastsway.files.jsonsafe import json_safe

        click.echo(json.dumps(json_safe(out), indent=2))
        return
    click.echo(f"scenario {scenario.name}, h = {system.height:g} mm, load = {system.load:g} kg, controller "
               f"{controller_file}: settling into +-{band:g} mm after the motion ends ({out['motion_end']:g} s)")
    click.echo(f"{'channel':<14}{'peak open':>11}{'closed':>9}{'residual open':>15}{'closed':>9}"
               f"{'settling open [s]':>19}{'closed':>9}")

    def fmt(x):
        return "never" if x is None else f"{x:.2f}"

    for m, o in out["open_loop"]["markers"].items():
        c = out["closed_loop"]["markers"][m]
        click.echo(f"{m:<14}{o['peak']:>11.2f}{c['peak']:>9.2f}{fmt(o['residual']):>15}{fmt(c['residual']):>9}"
                   f"{fmt(o['settling_time']):>19}{fmt(c['settling_time']):>9}")
    a = out["closed_loop"]["actuator"]
    click.echo(f"correction: peak {a['peak_acceleration']:.0f} mm/s^2, jerk {a['peak_jerk']:.0f} mm/s^3, travel "
               f"{a['travel']:.1f} mm, final position error {a['final_position_error']:.2f} mm"
               + (f" -> {plot}" if plot else ""))


COMMANDS = [control]
