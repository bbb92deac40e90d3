"""``mastsway fit``, ``sweep`` and ``sensitivity``: parameter identification.

Every command stores each simulation in ``OUT/evaluations.sqlite`` (or
``--store``) the moment it is computed; the same command run again after a
crash or a kill continues where it stopped and computes nothing twice.
All input is checked before the first simulation.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import click

from mastsway.cli.case_options import case_from_options
from mastsway.cli.options import dashboard_option, with_mast_options
from mastsway.errors import MastswayInputError
from mastsway.files.jsonsafe import json_safe
from mastsway.files.outputs import StagedOutputs

_common = [
    click.option("--workers", type=int, default=2, show_default=True,
                 help="Worker processes (1: in this process)."),
    click.option("--scheduler", default=None, metavar="ADDRESS",
                 help="Run the simulations on Dask distributed: 'local' (a local cluster, TLS on "
                      "127.0.0.1) or tls://HOST:PORT (an existing cluster, Dask's TLS configuration; "
                      "tcp:// works unauthenticated); default: --workers processes here."),
    dashboard_option,
    click.option("--store", type=click.Path(dir_okay=False), default=None,
                 help="SQLite store of evaluations (default OUT/evaluations.sqlite)."),
    click.option("--no-progress", is_flag=True, help="No progress bar."),
    click.option("--out", "out", required=True, type=click.Path(file_okay=False),
                 help="Output folder (created)."),
]


def common_options(func):
    for option in reversed(_common):
        func = option(func)
    return func


def _out_dir(out: str) -> Path:
    """The output folder, created, after checking that it can be written (one line if not)."""
    from mastsway.files.outputs import check_output_folder

    return check_output_folder(out, "--out")


def _setup(model_file, sets, height, load, params, duration):
    """(SimConfig, model, base Parameters) after checking the model and the configuration."""
    from mastsway.identification.batch import SimConfig

    from mastsway.runtime.budget import check_seconds

    check_seconds(duration, f"--duration {duration:g}")
    case = case_from_options(height, load, model_file, sets, params, sway_seconds=duration)
    config = SimConfig(float(height), float(load), float(duration),
                       None if model_file is None else str(model_file), tuple(sets), solver=case.solver)
    return config, case.model(), case.resolved_parameters()


def _store(store: str | None, out: Path):
    from mastsway.identification.store import EvaluationStore

    return EvaluationStore(store or out / "evaluations.sqlite")


def _check_store(store: str | None, out: Path) -> None:
    """Refuse a store path that cannot be a store (a link, a foreign file) before any work."""
    from mastsway.identification.store import check_store_file

    check_store_file(store or out / "evaluations.sqlite")


def _sway_duration(model) -> float:
    from mastsway.simulation.script import parse_script

    steps = parse_script(model.data["script"]["steps"], model.source, model)
    return float(steps[-1].duration)


def _json_text(data: dict) -> str:
    return json.dumps(json_safe(data), indent=2) + "\n"




def _values_option(items: tuple[str, ...]) -> dict[str, list[float]]:
    """``--values NAME=SPEC`` (a comma list or a space value: a:step:b, a:*f:b, ...)."""
    from mastsway.identification.spaces import parse_values

    out = {}
    for item in items:
        name, sep, spec = item.partition("=")
        name = name.strip()
        if not sep:
            raise MastswayInputError(f"--values {item!r}: expected NAME=VALUES")
        _check_name(name, "--values")
        parsed = [float(v) for v in spec.split(",")] if "," in spec else spec.strip()
        try:
            vs = parse_values(parsed, f"--values {name}")
        except ValueError:
            raise MastswayInputError(f"--values {item!r}: not a list of numbers") from None
        if vs.size is None:
            raise MastswayInputError(f"--values {item!r}: an interval has no values to sweep")
        out[name] = list(vs.values)
    return out


def _ranges_option(items: tuple[str, ...]) -> dict[str, tuple[float, float]]:
    """``--range NAME=LOW..HIGH`` (file units)."""
    out = {}
    for item in items:
        name, sep, spec = item.partition("=")
        name = name.strip()
        lo, dots, hi = spec.partition("..")
        if not sep or not dots:
            raise MastswayInputError(f"--range {item!r}: expected NAME=LOW..HIGH")
        _check_name(name, "--range")
        try:
            out[name] = (float(lo), float(hi))
        except ValueError:
            raise MastswayInputError(f"--range {item!r}: LOW and HIGH must be numbers") from None
    return out


def _check_name(name: str, option: str) -> None:
    from mastsway.model.parameters import is_parameter_name

    if not is_parameter_name(name):
        raise MastswayInputError(f"{option} {name}: unknown parameter (known: kappa1..kappaN, c1..cN)")


def default_fit_offset(fit_offset: bool | None, sway_csv: bool) -> bool:
    """``--fit-offset`` default (see :func:`mastsway.identification.problem.default_fit_offset`)."""
    from mastsway.identification.problem import default_fit_offset as default

    return default(fit_offset, sway_csv)


_problem = [
    click.option("--marker-map", default=None, metavar="MODEL=NAME,...",
                 help="Recorded marker for each model marker, e.g. mast_frame=MF1,inner_guide=IG."),
    click.option("--axis", default="x", show_default=True, help="Sway direction in the capture frame."),
    click.option("--release-time", type=float, default=None,
                 help="Release, s from the recording's start (default: detected)."),
    click.option("--sway-csv", is_flag=True,
                 help="The measurement is a sway trace CSV (time s since release, one column per "
                      "marker, mm)."),
    click.option("--space", default="default", show_default=True,
                 help="Parameter space: a space file (TOML, see `mastsway space`), 'table-7.1' (the "
                      "model file's), 'derived' (Table 7.1's shape around --params) or 'default' "
                      "(Table 7.1 where the model has it for H, M, else derived)."),
    click.option("--markers", default=None, metavar="NAME[=W],...",
                 help="Markers in J with weights (default: the model's [criterion], the mast frame)."),
    click.option("--window", type=float, default=None, help="Seconds after release in J (default 6)."),
    click.option("--max-shift", type=float, default=0.0, show_default=True,
                 help="Fit a time shift within +-S seconds too."),
    click.option("--fit-offset/--no-fit-offset", default=None,
                 help="Profile a constant reference offset per marker out of J (a nuisance "
                      "parameter: the pre-pull equilibrium of a recording is uncertain). "
                      "Default: on for a recording, off for --sway-csv."),
]


def problem_options(func):
    """The options of a fit problem besides the mast's: the measurement (--marker-map,
    --axis, --release-time, --sway-csv), the space and the criterion (--markers,
    --window, --max-shift, --fit-offset); shared by ``fit`` and ``tune``."""
    for option in reversed(_problem):
        func = option(func)
    return func


def fit_setup(height, load, model_file, sets, params, space, markers, window, max_shift,
              fit_offset, sway_csv):
    """The :class:`~mastsway.identification.problem.FitSetup` of the command's options."""
    from mastsway.identification.problem import FitSetup, model_criterion
    from mastsway.model.loader import load_model

    criterion = model_criterion(load_model(model_file, sets), markers, window, max_shift,
                                default_fit_offset(fit_offset, sway_csv))
    return FitSetup.create(height, load, criterion=criterion, model_file=model_file, sets=sets,
                           params=params, space=space)


