"""Command-line options shared by every command that builds a mast configuration."""
from __future__ import annotations

import click

mast_options = [
    click.option("--height", type=float, required=True, help="Fork height H, mm."),
    click.option("--load", type=float, required=True, help="Load mass M, kg."),
    click.option("--model", "model_file", type=click.Path(dir_okay=False), default=None,
                 help="Mast model TOML (default: the built-in thesis mast)."),
    click.option("--set", "sets", multiple=True, metavar="NAME=VALUE",
                 help="Override a model value, e.g. --set kappa1=4e9 --set clearance.alpha=0.3."),
    click.option("--params", default=None, metavar="SET",
                 help="Parameter set: 'table-7.2' (fit for H, M) or 'table-6.1'."),
]


def with_mast_options(func):
    """Decorate a click command with --height --load --model --set --params."""
    for option in reversed(mast_options):
        func = option(func)
    return func
