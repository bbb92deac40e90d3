"""Crash-safe store of evaluated candidates (SQLite, WAL mode).

One row per candidate, keyed by a hash of the configuration and the 8
parameters (:func:`mastsway.identification.batch.candidate_key`), written and
committed the moment the candidate comes back from a worker.  A run that is
killed keeps every row committed so far; started again it finds them here and
computes only the rest.  Rows hold the simulated trace (time s, deflection mm
per marker), so that any criterion -- other markers, weights, shift -- can be
recomputed without simulating again, and failures with their reason.

Store format (``PRAGMA user_version``): 2 (this one) keeps a trace as fixed-point
deflections in steps of :data:`QUANTUM` mm (float32's resolution at the ~80 mm
a mast sways; :func:`stored_form` rounds every evaluation to it, computed or
read back alike, so a resumed run gives the very numbers of an uninterrupted
one), second differences, bytes shuffled, zlib-compressed, and the time as
its first and last value when it is evenly spaced, in 64 kB pages: ~2.6 kB a
candidate instead of 12.3 kB (a 4 kB page per 2.5 kB row and three pages per
float64 row wasted the rest), a 6820-candidate grid in <20 MB.  Format 1 (user_version 0, raw
float64 rows) is recognised: such a file is read and extended in its own format.
"""
from __future__ import annotations

import json
import sqlite3
import struct
import time
import zlib
from pathlib import Path
from typing import Iterable

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.identification.evaluation import Evaluation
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
FORMAT = 2                #: the layout new stores are written in (PRAGMA user_version)
FORMAT_RAW = 1            #: the first layout: float64 rows [time; markers], no version mark
STEPS_PER_MM = 100_000    #: stored deflections are whole multiples of 1/STEPS_PER_MM mm
QUANTUM = 1.0 / STEPS_PER_MM   #: mm, their resolution (max rounding error QUANTUM/2)
_LIMIT = QUANTUM * 2.0 ** 28   #: mm (2.7 m); beyond, float64 (second differences fit int32)
PAGE_SIZE = 65536         #: bytes; a ~2.5 kB row would take a whole default 4 kB page
_HEADER = struct.Struct("<BBdd")   # deflection coding, time coding, first and last time
_FIXED, _FLOAT = 0, 1      # deflection coding
_EVEN, _LISTED = 0, 1      # time coding