def fit_problem(measurement, height, load, model_file, sets, params, marker_map, axis,
                release_time, sway_csv, space, markers, window, max_shift, fit_offset):
    """The :class:`~mastsway.identification.problem.FitProblem` of ``mastsway fit``'s options."""
    setup = fit_setup(height, load, model_file, sets, params, space, markers, window, max_shift,
                      fit_offset, sway_csv)
    return setup.load_recording(measurement, marker_map, axis, release_time, sway_csv)


# ------------------------------------------------------------------- fit --
@click.command()
@click.argument("measurement", type=click.Path(dir_okay=False))
@with_mast_options
@problem_options
@click.option("--method", type=click.Choice(["grid", "refine", "grid+refine", "global"]),
              default="grid+refine", show_default=True)
@click.option("--max-candidates", type=int, default=1_000_000, show_default=True,
              help="Refuse larger grids unless --yes.")
@click.option("--yes", is_flag=True, help="Run a grid larger than --max-candidates.")
@click.option("--max-evals", type=int, default=2000, show_default=True,
              help="Simulations of the global search (CMA-ES).")
@click.option("--ci-factor", type=float, default=2.0, show_default=True,
              help="A parameter whose confidence interval is wider than this factor "
                   "either way is reported undetermined.")
@click.option("--confidence", type=float, default=0.95, show_default=True,
              help="Level of the confidence intervals.")
