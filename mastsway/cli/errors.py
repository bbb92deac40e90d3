"""How the command line reports mastsway's errors and warnings: one line each.

The library names *fields* (``load = -1: must be >= 0 kg``); the command line names its
options: :data:`OPTION_OF` maps a field to the option that sets it, so that the same
error reads ``--load -1: must be >= 0 kg`` on the command line.
"""
from __future__ import annotations

import contextlib
import warnings

import click

from mastsway.errors import MastswayError, MastswayInputError, MastswayWarning

#: the command-line option of each field a library function takes from its caller
OPTION_OF = {
    "height": "--height",
    "load": "--load",
    "params": "--params",
    "sets": "--set",
    "model": "--model",
    "mast": "--mast",
    "scenario": "--scenario",
    "map": "--map",
    "space": "--space",
    "store": "--store",
    "scheduler": "--scheduler",
    "window": "--window",
    "max_shift": "--max-shift",
    "method": "--method",
    "output": "--output",
    "range": "--range",
    "axis": "--axis",
    "shapers": "--shapers",
    "out": "--out",
}


def message(exc: MastswayError) -> str:
    """The one line of ``exc``, with a field the caller passed named by its option."""
    if isinstance(exc, MastswayInputError) and exc.field in OPTION_OF and exc.reason is not None:
        return f"{OPTION_OF[exc.field]} {exc.value}: {exc.reason}"
    return str(exc)


def report_error(exc: MastswayError) -> None:
    """``mastsway: error: ...`` on stderr (input and solver errors alike: exit code 2)."""
    click.echo(f"mastsway: error: {message(exc)}", err=True)


@contextlib.contextmanager
def warnings_as_lines():
    """Within the block, every :class:`MastswayWarning` is one ``mastsway: warning: ...`` line on
    stderr (each text once); other warnings keep Python's handling."""
    shown = warnings.showwarning

    def show(msg, category, filename, lineno, file=None, line=None):
        if issubclass(category, MastswayWarning):
            click.echo(f"mastsway: warning: {msg}", err=True)
        else:
            shown(msg, category, filename, lineno, file, line)

    with warnings.catch_warnings():
        warnings.simplefilter("default", MastswayWarning)
        warnings.showwarning = show
        yield
