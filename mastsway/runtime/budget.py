"""Memory and time budget of a run, checked from its inputs before it starts.

A command whose inputs ask for more samples than fit (``synth --idle 1e7``, a
sweep over days of simulated time) is refused up front with one line instead
of growing until the kernel kills it; so is a simulated time span longer than
:data:`MAX_SIMULATED_SECONDS` (a mast's sway dies out within a minute).
"""
from __future__ import annotations

import math
import os

from mastsway.errors import MastswayInputError

GIB = 1024 ** 3
#: the longest span of simulated time one run of a command may ask for, s
MAX_SIMULATED_SECONDS = 600.0


def memory_limit() -> int:
    """Bytes one run may plan to hold: half the physical memory, at most 8 GiB."""
    try:
        physical = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        physical = 8 * GIB
    return int(min(physical // 2, 8 * GIB))


def check_memory(n_bytes: float, what: str) -> None:
    """Refuse a run that would need ``n_bytes`` (an estimate from its inputs) beyond
    :func:`memory_limit`; ``what`` names the input, e.g. ``"--idle 1e+07 s"``."""
    limit = memory_limit()
    if not n_bytes <= limit:
        raise MastswayInputError(f"{what}: would need about {n_bytes / GIB:.3g} GiB of memory, more than "
                                 f"the {limit / GIB:.3g} GiB a run may use")


def check_seconds(value: float, what: str, most: float = MAX_SIMULATED_SECONDS) -> float:
    """``value`` (s) if it is a number of seconds in (0, ``most``]; else one line naming ``what``
    (e.g. ``"--duration 1e+06"``)."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise MastswayInputError(f"{what}: must be a number of seconds > 0")
    if value > most:
        raise MastswayInputError(f"{what}: more than {most:g} s of simulated time, the most a run may ask "
                                 f"for (a mast's sway dies out within a minute)")
    return float(value)
