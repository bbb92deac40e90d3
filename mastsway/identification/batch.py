"""Batch evaluation: many parameter sets, one configuration (height, load).

:class:`SimConfig` is the small picklable description a worker turns into a
:class:`~mastsway.simulation.checkpoint.SwayCheckpoint` (built once per process and
kept: the shared fork raise and the numba data live in it).
:func:`evaluate_one` simulates one candidate there -- a pure function of
(config, parameters), so other executors (Dask, issue 5) can call it too.
:class:`BatchEvaluator` keeps a pool of worker processes (``fork``, warmed in
the parent first so that children inherit the compiled kernels and the raise),
skips what the :class:`~mastsway.identification.store.EvaluationStore` already
has, stores every result the moment it arrives and never lets one candidate
stop the batch: a candidate whose simulation fails is returned as failed with
the reason.  Candidates travel to the workers in tasks of up to
:data:`TASK_SIZE` (one pickle round trip and one store transaction each);
:meth:`BatchEvaluator.stream` feeds a grid of any length through the pool
without letting it run dry between blocks (a resumed grid's stored rows are read
and scored while the workers compute the rest).
"""
from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import sys
import time
import warnings
from collections import Counter, OrderedDict, deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Iterable, Iterator, Mapping, Sequence

import numpy as np

from mastsway.case import Case, SolverSettings
from mastsway.errors import MastswayInputError, MastswaySolverError, MastswayWarning
from mastsway.model.loader import MastModel
from mastsway.identification.evaluation import Evaluation, candidate_key
from mastsway.identification.store import encode_trace, stored_form
from mastsway.model.parameters import Parameters, names_of
from mastsway.trace import SwayTrace

STORE_FORMAT = 2          #: bump when what a stored row means changes (2: traces at store.QUANTUM)
SIMULATOR_PACKAGES = ("model", "physics", "solvers", "simulation")  #: their source is in the key
PERSISTENT_FAILURES = (MastswaySolverError, ArithmeticError, np.linalg.LinAlgError)
_CHECKPOINTS: dict = {}         #: process-local SwayCheckpoint per configuration (SimConfig.simulator_key)
PROGRESS_MIN = 16         #: smaller batches (a Jacobian, a CMA-ES generation) get no bar
TASK_SIZE = 16            #: candidates per pool task (~80 ms of work: the round trip is amortised)
TASKS_IN_FLIGHT = 3       #: tasks per worker submitted ahead (work for the pool while the caller scores)


