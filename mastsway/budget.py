"""Memory budget of a run, checked from its inputs before it starts.

A command whose inputs ask for more samples than fit (``synth --idle 1e7``, a
sweep over days of simulated time) is refused up front with one line instead
of growing until the kernel kills it.
"""
from __future__ import annotations

import os

from mastsway.errors import MastswayInputError

GIB = 1024 ** 3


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
