"""Command-line options shared by every command that builds a mast configuration."""
from __future__ import annotations

import functools

import click

mast_options = [
    click.option("--height", type=float, required=True, help="Fork height H, mm."),
    click.option("--load", type=float, required=True, help="Load mass M, kg."),
    click.option("--model", "model_file", type=click.Path(dir_okay=False), default=None,
                 help="Mast model TOML (default: the built-in thesis mast)."),
    click.option("--mast", "mast", default=None, metavar="NAME",
                 help="A built-in mast by name (see `mastsway masts`); default triplex-hilo-1.6t."),
    click.option("--set", "sets", multiple=True, metavar="NAME=VALUE",
                 help="Override a model value, e.g. --set kappa1=4e9 --set clearance.alpha=0.3."),
    click.option("--params", default=None, metavar="SET",
                 help="Parameter set: 'table-7.2' (fit for H, M), 'table-6.1' (the mast's sets), or a "
                      "parameter-set .toml file (as `mastsway tune` saves)."),
]


def with_mast_options(func):
    """Decorate a click command with --height --load --model --mast --set --params.

    ``--mast NAME`` reaches the command as ``model_file = "mast:NAME"``, which
    :func:`mastsway.model.loader.load_model` reads as that built-in mast (so it
    travels to Dask workers like a file name).
    """
    @functools.wraps(func)
    def folded(*args, mast=None, **kwargs):
        if mast is not None:
            if kwargs.get("model_file"):
                from mastsway.errors import MastswayInputError

                raise MastswayInputError("--model and --mast: give one of them")
            kwargs["model_file"] = f"mast:{mast}"
        return func(*args, **kwargs)

    for option in reversed(mast_options):
        folded = option(folded)
    return folded


#: the loosest solver settings under which the accuracy the README states still holds
#: (scripted runs: sway within 0.04 mm of an rtol 1e-8 run at rtol 1e-4; equilibria to a
#: relative residual of 1e-10 by default)
SOLVER_LIMITS = {"rtol": 1e-3, "static_tol": 1e-6, "fit_accuracy": 0.1}


#: bytes a scripted run holds per output sample (time, state, marker positions, joint
#: torques, chain tensions: ~50 doubles), for the up-front memory bound
BYTES_PER_SAMPLE = 400


def check_script(model, steps=None) -> None:
    """Refuse a script without a dynamic step, or whose dynamic steps are not finite or would
    produce more output samples than fit in memory (``DTOUT=1e-9`` over 10 s is 1e10 samples); ``steps``: parsed
    :class:`~mastsway.simulation.script.Step` list (default: the model's script)."""
    import math

    from mastsway.budget import check_memory
    from mastsway.errors import MastswayInputError
    from mastsway.simulation.script import parse_script

    if steps is None:
        steps = parse_script(model.data["script"]["steps"], model.source, model)
    if not any(step.kind == "dynamic" for step in steps):
        raise MastswayInputError(f"{model.source}: script.steps has no SIMULATE/DYNAMIC step: there is no "
                                 f"sway to simulate")
    samples = 0.0
    for step in steps:
        if step.kind != "dynamic":
            continue
        if not (math.isfinite(step.duration) and math.isfinite(step.dtout)):
            raise MastswayInputError(f"{model.source}: script step {step}: DURATION and DTOUT must be finite")
        samples += step.duration / step.dtout + 1
    check_memory(samples * BYTES_PER_SAMPLE, f"{model.source}: script.steps ({samples:.3g} output samples)")


def check_model(model) -> None:
    """Refuse a model that would give numbers without meaning, and warn (stderr) about
    solver settings too loose for the stated accuracy: a pull on the grounded body
    (no deflection, yet an f and zeta of numerical noise), ``solver.rtol``,
    ``solver.static_tol`` or ``solver.fit_accuracy`` above :data:`SOLVER_LIMITS`."""
    from mastsway.errors import MastswayInputError

    data = model.data
    body = data.get("pull", {}).get("body")
    if data.get("bodies", {}).get(body, {}).get("grounded"):
        raise MastswayInputError(f"{model.source}: pull.body = {body!r}: that body is grounded; "
                                 f"a pull on it deflects nothing (pull one of the moving bodies)")
    check_script(model)
    window = data.get("criterion", {}).get("window_s", 6.0)
    if isinstance(window, bool) or not isinstance(window, (int, float)) or not 0 < window < float("inf"):
        raise MastswayInputError(f"{model.source}: criterion.window_s = {window!r}: must be a number of "
                                 f"seconds > 0")
    for key, limit in SOLVER_LIMITS.items():
        value = data.get("solver", {}).get(key)
        if isinstance(value, (int, float)) and value > limit:
            click.echo(f"mastsway: warning: solver.{key} = {value:g} is looser than {limit:g}: results "
                       f"may miss the accuracy the README states", err=True)


def _serve_dashboard(ctx: click.Context, param, on: bool) -> None:
    """--dashboard: local Dask clusters of this command serve Dask's dashboard on 127.0.0.1,
    its URL printed on stderr."""
    if on:
        from mastsway.identification.cluster import dashboard

        ctx.with_resource(dashboard(lambda url: click.echo(f"Dask dashboard: {url}", err=True)))


dashboard_option = click.option(
    "--dashboard", is_flag=True, expose_value=False, callback=_serve_dashboard,
    help="Serve Dask's dashboard of the local cluster on 127.0.0.1 and print its URL "
         "(off by default; any local user can read it while it runs).")