@click.option("--seed", type=int, default=1, show_default=True, help="Seed of the global search.")
@click.option("--jac-step", type=float, default=1e-2, show_default=True,
              help="Finite-difference step of the Jacobian in log-parameters.")
@click.option("--screen", type=float, default=1.0, show_default=True,
              help="Seconds of each grid candidate's sway simulated first: those whose J over them "
                   "already exceeds the lowest J found are not simulated further (the best candidate "
                   "is the exhaustive grid's); 0, or a window at least --window long, simulates "
                   "every candidate in full, as does a criterion with --max-shift.")
@common_options
def fit(measurement, height, load, model_file, sets, params, marker_map, axis, release_time,
        sway_csv, space, method, markers, window, max_shift, fit_offset, max_candidates, yes, max_evals,
        ci_factor, confidence, seed, jac_step, screen, workers, scheduler, store, no_progress, out):
    """Fit stiffness and damping to a measured sway test (thesis chapter 7, eq. 7.1)."""
    from dataclasses import replace

    from mastsway.identification.search import is_screened, screen_duration
    from mastsway.identification.spaces import check_size

    start = time.perf_counter()
    if not 0 < confidence < 1:
        raise MastswayInputError(f"--confidence {confidence:g}: must be between 0 and 1")
    if not ci_factor > 1:
        raise MastswayInputError(f"--ci-factor {ci_factor:g}: must be > 1")
    if not 0 < jac_step < 1:
        raise MastswayInputError(f"--jac-step {jac_step:g}: must be between 0 and 1")
    if method == "global" and max_evals < 1:
        raise MastswayInputError(f"--max-evals {max_evals}: the global search needs at least 1 simulation")
    if not math.isfinite(max_shift):
        raise MastswayInputError(f"--max-shift {max_shift:g}: must be a number of seconds")
    if not (math.isfinite(screen) and screen >= 0):
        raise MastswayInputError(f"--screen {screen:g}: must be a number of seconds >= 0")
    outdir = _out_dir(out)
    _check_store(store, outdir)
    problem = fit_problem(measurement, height, load, model_file, sets, params, marker_map, axis,
                          release_time, sway_csv, space, markers, window, max_shift, fit_offset)
    resolved, criterion = problem.setup.space, problem.setup.criterion
    if method in ("grid", "grid+refine"):
        n = resolved.count()
        check_size(n, max_candidates, yes, f"--space {space}")
        click.echo(f"space {resolved.source}: {n:,} candidates, free "
                   f"{', '.join(resolved.free)}; method {method}", err=True)
    else:
        budget = f"up to {max_evals:,} CMA-ES simulations, then " if method == "global" else ""
        click.echo(f"space {resolved.source}: free {', '.join(resolved.free)} in "
                   + ", ".join(f"{k} {lo:.3g}..{hi:.3g}" for k, (lo, hi) in resolved.bounds().items())
                   + f"; method {method} ({budget}least squares)", err=True)
    problem = problem.calibrate()
    config, meas = problem.setup.config, problem.measurement
    with _store(store, outdir) as st:
        # rows of this configuration, a grid's screening (a shorter duration) included
        screens = method in ("grid", "grid+refine") and is_screened(problem.objective, screen)
        screening = [replace(config, duration=screen_duration(screen))] if screens else []
        before = sum(st.count(c.fingerprint) for c in [config, *screening])
        result = problem.run(method, store=st, workers=workers, progress=not no_progress,
                             scheduler=scheduler, jac_step=jac_step, max_evals=max_evals,
                             ci_factor=ci_factor, confidence=confidence, seed=seed, screen=screen)
    config = result.config or config
    data = result.to_dict()
    data.update({"measurement": str(measurement), "height": height, "load": load,
                 "window": criterion.window, "markers": dict(criterion.weights),
                 "max_shift": criterion.max_shift, "space": resolved.describe(),
                 "fit_offset": criterion.fit_offset,
                 "stored_before": before, "config": config.describe(),
                 "total_wall_time_s": time.perf_counter() - start})
    with StagedOutputs("--out") as staged:   # result.json and the plots appear together
        staged.text(outdir / "result.json", _json_text(data))
        _fit_plots(result, meas, criterion, staged, outdir, height, load)
    _print_fit(result, outdir)
    _warn_integration(result)


