"""Batch evaluation: many parameter sets, one configuration (height, load).

:class:`SimConfig` is the small picklable description a worker turns into a
:class:`~mastsway.simulation.sway_test.SwayTest` (built once per process and
kept: the shared fork raise and the numba data live in it).
:func:`evaluate_one` simulates one candidate there -- a pure function of
(config, parameters), so other executors (Dask, issue 5) can call it too.
:class:`BatchEvaluator` keeps a pool of worker processes (``fork``, warmed in
the parent first so that children inherit the compiled kernels and the raise),
skips what the :class:`~mastsway.identification.store.EvaluationStore` already
has, stores every result the moment it arrives and never lets one candidate
stop the batch: a candidate whose simulation fails is returned as failed with
the reason.
"""
from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import sys
import time
from collections import OrderedDict, deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Iterable, Iterator, Mapping, Sequence

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.model.loader import PARAMETER_NAMES, MastModel, load_model
from mastsway.model.parameters import Parameters
from mastsway.trace import SwayTrace

STORE_FORMAT = 1          #: bump when the layout of stored rows changes
SIMULATOR_PACKAGES = ("model", "physics", "solvers", "simulation")  #: their source is in the key
PERSISTENT_FAILURES = (MastswayInputError, ArithmeticError, np.linalg.LinAlgError)
_TESTS: dict = {}         #: process-local SwayTest per configuration fingerprint
PROGRESS_MIN = 16         #: smaller batches (a Jacobian, a CMA-ES generation) get no bar


@dataclass(frozen=True)
class SimConfig:
    """What a worker needs to simulate candidates: the model (file path or None
    for the built-in mast, plus ``--set`` strings), fork height (mm), load (kg)
    and the seconds simulated after release."""

    height: float
    load: float
    duration: float
    model_file: str | None = None
    sets: tuple[str, ...] = ()

    def model(self) -> MastModel:
        return load_model(self.model_file, list(self.sets))

    @cached_property
    def fingerprint(self) -> str:
        """Hash of everything a simulation depends on besides the 8 parameters: the
        model's content (after ``--set``), height, load, duration and the
        simulator's source code (so that a changed kernel never reuses old rows)."""
        model = self.model()
        payload = json.dumps({"model": model.data, "height": float(self.height),
                              "load": float(self.load), "duration": float(self.duration),
                              "format": STORE_FORMAT, "code": simulator_version()},
                             sort_keys=True, default=repr)
        return hashlib.sha256(payload.encode()).hexdigest()[:24]

    def describe(self) -> dict:
        return {"height": self.height, "load": self.load, "duration": self.duration,
                "model_file": self.model_file, "sets": list(self.sets)}


@lru_cache(maxsize=1)
def simulator_version() -> str:
    """Hash of the source of the packages a sway simulation runs through."""
    import mastsway

    root = Path(mastsway.__file__).parent
    digest = hashlib.sha256()
    for pkg in SIMULATOR_PACKAGES:
        for path in sorted((root / pkg).glob("*.py")):
            digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:16]


@dataclass
class Evaluation:
    """One candidate: its key, configuration fingerprint, the 8 parameters (file
    units), whether the simulation succeeded (else ``message`` says why), the
    simulated trace (s after release, mm), the seconds it took, and whether it
    came from the store.  ``transient`` failures (a worker process died, an
    error that is not numerical) are not stored, so a rerun tries them again."""

    key: str
    config: str
    parameters: dict[str, float]
    ok: bool
    message: str = ""
    trace: SwayTrace | None = None
    seconds: float = 0.0
    cached: bool = False
    transient: bool = False


def to_parameters(values: Mapping[str, float] | Parameters) -> Parameters:
    """A :class:`Parameters` from a full 8-name dict (or itself)."""
    if isinstance(values, Parameters):
        return values
    missing = [n for n in PARAMETER_NAMES if n not in values]
    unknown = [n for n in values if n not in PARAMETER_NAMES]
    if missing or unknown:
        raise MastswayInputError(f"candidate {dict(values)}: "
                                 + (f"missing {missing[0]!r}" if missing else f"unknown parameter {unknown[0]!r}"))
    return Parameters(tuple(float(values[f"kappa{i}"]) for i in range(1, 5)),
                      tuple(float(values[f"c{i}"]) for i in range(1, 5)))


def calibrated(config: SimConfig, parameters: Mapping[str, float] | Parameters) -> SimConfig:
    """``config`` with ``[solver].fit_rtol`` set to the loosest tolerance (from the model's
    ``fit_rtol`` down) whose sway at ``parameters`` is within ``[solver].fit_accuracy`` mm of a
    ten times tighter run (:meth:`SwayTest.calibrate`).  Run once, in the process that starts
    a search: the workers then all integrate at the same, written-down tolerance."""
    from mastsway.model.system import build_system
    from mastsway.simulation.sway_test import SwayTest

    model = config.model()
    test = SwayTest(build_system(model, config.height, config.load))
    rtol = test.calibrate(to_parameters(parameters), model.data["solver"]["fit_accuracy"],
                          config.duration)
    return SimConfig(config.height, config.load, config.duration, config.model_file,
                     (*config.sets, f"solver.fit_rtol={rtol!r}"))


