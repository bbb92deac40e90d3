"""A Dask client for mastsway's simulations: a fresh local cluster or an existing scheduler.

Used by the grid evaluator (:mod:`mastsway.identification.dask_backend`) and the
campaign runner (:mod:`mastsway.campaign.distributed`).
"""
from __future__ import annotations

import logging
from contextlib import contextmanager
from typing import Callable, Iterator

from mastsway.errors import MastswayInputError

LOCAL_WORKERS = 2
CONNECT_TIMEOUT_S = 10.0


@contextmanager
def dask_client(scheduler: str | None = None, n_workers: int = LOCAL_WORKERS,
                connect_timeout: float = CONNECT_TIMEOUT_S) -> Iterator["distributed.Client"]:  # noqa: F821
    """A ``distributed.Client`` on a fresh local cluster or on the scheduler at ``scheduler``."""
    from mastsway.errors import require_extra

    require_extra("distributed", "dask")
    from distributed import Client, LocalCluster

    if scheduler in (None, "local"):
        with LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                          silence_logs=logging.CRITICAL) as cluster, Client(cluster) as client:
            yield client
        return
    if not scheduler.startswith(("tcp://", "tls://", "inproc://")) and "://" in scheduler:
        raise MastswayInputError.of("scheduler", f"{scheduler}", 'unsupported protocol (use tcp://HOST:PORT)')
    try:
        client = Client(scheduler, timeout=connect_timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise MastswayInputError(f"--scheduler {scheduler}: no Dask scheduler answered within "
                                 f"{connect_timeout:g} s ({type(exc).__name__})") from None
    try:
        yield client
    finally:
        client.close()


def task_key(task_id: str, func: Callable, args: tuple) -> str:
    """Dask key of a task: its id plus a token of function and arguments (unique on a shared cluster)."""
    from mastsway.errors import require_extra

    tokenize = require_extra("dask.base", "dask").tokenize

    return f"mastsway-{task_id}-{tokenize(getattr(func, '__qualname__', repr(func)), func.__module__, args)}"