def _warn_integration(result) -> None:
    """One line on stderr each when the sway at the result is less accurate than the
    calibration promised (a grid's, or after the refit at a recalibrated tolerance), and when
    the integration error moves an estimate by more than its interval."""
    import warnings

    from mastsway.errors import MastswayWarning

    for warning in result.integration_warnings():
        warnings.warn(warning, MastswayWarning, stacklevel=1)


def _fit_plots(result, meas, criterion, staged, outdir: Path, height, load) -> None:
    from mastsway.identification.plots import plot_fit, plot_grid

    flagged = [f"{n} {' and '.join(result.flags(n))}" for n in result.free if result.flags(n)]
    title = (f"Fit, h = {height / 1000:g} m, load = {load:g} kg: J = {result.criterion:.4g} mm², "
             f"RMS {result.rms:.3g} mm ({result.method})"
             + (f"\nnot estimates: {', '.join(flagged)}" if flagged else ""))
    plot_fit(meas, result.trace, staged.path(outdir / "fit.png"), dict(criterion.weights), criterion.window,
             result.shift, title, result.offsets)
    if result.grid is not None:
        plot_grid(result.grid, staged.path(outdir / "grid.png"), result.parameters, result.criterion)


def _print_fit(result, outdir: Path) -> None:
    idf = result.identifiability
    click.echo(f"J = {result.criterion:.6g} mm², RMS residual {result.rms:.4g} mm, "
               f"{result.evaluations} evaluations ({result.computed} computed, "
               f"{result.cached} from the store, {result.failed} failed), "
               f"{result.wall_time:.1f} s")
    grid = result.grid
    if grid is not None and grid.screen:
        click.echo(f"grid: {grid.n:,} candidates simulated for their first {grid.screen:g} s, "
                   f"{grid.simulated:,} of them in full (the others' J over those {grid.screen:g} s alone "
                   f"exceeds the lowest J found)")
    click.echo(f"{'parameter':<10}{'value':>12}   {f'{idf.confidence:.0%} interval':>26}")
    for n in result.free:
        lo, hi = idf.intervals.get(n, (math.nan, math.nan))
        flag = "".join(f"  {f}" for f in reversed(result.flags(n)))
        click.echo(f"{n:<10}{result.parameters[n]:>12.4g}   [{lo:>11.4g}, {hi:>11.4g}]{flag}")
    if result.shift:
        click.echo(f"time shift {result.shift * 1000:.2f} ms")
    if result.offsets:
        click.echo("reference offsets " + ", ".join(f"{m} {b:+.4f} mm" for m, b in result.offsets.items()))
    refit, bias = result.refit_note(), result.bias_note()
    if refit:
        click.echo(f"integration: {refit}")
    if result.integration_error is not None:
        click.echo(f"integration: the sway at the result within {result.integration_error:.2g} mm of an "
                   f"rtol 1e-8 integration (fit_accuracy {result.fit_accuracy:g} mm"
                   + ("" if result.integration_holds else ": NOT met, see the warning") + ")"
                   + (f"; {bias}" if bias else ""))
    click.echo(f"-> {outdir / 'result.json'}, {outdir / 'fit.png'}"
               + (f", {outdir / 'grid.png'}" if result.grid is not None else ""))


# ----------------------------------------------------------------- sweep --
@click.command()
@with_mast_options
@click.option("--parameter", "parameters", multiple=True,
              help="Parameter to sweep (repeatable; default: all of Table 6.3).")
@click.option("--values", "values", multiple=True, metavar="NAME=VALUES",
              help="Values of a parameter: a comma list or a space value "
                   "(1e8:2e8:2e9, 1:*10:1e10, geomspace(a,b,n)).")