def candidate_key(fingerprint: str, parameters: Mapping[str, float]) -> str:
    """Store key: hash of the configuration fingerprint and the exact 8 floats."""
    text = fingerprint + "|" + ";".join(f"{n}={float(parameters[n])!r}" for n in PARAMETER_NAMES)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def sway_test(config: SimConfig):
    """The process's :class:`SwayTest` for ``config`` (built on first use)."""
    test = _TESTS.get(config.fingerprint)
    if test is None:
        from mastsway.model.system import build_system
        from mastsway.simulation.sway_test import SwayTest

        test = SwayTest(build_system(config.model(), config.height, config.load))
        _TESTS[config.fingerprint] = test
    return test


def evaluate_one(config: SimConfig, parameters: Mapping[str, float], key: str | None = None) -> Evaluation:
    """Simulate one candidate (file units) for ``config.duration`` s after release.
    Any failure of the simulation becomes a failed :class:`Evaluation` with the reason."""
    params = {n: float(parameters[n]) for n in PARAMETER_NAMES}
    key = key or candidate_key(config.fingerprint, params)
    start = time.perf_counter()
    try:
        trace = sway_test(config).run(to_parameters(params), duration=config.duration)
        bad = [m for m, v in trace.deflection.items() if not np.all(np.isfinite(v))]
        if bad:
            raise FloatingPointError(f"non-finite deflection of {bad[0]}")
        trace.meta = {}
    except MastswayInputError as exc:   # no equilibrium, integration failed
        return Evaluation(key, config.fingerprint, params, False, str(exc), None,
                          time.perf_counter() - start)
    except Exception as exc:  # noqa: BLE001 - one candidate must not stop the batch
        # numerical failures are results (stored); anything else may be a passing
        # fault of the code or the machine: reported, not stored, tried again next run
        return Evaluation(key, config.fingerprint, params, False, f"{type(exc).__name__}: {exc}",
                          None, time.perf_counter() - start,
                          transient=not isinstance(exc, PERSISTENT_FAILURES))
    return Evaluation(key, config.fingerprint, params, True, "", trace,
                      time.perf_counter() - start)


def _init_worker(config: SimConfig) -> None:
    """Pool initializer: the worker ends when its parent dies (:mod:`mastsway.lifeline`), and
    has its SwayTest (inherited by fork when the parent warmed it)."""
    from mastsway.lifeline import exit_with_parent

    exit_with_parent()
    sway_test(config)


def warm_up(config: SimConfig, parameters: Mapping[str, float]) -> None:
    """Build this process's SwayTest and run the raise and a few steps once, so
    that forked workers start with compiled kernels and the shared raise."""
    try:
        sway_test(config).run(to_parameters(parameters), duration=2.0 / 60.0)
    except Exception:  # noqa: BLE001 - the candidate itself will report it
        pass


