"""mastsway's exceptions and warnings.

Two branches under one root, as scipy separates a bad argument from a solver that
did not converge:

* :class:`MastswayInputError` -- bad user input (a file, field or value mastsway
  cannot use); the message names the file, the field and the value;
* :class:`MastswaySolverError` -- valid input on which a solver failed
  (:class:`NoEquilibriumError`, :class:`IntegrationError`): a result of the
  numbers, not a problem of a file.

Library messages name *fields* (``load``, ``height``, ``params``, ``sets``), never
command-line options; an error about a field that a caller passed directly (no
file) carries it in :attr:`MastswayInputError.field`, so that the command line maps
it to its option in one table (:data:`mastsway.cli.errors.OPTION_OF`).
Warnings go through :mod:`warnings` with the category :class:`MastswayWarning`.
"""
from __future__ import annotations


class MastswayError(Exception):
    """Root of every error mastsway raises on purpose."""


class MastswayInputError(MastswayError):
    """Bad user input: a file, field or value that mastsway cannot use.

    The message must be one line naming the file (or field), the field and the
    offending value, e.g. ``"model.toml: bodies.mast_frame.mass = -3: must be > 0"``.
    ``field``, ``value`` and ``reason`` are set where the value was passed by the caller
    (not read from a file): ``MastswayInputError.of("load", "-1", "must be >= 0 kg")``.
    """

    def __init__(self, message: str, *, field: str | None = None, value: str | None = None,
                 reason: str | None = None):
        super().__init__(message)
        self.field = field
        self.value = value
        self.reason = reason

    @classmethod
    def of(cls, field: str, value: str, reason: str) -> "MastswayInputError":
        """The error of a caller's value: ``"{field} = {value}: {reason}"`` (``value`` as shown)."""
        return cls(f"{field} = {value}: {reason}", field=field, value=value, reason=reason)


class MastswaySolverError(MastswayError):
    """A solver failed on valid input (no equilibrium, integration failed)."""


class NoEquilibriumError(MastswaySolverError):
    """The static solver found no equilibrium (e.g. the mast tips over)."""


class IntegrationError(MastswaySolverError):
    """The dynamic integrator failed (step size too small, state not finite); the message
    names the time and configuration."""


def require_extra(module: str, extra: str):
    """Import ``module`` of an optional extra, or raise one line naming the extra to install
    (``pip install "mastsway[dask]"``)."""
    import importlib

    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name is None or exc.name.split(".")[0] != module.split(".")[0]:
            raise
        raise MastswayInputError(f"{module} is not installed: it comes with the optional extra "
                                 f"[{extra}] (python3 -m pip install \"mastsway[{extra}]\")") from None


class MastswayWarning(UserWarning):
    """A result that may miss its stated accuracy, or an input used at the edge of its range."""


__all__ = ["MastswayError", "MastswayInputError", "MastswaySolverError", "NoEquilibriumError",
           "IntegrationError", "MastswayWarning", "require_extra"]