@click.option("--duration", type=float, default=None,
              help="Seconds after release (default: the script's).")
@common_options
def sweep(height, load, model_file, sets, params, parameters, values, duration, workers, scheduler, store,
          no_progress, out):
    """One-at-a-time parameter analysis (thesis chapter 6, Table 6.3, Appendix B)."""
    from mastsway.identification.analysis import one_at_a_time, table_6_3
    from mastsway.identification.batch import BatchEvaluator, calibrated
    from mastsway.identification.plots import plot_sweep
    from mastsway.model.loader import load_model

    outdir = _out_dir(out)
    _check_store(store, outdir)
    model0 = load_model(model_file, sets)
    config, model, base = _setup(model_file, sets, height, load, params,
                                 duration or _sway_duration(model0))
    table = {**table_6_3(model), **_values_option(values)}
    for name in parameters:
        _check_name(name, "--parameter")
        if name not in table:
            raise MastswayInputError(f"--parameter {name}: no values (give --values {name}=...)")
    chosen = {n: table[n] for n in (parameters or table)}
    unknown = [n for n in chosen if n not in base.as_dict()]
    if unknown:
        raise MastswayInputError(f"--values {unknown[0]}: unknown parameter for this mast "
                                 f"(known: {', '.join(base.names)})")
    n_sims = 1 + sum(sum(v != base.as_dict()[n] for v in vs) for n, vs in chosen.items())
    around = ", ".join(f"{k}={v:.3g}" for k, v in base.as_dict().items())
    click.echo(f"sweeping {', '.join(chosen)} around {around}: {n_sims} simulations", err=True)
    config = calibrated(config, base)
    with _store(store, outdir) as st, BatchEvaluator(config, st, workers, not no_progress, scheduler=scheduler) as ev:
        analysis = one_at_a_time(ev, base.as_dict(), chosen)
        counts = (ev.evaluations, ev.computed, ev.cached, ev.failed)
    rows = analysis.rows()
    with StagedOutputs("--out") as staged:
        for s in analysis.sweeps:
            plot_sweep(s, analysis.base_evaluation.trace, staged.path(outdir / f"sweep_{s.parameter}.png"),
                       analysis.markers,
                       f"{s.parameter} at h = {height / 1000:g} m, load = {load:g} kg")
        _write_csv(staged.path(outdir / "sweep.csv"), rows)
        staged.text(outdir / "sweep.json", _json_text({
            "height": height, "load": load, "base": analysis.base, "values": chosen,
            "base_characteristics": analysis.base_characteristics, "rows": rows,
            "summary": analysis.summary(),
            "evaluations": counts[0], "computed": counts[1], "cached": counts[2], "failed": counts[3]}))
    _print_sweep(analysis, counts, outdir)


def _write_csv(path: Path, rows: list[dict]) -> None:
    import csv

    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["parameter"])
        writer.writeheader()
        writer.writerows(rows)


def format_range(low: float, high: float, fmt: str) -> str:
    """``"low .. high"`` in ``fmt`` (``"-419.31 .. 170.36"``, never ``-419.31-170.36``); one
    number when both are equal, ``-`` when nothing is known."""
    if not (math.isfinite(low) and math.isfinite(high)):
        return "-"
    return format(low, fmt) if format(low, fmt) == format(high, fmt) else f"{low:{fmt}} .. {high:{fmt}}"


def _pct(x: float) -> str:
    return f"{x:.3g} %" if math.isfinite(x) else "-"


