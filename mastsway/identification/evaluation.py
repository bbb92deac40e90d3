"""One evaluated candidate: what a worker returns and the store keeps."""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Mapping

from mastsway.model.torsion import names_of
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


def candidate_key(fingerprint: str, parameters: Mapping[str, float]) -> str:
    """Store key: hash of the configuration fingerprint and the exact 8 floats."""
    text = fingerprint + "|" + ";".join(f"{n}={float(parameters[n])!r}" for n in names_of(parameters))
    return hashlib.sha256(text.encode()).hexdigest()[:32]
