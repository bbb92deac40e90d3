"""One evaluated candidate: what a worker returns and the store keeps."""
from __future__ import annotations

from dataclasses import dataclass, field

from mastsway.trace import SwayTrace


@dataclass
class Evaluation:
    """One candidate: its key, configuration fingerprint, the 8 parameters (file
    units), whether the simulation succeeded (else ``message`` says why), the
    simulated trace (s after release, mm), the seconds it took, and whether it
    came from the store.  ``transient`` failures (a worker process died, an
    error that is not numerical) are not stored, so a rerun tries them again.
    ``encoded``: the trace in the store's format (:func:`store.encode_trace`), made
    where the candidate was simulated so that the process writing the store does not."""

    key: str
    config: str
    parameters: dict[str, float]
    ok: bool
    message: str = ""
    trace: SwayTrace | None = None
    seconds: float = 0.0
    cached: bool = False
    transient: bool = False
    encoded: bytes | None = field(default=None, repr=False)