def _print_sweep(analysis, counts, outdir: Path) -> None:
    click.echo(f"{counts[0]} simulations ({counts[1]} computed, {counts[2]} from the store, "
               f"{counts[3]} failed)")
    click.echo(f"{'parameter':<9} {'marker':<13}{'f [Hz]':>18}{'zeta':>20}{'A [mm]':>22}"
               f"   largest change f / zeta / A")
    notes = []
    for r in analysis.summary():
        click.echo(f"{r['parameter']:<9} {r['marker']:<13}"
                   f"{format_range(r['frequency_min'], r['frequency_max'], '.3f'):>18}"
                   f"{format_range(r['damping_ratio_min'], r['damping_ratio_max'], '.4f'):>20}"
                   f"{format_range(r['deflection_min'], r['deflection_max'], '.2f'):>22}"
                   f"   {_pct(r['frequency_max_change_pct'])} / {_pct(r['damping_ratio_max_change_pct'])}"
                   f" / {_pct(r['deflection_max_change_pct'])}"
                   + (f"  ({r['failed']} failed)" if r["failed"] else ""))
        if r["no_oscillation"]:
            notes.append(f"{r['parameter']} ({r['marker']}): overdamped / no oscillation at "
                         + ", ".join(f"{v:.3g}" for v in r["no_oscillation"]) + " (f and zeta left out)")
        if r["marker"] == analysis.markers[0]:
            notes += [f"{r['parameter']} = {v:.3g} failed: {reason}" for v, reason in r["failures"]]
    for note in notes:
        click.echo(note)
    click.echo(f"-> {outdir / 'sweep.csv'}, {outdir / 'sweep.json'}, {outdir}/sweep_*.png")


# ----------------------------------------------------------- sensitivity --
@click.command()
@with_mast_options
@click.option("--parameter", "parameters", multiple=True,
              help="Parameter to include (repeatable; default: those of Table 6.3).")
@click.option("--range", "ranges", multiple=True, metavar="NAME=LOW..HIGH",
              help="Range of a parameter, sampled log-uniformly (default: Table 6.3's).")
@click.option("--output", "output", default="rms:mast_frame", show_default=True,
              help="rms:MARKER (difference from the base run), deflection:MARKER, "
                   "frequency:MARKER, damping:MARKER or criterion (needs --measurement).")
@click.option("--method", type=click.Choice(["morris", "sobol"]), default="morris", show_default=True)
@click.option("--samples", type=int, default=10, show_default=True,
              help="Morris trajectories r, or Sobol base samples N (a power of 2).")
@click.option("--threshold", type=float, default=0.01, show_default=True,
              help="Below this index (Morris: mu* / max mu*; Sobol: ST) a parameter has no effect.")
@click.option("--seed", type=int, default=1, show_default=True)
@click.option("--duration", type=float, default=None, help="Seconds after release (default 6).")
@click.option("--measurement", default=None, type=click.Path(dir_okay=False),
              help="Recording for --output criterion.")
@click.option("--marker-map", default=None)
@click.option("--release-time", type=float, default=None)
@click.option("--sway-csv", is_flag=True)
@click.option("--markers", default=None, help="Markers of the criterion.")
@click.option("--fit-offset/--no-fit-offset", default=None,
              help="Criterion: profile out a reference offset per marker (default: on for a recording, "
                   "off for --sway-csv), as `mastsway fit`.")
