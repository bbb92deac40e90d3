"""A thin Dask layer: run independent, deterministic tasks keyed by id.

``run_tasks(func, tasks)`` evaluates ``func(*args)`` for every ``id -> args``
of ``tasks`` on

* a local cluster on this machine (``scheduler=None`` or ``"local"``: worker
  processes, one thread each),
* an existing Dask cluster (``scheduler="tcp://HOST:PORT"``), or
* this process (``scheduler="serial"``; for debugging and reference runs).

Results come back keyed by task id and ``on_result(id, result)`` is called
exactly once per id, in this process, as each finishes, so the caller can store
it (resumable campaigns store each result as it arrives and pass only the ids
not yet stored).  When a worker dies, the scheduler runs its tasks again on
another worker; since every task is a pure function of its arguments, a
retried task gives the same result bit for bit and it is still stored once.
"""
from __future__ import annotations

import sys

from contextlib import ExitStack
from dataclasses import dataclass
from typing import Any, Callable, Mapping

from mastsway.errors import MastswayError, MastswayInputError
from mastsway.identification.cluster import CONNECT_TIMEOUT_S, LOCAL_WORKERS, dask_client, task_key  # noqa: F401

@dataclass(frozen=True)
class TaskInputError:
    """What a task returns instead of raising a :class:`MastswayError` on a worker: the
    worker then logs no "Compute Failed" traceback, and :meth:`TaskRunner.run` raises the
    error here as the usual one line."""

    message: str


def guarded_call(func: Callable[..., Any], *args) -> Any:
    """``func(*args)`` on a worker, a :class:`MastswayError` returned as :class:`TaskInputError`."""
    try:
        return func(*args)
    except MastswayError as exc:      # bad input, or a solver that failed on it
        return TaskInputError(str(exc))


class TaskRunner:
    """Runs rounds of tasks (:meth:`run`) on one Dask client, started at the first round
    that has tasks and closed on exit; ``scheduler`` as for :func:`run_tasks`.

    A campaign runs its fits and then its joint map fits through one runner, so
    that a local cluster starts once (and not at all when everything is stored).
    """

    def __init__(self, scheduler: str | None = None, n_workers: int = LOCAL_WORKERS,
                 connect_timeout: float = CONNECT_TIMEOUT_S, progress: bool = False):
        self.scheduler, self.n_workers, self.connect_timeout = scheduler, n_workers, connect_timeout
        self.progress = progress      # a tqdm bar on stderr (done, elapsed, time left) per round
        self._stack = ExitStack()
        self._client = None

    def __enter__(self) -> "TaskRunner":
        return self

    def __exit__(self, *exc) -> None:
        self._stack.close()
        self._client = None

    def run(self, func: Callable[..., Any], tasks: Mapping[str, tuple], *,
            on_result: Callable[[str, Any], None] | None = None, desc: str = "tasks") -> dict[str, Any]:
        """``{id: func(*args)}`` for every task; ``on_result(id, value)`` once per id as each finishes.

        ``func`` must be importable on the workers (a module-level function of an
        installed package) and deterministic.  A task that raises re-raises here
        after the results that finished before it were passed to ``on_result``.
        With ``progress``, a bar named ``desc`` counts the finished tasks.
        """
        results: dict[str, Any] = {}
        if not tasks:
            return results
        bar = None
        if self.progress:
            from tqdm import tqdm

            bar = tqdm(total=len(tasks), desc=desc, unit="task", file=sys.stderr, smoothing=0)
        try:
            return self._run(func, tasks, results, on_result, bar)
        finally:
            if bar is not None:
                bar.close()

    def _run(self, func, tasks, results, on_result, bar) -> dict[str, Any]:
        def store(task_id: str, value: Any) -> None:
            if task_id in results:  # pragma: no cover - Dask reports each future once
                return
            results[task_id] = value
            if bar is not None:
                bar.update(1)
            if on_result is not None:
                on_result(task_id, value)

        if self.scheduler == "serial":
            for task_id, args in tasks.items():
                store(task_id, func(*args))
            return results
        from distributed import as_completed

        if self._client is None:
            self._client = self._stack.enter_context(dask_client(self.scheduler, self.n_workers,
                                                                 self.connect_timeout))
        futures = {self._client.submit(guarded_call, func, *args, key=task_key(task_id, func, args), pure=True,
                                       retries=0): task_id for task_id, args in tasks.items()}
        for future in as_completed(futures):
            value = future.result()
            if isinstance(value, TaskInputError):
                for other in futures:
                    other.cancel()
                raise MastswayInputError(value.message)
            store(futures[future], value)
        return results


def run_tasks(func: Callable[..., Any], tasks: Mapping[str, tuple], scheduler: str | None = None, *,
              on_result: Callable[[str, Any], None] | None = None, n_workers: int = LOCAL_WORKERS,
              connect_timeout: float = CONNECT_TIMEOUT_S) -> dict[str, Any]:
    """``{id: func(*args)}`` for every task, computed on Dask (see the module docstring):
    one round of a :class:`TaskRunner`."""
    with TaskRunner(scheduler, n_workers, connect_timeout) as runner:
        return runner.run(func, tasks, on_result=on_result)
