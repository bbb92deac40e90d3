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