class BatchEvaluator:
    """Evaluate candidates of one :class:`SimConfig` with a persistent pool.

    ``store``: an :class:`EvaluationStore` (or None); ``workers``: processes (<= 1
    evaluates in this process); ``scheduler``: run on Dask distributed instead
    ("local" for a local cluster, or ``tcp://HOST:PORT``; see
    :mod:`mastsway.identification.dask_backend`); ``progress``: show a progress bar with ETA.
    Counters: ``requested`` (distinct keys asked for), ``computed`` (simulated in
    this session), ``cached`` (found in the store), ``failed`` (distinct failed keys).
    """

    def __init__(self, config: SimConfig, store=None, workers: int = 2, progress: bool = False,
                 memo_size: int = 512, scheduler: str | None = None):
        self.config = config
        self.scheduler = scheduler
        self._dask = None
        self.store = store
        self.workers = int(workers)
        self.progress = progress
        self.requested: set[str] = set()
        self.cached_keys: set[str] = set()
        self.failed_keys: set[str] = set()
        self.computed = 0
        self._memo: OrderedDict[str, Evaluation] = OrderedDict()
        self._memo_size = memo_size
        self._executor: ProcessPoolExecutor | None = None
        if store is not None:
            store.add_config(config.fingerprint, config.describe())

    # ------------------------------------------------------------ public --
    @property
    def evaluations(self) -> int:
        """Distinct candidates asked for so far (computed or from the store)."""
        return len(self.requested)

    @property
    def cached(self) -> int:
        return len(self.cached_keys)

    @property
    def failed(self) -> int:
        return len(self.failed_keys)

    def evaluate(self, candidates: Iterable[Mapping[str, float] | Parameters],
                 desc: str = "simulating", bar=None) -> list[Evaluation]:
        """Evaluations of ``candidates`` in their order (repeats computed once).
        ``bar``: a tqdm bar to advance per candidate (else one is made when
        ``progress`` is on)."""
        params = [self._full(c) for c in candidates]
        keys = [candidate_key(self.config.fingerprint, p) for p in params]
        found = {k: self._memo[k] for k in keys if k in self._memo}
        first_time = [k for k in dict.fromkeys(keys) if k not in self.requested]
        self.requested.update(keys)
        if self.store is not None:
            fetched = self.store.get_many(k for k in dict.fromkeys(keys) if k not in found)
            self.cached_keys.update(k for k in fetched if k in first_time)
            found.update(fetched)
        todo = [(k, p) for k, p in dict(zip(keys, params)).items() if k not in found]
        if bar is not None:
            bar.update(len(params) - len(todo))
        for ev in self._compute(todo, desc, len(found), bar):
            found[ev.key] = ev
        for k in dict.fromkeys(keys):
            self._remember(found[k])
            if not found[k].ok:
                self.failed_keys.add(k)
        return [found[k] for k in keys]

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None
        if self._dask is not None:
            self._dask.close()
            self._dask = None

    def __enter__(self) -> "BatchEvaluator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ----------------------------------------------------------- private --
    @staticmethod
    def _full(candidate) -> dict[str, float]:
        values = candidate.as_dict() if isinstance(candidate, Parameters) else candidate
        to_parameters(values)  # validates the names
        return {n: float(values[n]) for n in PARAMETER_NAMES}

    def _remember(self, ev: Evaluation) -> None:
        self._memo[ev.key] = ev
        self._memo.move_to_end(ev.key)
        while len(self._memo) > self._memo_size:
            self._memo.popitem(last=False)

    def _compute(self, todo: list[tuple[str, dict]], desc: str, n_cached: int,
                 outer=None) -> Iterator[Evaluation]:
        if not todo:
            return
        from tqdm import tqdm

        bar = outer if outer is not None else tqdm(
            total=len(todo), desc=desc, unit="sim", file=sys.stderr, smoothing=0.05,
            disable=not self.progress or len(todo) < PROGRESS_MIN, dynamic_ncols=True)
        if n_cached and outer is None:
            bar.set_postfix_str(f"{n_cached} from store")
        if self.scheduler is not None:
            source = self._on_dask(todo)
        else:
            source = self._serial(todo) if self.workers <= 1 else self._parallel(todo)
        try:
            for ev in source:
                if self.store is not None and not ev.transient:
                    self.store.put(ev)
                self.computed += 1
                bar.update(1)
                yield ev
        finally:
            if outer is None:
                bar.close()

    def _on_dask(self, todo):
        if self._dask is None:
            from mastsway.identification.dask_backend import DaskEvaluations

            self._dask = DaskEvaluations(None if self.scheduler == "local" else self.scheduler)
        return self._dask(self.config, todo)

    def _serial(self, todo):
        for key, p in todo:
            yield evaluate_one(self.config, p, key)

    def _pool(self) -> ProcessPoolExecutor:
        if self._executor is None:
            ctx = multiprocessing.get_context("fork" if os.name == "posix" else "spawn")
            self._executor = ProcessPoolExecutor(self.workers, mp_context=ctx,
                                                 initializer=_init_worker, initargs=(self.config,))
        return self._executor

    def _parallel(self, todo):
        """Results as they complete; at most 4 per worker in flight.  If a worker
        dies, the candidates that were in flight are retried one at a time in a
        new pool, so only the one that kills its worker is reported failed."""
        if self._executor is None:
            warm_up(self.config, todo[0][1])
        queue, retry, pending = deque(todo), deque(), {}
        try:
            while queue or retry or pending:
                pool = self._pool()
                while retry and not pending:
                    item = retry.popleft()
                    pending[pool.submit(evaluate_one, self.config, item[1], item[0])] = (item, True)
                while queue and not retry and len(pending) < 4 * self.workers:
                    item = queue.popleft()
                    pending[pool.submit(evaluate_one, self.config, item[1], item[0])] = (item, False)
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                broken = False
                for fut in done:
                    (key, p), retried = pending.pop(fut)
                    try:
                        yield fut.result()
                    except BrokenProcessPool as exc:
                        broken = True
                        if retried:
                            yield Evaluation(key, self.config.fingerprint, p, False,
                                             f"worker process died ({exc})", transient=True)
                        else:
                            retry.append((key, p))
                if broken:
                    for fut, (item, retried) in pending.items():
                        retry.append(item)
                    pending.clear()
                    self._executor.shutdown(wait=False, cancel_futures=True)
                    self._executor = None
        except BaseException:
            if self._executor is not None:
                self._executor.shutdown(wait=False, cancel_futures=True)
                self._executor = None
            raise


def evaluate_batch(config: SimConfig, candidates: Sequence[Mapping[str, float] | Parameters],
                   store=None, workers: int = 2, progress: bool = False) -> list[Evaluation]:
    """Simulate ``candidates`` (8-parameter dicts, file units) for one
    configuration with ``workers`` processes; results in order, failures included."""
    with BatchEvaluator(config, store, workers, progress) as evaluator:
        return evaluator.evaluate(candidates)