@dataclass(frozen=True)
class SimConfig:
    """What a worker needs to simulate candidates, small to pickle: the
    :class:`~mastsway.case.Case` of the model (file path or None for the built-in mast,
    plus ``--set`` strings) at fork height (mm) and load (kg), the seconds simulated
    after release, and the solver settings (None: the model's; a calibration's,
    :func:`calibrated`)."""

    height: float
    load: float
    duration: float
    model_file: str | None = None
    sets: tuple[str, ...] = ()
    solver: SolverSettings | None = None

    def case(self) -> Case:
        """The case (built and checked here; its solver warnings are the caller's, not each worker's)."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MastswayWarning)
            case = Case.from_files(self.model_file, height=self.height, load=self.load, sets=self.sets,
                                   sway_seconds=self.duration)
        return case if self.solver is None or self.solver == case.solver else case.with_solver(self.solver)

    def model(self) -> MastModel:
        """The model with ``sets`` and the solver settings applied."""
        return self.case().model()

    def as_sets(self) -> tuple[str, ...]:
        """``sets`` and the solver settings as ``--set`` strings (what a result records)."""
        if self.solver is None:
            return tuple(self.sets)
        return (*self.sets, *self.solver.changes(replace(self, solver=None).case().solver))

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

    @cached_property
    def simulator_key(self) -> str:
        """:attr:`fingerprint` without the duration: configurations that differ only in how
        long they simulate share one :class:`SwayCheckpoint` (its raise) in a process."""
        return replace(self, duration=0.0).fingerprint

    def describe(self) -> dict:
        return {"height": self.height, "load": self.load, "duration": self.duration,
                "model_file": self.model_file, "sets": list(self.as_sets())}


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


def to_parameters(values: Mapping[str, float] | Parameters) -> Parameters:
    """A :class:`Parameters` from a complete dict kappa1..N, c1..N (or itself)."""
    return values if isinstance(values, Parameters) else Parameters.of(values)


def calibrated(config: SimConfig, parameters: Mapping[str, float] | Parameters) -> SimConfig:
    """``config`` with ``[solver].fit_method`` and ``fit_rtol`` set to the integrator and the
    loosest tolerance (from the model's ``fit_rtol`` down) whose sway at ``parameters`` is within
    ``[solver].fit_accuracy`` mm of an rtol 1e-8 integration, at the fewest right-hand sides
    (:meth:`SwayCheckpoint.calibrate`).  Run once, in the process that starts a search: the workers
    then all integrate with the same, written-down integrator and tolerance."""
    from mastsway.simulation.checkpoint import SwayCheckpoint

    case = config.case()
    test = SwayCheckpoint(case.system())
    rtol = test.calibrate(to_parameters(parameters), case.solver.fit_accuracy, config.duration)
    return replace(config, solver=case.solver.calibrated(test.method, float(rtol)))


def reference_sway(config: SimConfig, parameters: Mapping[str, float] | Parameters) -> SwayTrace:
    """The sway at ``parameters`` (file units) for ``config.duration`` s, integrated by the
    reference integration (:meth:`SwayCheckpoint.reference`, rtol 1e-8) on this process's shared
    raise: one tight simulation (0.06-0.16 s at 11 m)."""
    return checkpoint_for(config).reference(to_parameters(parameters), duration=config.duration)


def checkpoint_for(config: SimConfig):
    """The process's :class:`SwayCheckpoint` for ``config`` (built on first use)."""
    checkpoint = _CHECKPOINTS.get(config.simulator_key)
    if checkpoint is None:
        from mastsway.simulation.checkpoint import SwayCheckpoint

        checkpoint = SwayCheckpoint(config.case().system())
        _CHECKPOINTS[config.simulator_key] = checkpoint
    return checkpoint


def evaluate_one(config: SimConfig, parameters: Mapping[str, float], key: str | None = None) -> Evaluation:
    """Simulate one candidate (file units) for ``config.duration`` s after release.
    Any failure of the simulation becomes a failed :class:`Evaluation` with the reason."""
    params = {n: float(parameters[n]) for n in names_of(parameters)}
    key = key or candidate_key(config.fingerprint, params)
    start = time.perf_counter()
    try:
        trace = checkpoint_for(config).run(to_parameters(params), duration=config.duration)
        bad = [m for m, v in trace.deflection.items() if not np.all(np.isfinite(v))]
        if bad:
            raise FloatingPointError(f"non-finite deflection of {bad[0]}")
        trace.meta = {}
        trace = stored_form(trace)        # what the store keeps: a resumed run sees the same numbers
    except MastswaySolverError as exc:   # no equilibrium, integration failed: a result
        return Evaluation(key, config.fingerprint, params, False, str(exc), None,
                          time.perf_counter() - start)
    except MastswayInputError:           # bad input fails every candidate alike: the caller's error
        raise
    except Exception as exc:  # noqa: BLE001 - one candidate must not stop the batch
        # numerical failures are results (stored); anything else may be a passing
        # fault of the code or the machine: reported, not stored, tried again next run
        return Evaluation(key, config.fingerprint, params, False, f"{type(exc).__name__}: {exc}",
                          None, time.perf_counter() - start,
                          transient=not isinstance(exc, PERSISTENT_FAILURES))
    return Evaluation(key, config.fingerprint, params, True, "", trace,
                      time.perf_counter() - start, encoded=encode_trace(trace, key=key))


def evaluate_chunk(config: SimConfig, items: Sequence[tuple[str, dict]]) -> list[Evaluation]:
    """Evaluations of (store key, 8 parameters in file units) pairs, in this process:
    one task of a worker pool or a Dask worker."""
    return [evaluate_one(config, parameters, key) for key, parameters in items]


def _init_worker(config: SimConfig) -> None:
    """Pool initializer: the worker ends when its parent dies (:mod:`mastsway.runtime.lifeline`), and
    has its SwayCheckpoint (inherited by fork when the parent warmed it)."""
    from mastsway.runtime.lifeline import exit_with_parent

    exit_with_parent()
    checkpoint_for(config)


def warm_up(config: SimConfig, parameters: Mapping[str, float]) -> None:
    """Build this process's SwayCheckpoint and run the raise and a few steps once, so
    that forked workers start with compiled kernels and the shared raise."""
    try:
        checkpoint_for(config).run(to_parameters(parameters), duration=2.0 / 60.0)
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
        self.store = store
        self.workers = int(workers)
        self.progress = progress
        self.requested: set[str] = set()
        self.cached_keys: set[str] = set()
        self.failed_keys: set[str] = set()
        self.computed = 0
        self._memo: OrderedDict[str, Evaluation] = OrderedDict()
        self._memo_size = memo_size
        self._workers = _Workers()
        self._owns_workers = True
        if store is not None:
            store.add_config(config.fingerprint, config.describe())
        # computed here, once: every task's pickled copy of the configuration carries both (a
        # worker would otherwise load the model and hash it again per task, ~2.5 ms)
        _ = (config.fingerprint, config.simulator_key)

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
        keys, found, todo = self._look_up(params, bar)
        for ev in self._compute(todo, desc, len(found), bar):
            found[ev.key] = ev
        return self._hand_out(keys, found)

    def stream(self, candidates: Iterable[Mapping[str, float] | Parameters], bar=None,
               block: int = 512) -> Iterator[Evaluation]:
        """Evaluations of ``candidates`` (an iterable of any length) in their order, one
        at a time.  The store is asked ``block`` candidates at a time, and the next
        block's simulations are queued before this block's results are handed out, so
        the workers never wait while the caller computes J or reads the store."""
        blocks = _blocks((self._full(c) for c in candidates), block)
        if self.scheduler is not None or self.workers <= 1:
            for params in blocks:
                yield from self.evaluate(params, bar=bar)
            return
        queue: deque = deque()
        engine = None
        results: dict[str, Evaluation] = {}     # arrived, not yet handed out
        in_flight: set[str] = set()              # queued or being simulated
        ahead: deque = deque()                   # keys of the blocks prepared

        def prepare(params) -> None:
            keys, found, todo = self._look_up(params, bar, skip=in_flight)
            results.update(found)
            queue.extend(todo)
            in_flight.update(k for k, _ in todo)
            ahead.append(keys)

        try:
            for params in blocks:
                prepare(params)
                if len(ahead) > 1:
                    engine = yield from self._drain(ahead, results, in_flight, queue, engine, bar)
            while ahead:
                engine = yield from self._drain(ahead, results, in_flight, queue, engine, bar)
        except BaseException:
            if engine is not None:
                engine.close()        # shuts the pool down: what was in flight is not waited for
            raise
        for evs in engine or ():     # nothing is left in flight: this ends the engine, pool kept
            self._finish(evs, bar)

    def _drain(self, ahead: deque, results: dict, in_flight: set, queue: deque, engine, bar):
        """Hand out the evaluations of the first block of ``ahead`` in order, each as soon
        as it is there (a generator delegate of :meth:`stream`), pulling results from the
        pool ``engine`` (restarted when it ran dry) as needed; returns the engine."""
        keys = ahead.popleft()
        left = Counter(keys)
        later = set().union(*ahead) if ahead else set()
        for k in keys:
            while k not in results:
                if engine is None:
                    if not queue:
                        raise RuntimeError(f"BatchEvaluator.stream: candidate {k} was never queued")
                    engine = self._parallel(queue)
                try:
                    evs = next(engine)
                except StopIteration:
                    engine = None
                    continue
                for ev in self._finish(evs, bar):
                    in_flight.discard(ev.key)
                    results[ev.key] = ev
            ev = self._hand_out([k], results)[0]
            left[k] -= 1
            if not left[k] and k not in later:
                del results[k]
            yield ev
        return engine

    def _look_up(self, params: list[dict], bar, skip=()):
        """(keys, {key: Evaluation} found in the memo or store, [(key, params)] to simulate)
        for full parameter dicts; ``skip``: keys already on their way (not simulated again)."""
        keys = [candidate_key(self.config.fingerprint, p) for p in params]
        found = {k: self._memo[k] for k in keys if k in self._memo}
        first_time = [k for k in dict.fromkeys(keys) if k not in self.requested]
        self.requested.update(keys)
        if self.store is not None:
            fetched = self.store.get_many(k for k in dict.fromkeys(keys) if k not in found)
            self.cached_keys.update(k for k in fetched if k in first_time)
            found.update(fetched)
        todo = [(k, p) for k, p in dict(zip(keys, params)).items() if k not in found and k not in skip]
        if bar is not None:
            bar.update(len(params) - len(todo))
        return keys, found, todo

    def _hand_out(self, keys: list[str], found: Mapping[str, Evaluation]) -> list[Evaluation]:
        for k in dict.fromkeys(keys):
            self._remember(found[k])
            if not found[k].ok:
                self.failed_keys.add(k)
        return [found[k] for k in keys]

    def for_duration(self, duration: float) -> "BatchEvaluator":
        """An evaluator of this configuration simulated for ``duration`` s after release
        instead, on this one's workers (process pool or Dask client) and store, with its own
        counters: the screening of a grid (:func:`~mastsway.identification.search.evaluate_grid`).
        Closing it leaves the workers to this one."""
        other = BatchEvaluator(replace(self.config, duration=float(duration)), self.store, self.workers,
                               self.progress, self._memo_size, self.scheduler)
        other._workers, other._owns_workers = self._workers, False
        return other

    def close(self) -> None:
        if not self._owns_workers:
            return
        if self._workers.executor is not None:
            self._workers.executor.shutdown(wait=True, cancel_futures=True)
            self._workers.executor = None
        if self._workers.dask is not None:
            self._workers.dask.close()
            self._workers.dask = None

    def __enter__(self) -> "BatchEvaluator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ----------------------------------------------------------- private --
    @staticmethod
    def _full(candidate) -> dict[str, float]:
        values = candidate.as_dict() if isinstance(candidate, Parameters) else candidate
        return {n: float(values[n]) for n in names_of(values)}   # validates the names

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
            source = self._serial(todo) if self.workers <= 1 else self._parallel(deque(todo))
        try:
            for evs in source:
                yield from self._finish(evs, bar)
        finally:
            if outer is None:
                bar.close()

    def _finish(self, evs: list[Evaluation], bar=None) -> list[Evaluation]:
        """Store the evaluations one task computed (in one transaction; transient
        failures are not stored) and count them."""
        if self.store is not None:
            self.store.put_many(ev for ev in evs if not ev.transient)
        self.computed += len(evs)
        if bar is not None:
            bar.update(len(evs))
        return evs

    def _on_dask(self, todo):
        if self._workers.dask is None:
            from mastsway.identification.dask_backend import DaskEvaluations

            self._workers.dask = DaskEvaluations(None if self.scheduler == "local" else self.scheduler)
        return self._workers.dask(evaluate_chunk, self.config, todo)

    def _serial(self, todo):
        for key, p in todo:
            yield [evaluate_one(self.config, p, key)]

    def _pool(self) -> ProcessPoolExecutor:
        if self._workers.executor is None:
            ctx = multiprocessing.get_context("fork" if os.name == "posix" else "spawn")
            self._workers.executor = ProcessPoolExecutor(self.workers, mp_context=ctx,
                                                 initializer=_init_worker, initargs=(self.config,))
        return self._workers.executor

    def _parallel(self, queue: deque):
        """Lists of results (one per task) as they complete, for the (key, parameters)
        items of ``queue`` (which may grow while this runs).  Candidates go to the
        workers in tasks of up to :data:`TASK_SIZE` (one pickle round trip each), at
        most :data:`TASKS_IN_FLIGHT` tasks per worker in flight.  If a worker dies, the candidates that were
        in flight are retried one at a time in a new pool, so only the one that kills
        its worker is reported failed."""
        if self._workers.executor is None and queue:
            warm_up(self.config, queue[0][1])
        retry, pending = deque(), {}

        def died(items, exc) -> list[Evaluation]:
            key, p = items[0]
            return [Evaluation(key, self.config.fingerprint, p, False,
                               f"worker process died ({exc})", transient=True)]

        try:
            while queue or retry or pending:
                pool = self._pool()
                broken = retried = False
                try:
                    while retry and not pending:
                        items, retried = [retry.popleft()], True
                        pending[pool.submit(evaluate_chunk, self.config, items)] = (items, True)
                    while queue and not retry and len(pending) < TASKS_IN_FLIGHT * self.workers:
                        size = max(1, min(TASK_SIZE, len(queue) // (TASKS_IN_FLIGHT * self.workers)))
                        items, retried = [queue.popleft() for _ in range(size)], False
                        pending[pool.submit(evaluate_chunk, self.config, items)] = (items, False)
                except BrokenProcessPool as exc:   # a worker died while tasks were handed in
                    broken = True
                    if retried:                    # a fresh pool that cannot take one task
                        yield died(items, exc)
                    else:
                        retry.extend(items)
                done = wait(pending, return_when=FIRST_COMPLETED)[0] if pending else ()
                for fut in done:
                    items, retried = pending.pop(fut)
                    try:
                        yield fut.result()
                    except BrokenProcessPool as exc:
                        broken = True
                        if retried:
                            yield died(items, exc)
                        else:
                            retry.extend(items)
                if broken:
                    for items, _ in pending.values():
                        retry.extend(items)
                    pending.clear()
                    self._workers.executor.shutdown(wait=False, cancel_futures=True)
                    self._workers.executor = None
        except BaseException:
            if self._workers.executor is not None:
                self._workers.executor.shutdown(wait=False, cancel_futures=True)
                self._workers.executor = None
            raise


@dataclass
class _Workers:
    """The worker pool or Dask client of a :class:`BatchEvaluator`, shared with the evaluators
    it makes for other durations (:meth:`BatchEvaluator.for_duration`)."""

    executor: ProcessPoolExecutor | None = None
    dask: object | None = None


def _blocks(items: Iterable, size: int) -> Iterator[list]:
    """Consecutive lists of ``size`` items (the last one shorter)."""
    block: list = []
    for item in items:
        block.append(item)
        if len(block) >= size:
            yield block
            block = []
    if block:
        yield block


def evaluate_batch(config: SimConfig, candidates: Sequence[Mapping[str, float] | Parameters],
                   store=None, workers: int = 2, progress: bool = False) -> list[Evaluation]:
    """Simulate ``candidates`` (8-parameter dicts, file units) for one
    configuration with ``workers`` processes; results in order, failures included."""
    with BatchEvaluator(config, store, workers, progress) as evaluator:
        return evaluator.evaluate(candidates)