class EvaluationStore:
    """SQLite file of evaluations; one writer (the process running the batch)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.db = sqlite3.connect(str(self.path), isolation_level=None, timeout=30.0)
            self.db.execute(f"PRAGMA page_size={PAGE_SIZE}")   # takes effect in a new file only
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=NORMAL")
            self.format = self._format()
            self.db.executescript(SCHEMA)
        except (OSError, sqlite3.DatabaseError) as exc:
            raise MastswayInputError.of("store", f"{self.path}", f"cannot open the evaluation store ({exc})") from None

    def _format(self) -> int:
        """The file's store format; a new file gets :data:`FORMAT`."""
        version = self.db.execute("PRAGMA user_version").fetchone()[0]
        if version:
            if version > FORMAT:
                raise MastswayInputError(f"--store {self.path}: written by a newer mastsway "
                                         f"(store format {version}; this one reads up to {FORMAT})")
            return version
        has_rows = self.db.execute("SELECT name FROM sqlite_master WHERE type='table' "
                                   "AND name='evaluations'").fetchone()
        if has_rows:
            return FORMAT_RAW
        self.db.execute(f"PRAGMA user_version={FORMAT}")
        return FORMAT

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
        return self.put_many([evaluation]) == 1

    def put_many(self, evaluations: Iterable) -> int:
        """Store evaluations in one transaction (committed on return); the number of
        new rows (a key already there is not overwritten)."""
        rows = [self._row(ev) for ev in evaluations]
        if not rows:
            return 0
        before = self.db.total_changes
        with self.db:             # BEGIN ... COMMIT (rolled back on an error)
            self.db.execute("BEGIN")
            self.db.executemany("INSERT OR IGNORE INTO evaluations VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                                rows)
        return self.db.total_changes - before

    def _row(self, evaluation) -> tuple:
        trace = evaluation.trace
        markers, n, blob = [], 0, None
        if trace is not None:
            markers = list(trace.deflection)
            n = len(trace.time)
            blob = evaluation.encoded if evaluation.encoded is not None and self.format == FORMAT \
                else encode_trace(trace, self.format)
        return (evaluation.key, evaluation.config, json.dumps(evaluation.parameters),
                int(evaluation.ok), evaluation.message, float(evaluation.seconds), time.time(),
                json.dumps(markers), n, blob)

    def get_many(self, keys: Iterable[str]) -> dict:
        """{key: Evaluation} for the keys present (marked ``cached``)."""

        keys = list(dict.fromkeys(keys))
        out = {}
        for i in range(0, len(keys), 500):
            chunk = keys[i:i + 500]
            rows = self.db.execute(
                "SELECT key, config, parameters, ok, message, seconds, markers, n, data "
                f"FROM evaluations WHERE key IN ({','.join('?' * len(chunk))})", chunk)
            for key, config, params, ok, message, seconds, markers, n, data in rows:
                trace = decode_trace(json.loads(markers), n, data, self.format) \
                    if data is not None else None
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


def stored_form(trace: SwayTrace) -> SwayTrace:
    """``trace`` as the store keeps it: deflections rounded to :data:`QUANTUM` mm, an
    evenly spaced time axis exactly ``linspace(first, last, n)`` (a change of ~1e-15 s)."""
    t = np.asarray(trace.time, float)
    if len(t) > 1:
        even = np.linspace(t[0], t[-1], len(t))
        if np.max(np.abs(t - even)) <= 1e-12 * max(1.0, abs(t[-1])):
            t = even
    rounded = {}
    for m, x in trace.deflection.items():
        x = np.asarray(x, float)
        rounded[m] = np.round(x * STEPS_PER_MM) / STEPS_PER_MM if np.all(np.abs(x) < _LIMIT) else x.copy()
    return SwayTrace(t, rounded, source=trace.source, meta=dict(trace.meta))


def encode_trace(trace: SwayTrace, fmt: int = FORMAT) -> bytes:
    """The bytes of a trace in store format ``fmt``; lossless for a :func:`stored_form` trace."""
    t = np.asarray(trace.time, float)
    x = np.vstack([np.asarray(v, float) for v in trace.deflection.values()])
    if fmt == FORMAT_RAW:
        return np.vstack([t, x]).astype("<f8").tobytes()
    even = len(t) > 1 and np.array_equal(t, np.linspace(t[0], t[-1], len(t)))
    fixed = bool(np.all(np.abs(x) < _LIMIT))
    parts = [_HEADER.pack(_FIXED if fixed else _FLOAT, _EVEN if even else _LISTED,
                          float(t[0]) if len(t) else 0.0, float(t[-1]) if len(t) else 0.0)]
    if not even:
        parts.append(t.astype("<f8").tobytes())
    if fixed:
        q = np.round(x * STEPS_PER_MM).astype(np.int64)
        d2 = np.diff(q, n=2, axis=1, prepend=np.zeros((len(q), 2), np.int64)).astype("<i4")
        parts.append(np.frombuffer(d2.tobytes(), np.uint8).reshape(-1, 4).T.tobytes())  # byte planes
    else:
        parts.append(x.astype("<f8").tobytes())
    return zlib.compress(b"".join(parts), 6)


def decode_trace(markers: list[str], n: int, data: bytes, fmt: int = FORMAT) -> SwayTrace:
    """The trace of :func:`encode_trace` (s after release, mm per marker)."""
    k = len(markers)
    if fmt == FORMAT_RAW:
        arr = np.frombuffer(data, dtype="<f8").reshape(k + 1, n)
        return SwayTrace(arr[0].copy(), {m: arr[i + 1].copy() for i, m in enumerate(markers)},
                         source="simulation")
    raw = zlib.decompress(data)
    coding, time_coding, first, last = _HEADER.unpack_from(raw)
    pos = _HEADER.size
    if time_coding == _EVEN:
        t = np.linspace(first, last, n)
    else:
        t = np.frombuffer(raw, "<f8", n, pos).copy()
        pos += 8 * n
    if coding == _FIXED:
        planes = np.frombuffer(raw, np.uint8, 4 * k * n, pos).reshape(4, k * n)
        d2 = planes.T.copy().view("<i4").reshape(k, n).astype(np.int64)
        x = np.cumsum(np.cumsum(d2, axis=1), axis=1) / STEPS_PER_MM
    else:
        x = np.frombuffer(raw, "<f8", k * n, pos).reshape(k, n).copy()
    return SwayTrace(t, {m: x[i] for i, m in enumerate(markers)}, source="simulation")
