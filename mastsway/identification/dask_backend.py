"""Candidate evaluations on Dask distributed (issue 5: large grids scale out).

The candidates are sent in chunks; every worker process builds the
configuration's :class:`~mastsway.simulation.checkpoint.SwayCheckpoint` (and its
shared fork raise) once, on its first chunk (:func:`~mastsway.identification.batch.checkpoint_for` caches it
per process).  Results stream back as chunks finish, so the caller stores
each evaluation the moment it arrives.  When a worker dies, the scheduler runs
its chunks again elsewhere; an evaluation is a pure function of its inputs, so
the retry gives the same numbers bit for bit and it is still stored once.
"""
from __future__ import annotations

from contextlib import ExitStack
from typing import Callable, Iterator, Sequence

from mastsway.identification.cluster import dask_client, task_key
from mastsway.identification.evaluation import Evaluation

CHUNK = 32   #: candidates per Dask task (~0.2 s of work: task overhead stays small)


class DaskEvaluations:
    """A Dask client (local cluster for ``scheduler`` None/"local", else ``tcp://HOST:PORT``)
    kept open across the batches of one search."""

    def __init__(self, scheduler: str | None):
        self._stack = ExitStack()
        self.client = self._stack.enter_context(dask_client(scheduler))

    def __call__(self, evaluate_chunk: Callable, config, todo: Sequence[tuple[str, dict]]) -> Iterator[list[Evaluation]]:
        """Evaluations of ``todo``, a list per chunk (``evaluate_chunk(config, chunk)`` on a worker,
        :func:`~mastsway.identification.batch.evaluate_chunk`), in the order the chunks finish."""
        from distributed import as_completed

        chunks = [list(todo[i:i + CHUNK]) for i in range(0, len(todo), CHUNK)]
        futures = [self.client.submit(evaluate_chunk, config, chunk, pure=True,
                                      key=task_key(chunk[0][0], evaluate_chunk, (config.fingerprint, chunk)))
                   for chunk in chunks]
        for future in as_completed(futures):
            yield future.result()

    def close(self) -> None:
        self._stack.close()
