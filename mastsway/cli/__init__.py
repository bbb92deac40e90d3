"""The ``mastsway`` command line.

Each group of commands lives in its own module and is registered here; heavy
imports happen inside the commands so that ``mastsway --help`` stays fast.
Every :class:`mastsway.errors.MastswayError` (bad input or a failed solver) becomes one
line on stderr and exit code 2 (no traceback); every
:class:`~mastsway.errors.MastswayWarning` one ``mastsway: warning:`` line
(:mod:`mastsway.cli.errors`).
"""
from __future__ import annotations

import sys
import warnings

import click

from mastsway.runtime import kernel_cache
from mastsway.cli.errors import report_error, warnings_as_lines
from mastsway.errors import MastswayError

_python_showwarning = warnings.showwarning


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """mastsway's own warnings as one line on stderr (others as Python shows them)."""
    if issubclass(category, UserWarning) and "mastsway" in str(filename):
        click.echo(f"mastsway: warning: {message}", err=True)
    else:
        _python_showwarning(message, category, filename, lineno, file, line)


class _Group(click.Group):
    def invoke(self, ctx):
        warnings.showwarning = _show_warning
        try:
            with warnings_as_lines():
                return super().invoke(ctx)
        except MastswayError as exc:
            report_error(exc)
            ctx.exit(2)
        except OSError as exc:   # a file that vanished, a full disk: the file and the reason, one line
            where = f"{exc.filename}: " if exc.filename else ""
            click.echo(f"mastsway: error: {where}{exc.strerror or type(exc).__name__}", err=True)
            ctx.exit(2)


@click.group(cls=_Group)
@click.version_option(package_name="mastsway")
def main() -> None:
    """Simulate forklift mast sway and identify mast stiffness and damping."""
    kernel_cache.announce_compilation()


def _register() -> None:
    import importlib

    for name in ("sim_cmds", "scenario_cmds", "measure_cmds", "fit_cmds", "campaign_cmds", "tune_cmds",
                 "export_cmds", "control_cmds", "server", "chart_cmds"):
        try:
            module = importlib.import_module(f"mastsway.cli.{name}")
        except ModuleNotFoundError as exc:  # a command group not written yet
            if exc.name != f"mastsway.cli.{name}":
                raise
            continue
        for command in module.COMMANDS:
            main.add_command(command)


_register()

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
