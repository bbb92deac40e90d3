"""Crash-safe store of evaluated candidates (SQLite, WAL mode).

One row per candidate, keyed by a hash of the configuration and the 8
parameters (:func:`mastsway.identification.batch.candidate_key`), written and
committed the moment the candidate comes back from a worker.  A run that is
killed keeps every row committed so far; started again it finds them here and
computes only the rest.  Rows hold the simulated trace (time s, deflection mm
per marker, float64), so that any criterion -- other markers, weights, shift --
can be recomputed without simulating again, and failures with their reason.
"""
from __future__ import annotations

import json
import sqlite3
import time
from pathlib import Path
from typing import Iterable

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.trace import SwayTrace

SCHEMA = """
CREATE TABLE IF NOT EXISTS evaluations (
    key        TEXT PRIMARY KEY,
    config     TEXT NOT NULL,
    parameters TEXT NOT NULL,
    ok         INTEGER NOT NULL,
    message    TEXT NOT NULL,
    seconds    REAL NOT NULL,
    created    REAL NOT NULL,
    markers    TEXT NOT NULL,
    n          INTEGER NOT NULL,
    data       BLOB
);
CREATE TABLE IF NOT EXISTS configs (fingerprint TEXT PRIMARY KEY, description TEXT NOT NULL);
"""


class EvaluationStore:
    """SQLite file of evaluations; one writer (the process running the batch)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.db = sqlite3.connect(str(self.path), isolation_level=None, timeout=30.0)
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=NORMAL")
            self.db.executescript(SCHEMA)
        except (OSError, sqlite3.DatabaseError) as exc:
            raise MastswayInputError(f"--store {self.path}: cannot open the evaluation store ({exc})") from None

    def __enter__(self) -> "EvaluationStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.db.close()

    def add_config(self, fingerprint: str, description: dict) -> None:
        """Record what a configuration fingerprint stands for (for people reading the file)."""
        self.db.execute("INSERT OR IGNORE INTO configs VALUES (?, ?)",
                        (fingerprint, json.dumps(description, sort_keys=True)))

    def put(self, evaluation) -> bool:
        """Store one :class:`~mastsway.identification.batch.Evaluation` and commit;
        False if the key was already there (nothing is overwritten)."""
        trace = evaluation.trace
        markers, n, blob = [], 0, None
        if trace is not None:
            markers = list(trace.deflection)
            n = len(trace.time)
            blob = np.vstack([trace.time] + [trace.deflection[m] for m in markers]).astype(
                "<f8").tobytes()
        cur = self.db.execute(
            "INSERT OR IGNORE INTO evaluations VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (evaluation.key, evaluation.config, json.dumps(evaluation.parameters),
             int(evaluation.ok), evaluation.message, float(evaluation.seconds), time.time(),
             json.dumps(markers), n, blob))
        return cur.rowcount == 1

    def get_many(self, keys: Iterable[str]) -> dict:
        """{key: Evaluation} for the keys present (marked ``cached``)."""
        from mastsway.identification.batch import Evaluation

        keys = list(dict.fromkeys(keys))
        out = {}
        for i in range(0, len(keys), 500):
            chunk = keys[i:i + 500]
            rows = self.db.execute(
                "SELECT key, config, parameters, ok, message, seconds, markers, n, data "
                f"FROM evaluations WHERE key IN ({','.join('?' * len(chunk))})", chunk)
            for key, config, params, ok, message, seconds, markers, n, data in rows:
                trace = _trace(json.loads(markers), n, data) if data is not None else None
                out[key] = Evaluation(key, config, json.loads(params), bool(ok), message,
                                      trace, seconds, cached=True)
        return out

    def count(self, config: str | None = None) -> int:
        """Rows stored (for one configuration fingerprint, or all)."""
        if config is None:
            return self.db.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0]
        return self.db.execute("SELECT COUNT(*) FROM evaluations WHERE config = ?",
                               (config,)).fetchone()[0]

    def keys(self) -> list[str]:
        return [r[0] for r in self.db.execute("SELECT key FROM evaluations ORDER BY rowid")]


def _trace(markers: list[str], n: int, data: bytes) -> SwayTrace:
    arr = np.frombuffer(data, dtype="<f8").reshape(len(markers) + 1, n)
    return SwayTrace(arr[0].copy(), {m: arr[i + 1].copy() for i, m in enumerate(markers)},
                     source="simulation")
