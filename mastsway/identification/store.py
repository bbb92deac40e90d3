"""Crash-safe store of evaluated candidates (SQLite, WAL mode).

One row per candidate, keyed by a hash of the configuration and the 8
parameters (:func:`mastsway.identification.evaluation.candidate_key`), written and
committed the moment the candidate comes back from a worker.  A run that is
killed keeps every row committed so far; started again it finds them here and
computes only the rest.  Rows hold the simulated trace (time s, deflection mm
per marker), so that any criterion -- other markers, weights, shift -- can be
recomputed without simulating again, and failures with their reason.

Store format (``PRAGMA user_version``): 3 (this one) is format 2 with each trace
bound to its row: the first 16 bytes of the SHA-256 of the row's key precede the
samples, so a trace moved to another row (whose configuration and parameters
hash to that row's key, as every row's are checked to) is not used.  Format 2 keeps a trace as fixed-point
deflections in steps of :data:`QUANTUM` mm (float32's resolution at the ~80 mm
a mast sways; :func:`stored_form` rounds every evaluation to it, computed or
read back alike, so a resumed run gives the very numbers of an uninterrupted
one), second differences, bytes shuffled, zlib-compressed, and the time as
its first and last value when it is evenly spaced, in 64 kB pages: ~2.6 kB a
candidate instead of 12.3 kB (a 4 kB page per 2.5 kB row and three pages per
float64 row wasted the rest), a 6820-candidate grid in <20 MB.  Formats 1 (user_version 0, raw
float64 rows) and 2 are recognised: such a file is read and extended in its own format.
"""
from __future__ import annotations

import hashlib
import json
import sqlite3
import stat
import struct
import time
import warnings
import zlib
from pathlib import Path
from typing import Iterable

import numpy as np

from mastsway.errors import MastswayInputError, MastswayWarning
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
FORMAT = 3                #: the layout new stores are written in (PRAGMA user_version)
FORMAT_UNBOUND = 2        #: format 3 without the key digest in each trace
FORMAT_RAW = 1            #: the first layout: float64 rows [time; markers], no version mark
STEPS_PER_MM = 100_000    #: stored deflections are whole multiples of 1/STEPS_PER_MM mm
QUANTUM = 1.0 / STEPS_PER_MM   #: mm, their resolution (max rounding error QUANTUM/2)
_LIMIT = QUANTUM * 2.0 ** 28   #: mm (2.7 m); beyond, float64 (second differences fit int32)
PAGE_SIZE = 65536         #: bytes; a ~2.5 kB row would take a whole default 4 kB page
_HEADER = struct.Struct("<BBdd")   # deflection coding, time coding, first and last time
_DIGEST = 16               # bytes of sha256(key) that bind a format-3 trace to its row
_FIXED, _FLOAT = 0, 1      # deflection coding
_EVEN, _LISTED = 0, 1      # time coding
MAX_SAMPLES = 10_000_000  #: the most samples a stored trace may claim (a damaged row claims any number)
MAX_MARKERS = 64
SQLITE_MAGIC = b"SQLite format 3\x00"   #: the first 16 bytes of every SQLite database file
#: what a row that cannot be decoded raises (a damaged or foreign file)
_DAMAGE = (ValueError, TypeError, KeyError, AttributeError, IndexError, OverflowError, RecursionError, zlib.error,
           struct.error)


def check_store_file(path: str | Path) -> None:
    """Refuse a symbolic link at a store's path (a store is opened at its own path only, never
    where a link points), anything but a regular file there, and an existing non-empty file
    that is not an SQLite database; a missing or empty file is a new store."""
    path = Path(path)
    try:
        info = path.lstat()
    except FileNotFoundError:
        return
    except OSError as exc:
        raise MastswayInputError(f"--store {path}: cannot open the evaluation store "
                                 f"({exc.strerror or type(exc).__name__})") from None
    if stat.S_ISLNK(info.st_mode):
        raise MastswayInputError(f"--store {path}: a symbolic link; an evaluation store is opened "
                                 f"at its own path only (give the file it points to, or another --store)")
    if not stat.S_ISREG(info.st_mode):
        raise MastswayInputError(f"--store {path}: not a regular file, so not an evaluation store")
    if info.st_size:
        with open(path, "rb") as fh:
            head = fh.read(len(SQLITE_MAGIC))
        if head != SQLITE_MAGIC:
            raise MastswayInputError(f"--store {path}: not an evaluation store (not an SQLite file); "
                                     f"move it away or give another --store")


