"""The one exception type that the CLI turns into a one-line message and exit code 2."""


class MastswayInputError(Exception):
    """Bad user input: a file, field or value that mastsway cannot use.

    The message must be one line naming the file (or option), the field and the
    offending value, e.g. ``"model.toml: bodies.mast_frame.mass = -3: must be > 0"``.
    """


class NoEquilibriumError(MastswayInputError):
    """The static solver found no equilibrium (e.g. the mast tips over)."""


class IntegrationError(MastswayInputError):
    """The dynamic integrator failed (a solver failure: step size too small, state not finite).

    A subclass of the input error so that the CLI reports it in one line; it
    names the time and configuration, and it is not a problem of a file.
    """