@common_options
def sensitivity(height, load, model_file, sets, params, parameters, ranges, output, method,
                samples, threshold, seed, duration, measurement, marker_map, release_time,
                sway_csv, markers, fit_offset, workers, scheduler, store, no_progress, out):
    """Global sensitivity (Morris or Sobol, SALib): which parameters an output cannot see."""
    from mastsway.identification.analysis import (output_function, parse_output, sample_count,
                                                  sensitivity as run, stable_ranges, table_6_3)
    from mastsway.model.system import build_system
    from mastsway.identification.batch import BatchEvaluator, calibrated
    from mastsway.identification.criterion import Criterion
    from mastsway.identification.measurement import load_measurement
    from mastsway.identification.plots import plot_sensitivity

    if samples < 2:
        raise MastswayInputError(f"--samples {samples}: need at least 2")
    outdir = _out_dir(out)
    _check_store(store, outdir)
    window = duration or 6.0
    objective = None
    if measurement:
        criterion = Criterion.from_options(markers, window, fit_offset=default_fit_offset(fit_offset, sway_csv))
        objective = criterion.bind(load_measurement(measurement, marker_map, "x", release_time, sway_csv))
        window = criterion.sim_duration
    config, model, base = _setup(model_file, sets, height, load, params, window)
    table = {n: (min(v), max(v)) for n, v in table_6_3(model).items()}
    given = _ranges_option(ranges)
    table.update(given)
    for name in parameters:
        _check_name(name, "--parameter")
        if name not in table:
            raise MastswayInputError(f"--parameter {name}: no range (give --range {name}=LOW..HIGH)")
    bounds = {n: table[n] for n in (parameters or table)}
    parse_output(output, objective is not None)
    bounds, stability = stable_ranges(build_system(model, height, load), base, bounds,
                                      [n for n in bounds if n not in given])
    if stability:
        click.echo(f"ranges: {stability}", err=True)
    n = sample_count(method, len(bounds), samples)
    click.echo(f"{method} sensitivity of {output} over {', '.join(bounds)}: {n} simulations", err=True)
    config = calibrated(config, base)
    with _store(store, outdir) as st, BatchEvaluator(config, st, workers, not no_progress, scheduler=scheduler) as ev:
        ref = ev.evaluate([base.as_dict()])[0]
        if not ref.ok:
            raise MastswayInputError(f"the base parameter set fails: {ref.message}")
        fn = output_function(output, ref.trace, objective)
        result = run(ev, base.as_dict(), bounds, fn, output, method, samples, seed, threshold)
        counts = (ev.evaluations, ev.computed, ev.cached)
    data = result.to_dict()
    data.update({"height": height, "load": load, "base": base.as_dict(), "ranges_note": stability,
                 "fit_offset": None if objective is None else objective.criterion.fit_offset,
                 "simulations": counts[0], "computed": counts[1], "cached": counts[2]})
    with StagedOutputs("--out") as staged:
        staged.text(outdir / "sensitivity.json", _json_text(data))
        plot_sensitivity(result, staged.path(outdir / "sensitivity.png"))
    key = "relative" if method == "morris" else "ST"
    click.echo(f"{'parameter':<10}{'index':>12}  ({'mu*/max mu*' if method == 'morris' else 'ST'})")
    for name in result.names:
        flag = "  no effect" if name in result.no_effect else ""
        click.echo(f"{name:<10}{result.indices[name][key]:>12.4g}{flag}")
    if result.note:
        click.echo(result.note)
    verdict = (", ".join(result.no_effect) or "none") if result.conclusive else "no conclusion"
    click.echo(f"no effect on {output}: {verdict} -> "
               f"{outdir / 'sensitivity.json'}, {outdir / 'sensitivity.png'}")


# ----------------------------------------------------------------- space --
@click.command()
@with_mast_options
@click.option("--space", default="default", show_default=True,
              help="The space to print: 'default', 'derived', 'table-7.1' or a space file.")
@click.option("--out", "out", default=None, type=click.Path(dir_okay=False),
              help="Write the space file here (default: print it).")
def space(height, load, model_file, sets, params, space, out):
    """Print the parameter space of a fit at H, M as an editable space file: by default the
    one `fit` and `tune` use (Table 7.1 where the model has it, else Table 7.1's shape
    around --params).  Edit it and pass it back with `--space FILE`."""
    from mastsway.identification.spaces import load_space, space_text
    from mastsway.model.parameters import parameter_set_label
    from mastsway.files.outputs import write_text

    _, model, base = _setup(model_file, sets, height, load, params, 1.0)
    label = parameter_set_label(model, params)
    parsed = load_space(space, model, height, load, base, label)
    resolved = parsed.resolve(base)
    entry = {"height": float(height), "load": float(load),
             "description": f"{resolved.source}; base {label} of {model.name}",
             "fixed": dict(parsed.fixed)}
    entry.update({sub.name.replace("[", "").replace("]", ""): {n: v.text if v.text[:1] not in "[(" or
                                                                  v.interval else list(v.values)
                                                              for n, v in sub.values.items()}
                  for sub in parsed.subspaces})
    count = f"{resolved.count():,} grid candidates" if resolved.has_grid else "intervals (no grid)"
    text = space_text(entry, f"mastsway space: {model.name} at {height:g} mm, {load:g} kg; "
                             f"free {', '.join(resolved.free)}; {count}.\n"
                             f"Fit with it: mastsway fit REC --height {height:g} --load {load:g} "
                             f"--space {out or 'FILE'}")
    if out:
        write_text(out, text, "--out")
        click.echo(f"space {resolved.source}: {count} -> {out}", err=True)
    else:
        click.echo(text, nl=False)


COMMANDS = [sweep, fit, sensitivity, space]