class EvaluationStore:
    """SQLite file of evaluations; one writer (the process running the batch)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._stale: set[str] = set()     # keys of damaged rows, replaced when simulated again
        self._check_file()
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.db = sqlite3.connect(str(self.path), isolation_level=None, timeout=30.0)
            self._check_tables()                                # before anything is written
            self.db.execute(f"PRAGMA page_size={PAGE_SIZE}")   # takes effect in a new file only
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=NORMAL")
            self.format = self._format()
            self.db.executescript(SCHEMA)
        except (OSError, sqlite3.DatabaseError) as exc:
            self._close_quietly()
            raise MastswayInputError(f"--store {self.path}: cannot open the evaluation store ({exc})") from None
        except MastswayInputError:
            self._close_quietly()
            raise

    def _close_quietly(self) -> None:
        db = getattr(self, "db", None)
        if db is not None:
            db.close()

    def _check_file(self) -> None:
        check_store_file(self.path)

    def _check_tables(self) -> None:
        """Refuse an SQLite database of something else (tables, none of them ``evaluations``)."""
        tables = {r[0] for r in self.db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if tables and "evaluations" not in tables:
            raise MastswayInputError(f"--store {self.path}: an SQLite file that is not an evaluation store "
                                     f"(no evaluations table); move it away or give another --store")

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
        try:
            self.db.execute("INSERT OR IGNORE INTO configs VALUES (?, ?)",
                            (fingerprint, json.dumps(description, sort_keys=True)))
        except sqlite3.DatabaseError as exc:
            raise self._damaged(exc) from None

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
        stale = [r for r in rows if r[0] in self._stale]
        fresh = [r for r in rows if r[0] not in self._stale]
        before = self.db.total_changes
        try:
            with self.db:             # BEGIN ... COMMIT (rolled back on an error)
                self.db.execute("BEGIN")
                self.db.executemany("INSERT OR IGNORE INTO evaluations VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                                    fresh)
                self.db.executemany("INSERT OR REPLACE INTO evaluations VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                                    stale)
        except sqlite3.DatabaseError as exc:
            raise self._damaged(exc) from None
        self._stale.difference_update(r[0] for r in stale)
        return self.db.total_changes - before

    def _damaged(self, exc: Exception) -> MastswayInputError:
        return MastswayInputError(f"--store {self.path}: the evaluation store is damaged ({exc}); "
                                  f"move it away or give another --store")

    def _row(self, evaluation) -> tuple:
        trace = evaluation.trace
        markers, n, blob = [], 0, None
        if trace is not None:
            markers = list(trace.deflection)
            n = len(trace.time)
            blob = evaluation.encoded if evaluation.encoded is not None and self.format == FORMAT \
                else encode_trace(trace, self.format, evaluation.key)
        return (evaluation.key, evaluation.config, json.dumps(evaluation.parameters),
                int(evaluation.ok), evaluation.message, float(evaluation.seconds), time.time(),
                json.dumps(markers), n, blob)

    def get_many(self, keys: Iterable[str]) -> dict:
        """{key: Evaluation} for the keys present (marked ``cached``)."""

        keys = list(dict.fromkeys(keys))
        out, damaged = {}, []
        for i in range(0, len(keys), 500):
            chunk = keys[i:i + 500]
            try:
                rows = self.db.execute(
                    "SELECT key, config, parameters, ok, message, seconds, markers, n, data "
                    f"FROM evaluations WHERE key IN ({','.join('?' * len(chunk))})", chunk).fetchall()
            except sqlite3.DatabaseError as exc:
                raise self._damaged(exc) from None
            for row in rows:
                try:
                    out[row[0]] = self._evaluation(row, Evaluation)
                except (*_DAMAGE, MastswayInputError):
                    damaged.append(row[0])
        if damaged:
            self._stale.update(damaged)
            warnings.warn(f"{self.path}: {len(damaged)} stored evaluation(s) are damaged or do not belong "
                          f"to their key; they are simulated again and replaced", MastswayWarning, stacklevel=2)
        return out

    def _evaluation(self, row, evaluation_type):
        """The Evaluation of a stored row, checked against its key (the hash of its configuration and
        parameters: a row whose fields were altered or swapped is not used); raises one of _DAMAGE."""
        from mastsway.identification.evaluation import candidate_key

        key, config, params, ok, message, seconds, markers, n, data = row
        params = json.loads(params)
        if not (isinstance(config, str) and isinstance(params, dict)
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in params.values())):
            raise ValueError("fields of the wrong type")
        if candidate_key(config, params) != key:
            raise ValueError("the row does not belong to its key")
        trace = None
        if data is not None:
            markers = json.loads(markers)
            if not (isinstance(markers, list) and all(isinstance(m, str) for m in markers)
                    and isinstance(data, bytes)):
                raise ValueError("fields of the wrong type")
            trace = decode_trace(markers, n, data, self.format, key)
        if not isinstance(message, str) or not isinstance(seconds, (int, float)):
            raise ValueError("fields of the wrong type")
        return evaluation_type(key, config, params, bool(ok), message, trace, float(seconds), cached=True)

    def count(self, config: str | None = None) -> int:
        """Rows stored (for one configuration fingerprint, or all)."""
        try:
            if config is None:
                return self.db.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0]
            return self.db.execute("SELECT COUNT(*) FROM evaluations WHERE config = ?",
                                   (config,)).fetchone()[0]
        except sqlite3.DatabaseError as exc:
            raise self._damaged(exc) from None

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


def key_digest(key: str) -> bytes:
    """The bytes that bind a format-3 trace to the row ``key``."""
    return hashlib.sha256(key.encode()).digest()[:_DIGEST]


def encode_trace(trace: SwayTrace, fmt: int = FORMAT, key: str = "") -> bytes:
    """The bytes of a trace in store format ``fmt`` for the row ``key``; lossless for a
    :func:`stored_form` trace."""
    t = np.asarray(trace.time, float)
    x = np.vstack([np.asarray(v, float) for v in trace.deflection.values()])
    if fmt == FORMAT_RAW:
        return np.vstack([t, x]).astype("<f8").tobytes()
    even = len(t) > 1 and np.array_equal(t, np.linspace(t[0], t[-1], len(t)))
    fixed = bool(np.all(np.abs(x) < _LIMIT))
    parts = [_HEADER.pack(_FIXED if fixed else _FLOAT, _EVEN if even else _LISTED,
                          float(t[0]) if len(t) else 0.0, float(t[-1]) if len(t) else 0.0)]
    if fmt >= FORMAT:
        parts.append(key_digest(key))
    if not even:
        parts.append(t.astype("<f8").tobytes())
    if fixed:
        q = np.round(x * STEPS_PER_MM).astype(np.int64)
        d2 = np.diff(q, n=2, axis=1, prepend=np.zeros((len(q), 2), np.int64)).astype("<i4")
        parts.append(np.frombuffer(d2.tobytes(), np.uint8).reshape(-1, 4).T.tobytes())  # byte planes
    else:
        parts.append(x.astype("<f8").tobytes())
    return zlib.compress(b"".join(parts), 6)


def decode_trace(markers: list[str], n: int, data: bytes, fmt: int = FORMAT, key: str | None = None) -> SwayTrace:
    """The trace of :func:`encode_trace` (s after release, mm per marker); ValueError (or
    ``zlib.error``, ``struct.error``) for bytes that do not hold ``n`` samples of ``markers``,
    or (format 3, ``key`` given) that were encoded for another row."""
    k = len(markers)
    if not (isinstance(n, int) and 0 <= n <= MAX_SAMPLES and 0 < k <= MAX_MARKERS):
        raise ValueError(f"{k} markers x {n} samples: not a stored trace")
    if fmt == FORMAT_RAW:
        arr = np.frombuffer(data, dtype="<f8").reshape(k + 1, n)
        return SwayTrace(arr[0].copy(), {m: arr[i + 1].copy() for i, m in enumerate(markers)},
                         source="simulation")
    most = _HEADER.size + _DIGEST + 8 * n * (k + 1)   # the largest encoding of n samples of k markers
    inflate = zlib.decompressobj()
    raw = inflate.decompress(data, most + 1)
    if inflate.unconsumed_tail or not inflate.eof:
        raise ValueError("the compressed trace is longer than its samples")
    coding, time_coding, first, last = _HEADER.unpack_from(raw)
    pos = _HEADER.size
    if fmt >= FORMAT:
        if key is not None and raw[pos:pos + _DIGEST] != key_digest(key):
            raise ValueError("the trace was stored for another row")
        pos += _DIGEST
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
    if pos + (4 * k * n if coding == _FIXED else 8 * k * n) != len(raw) or coding not in (_FIXED, _FLOAT):
        raise ValueError("the trace's bytes do not match its samples")
    return SwayTrace(t, {m: x[i] for i, m in enumerate(markers)}, source="simulation")
