"""A Dask client for mastsway's simulations: a fresh local cluster or an existing scheduler.

Used by the grid evaluator (:mod:`mastsway.identification.dask_backend`) and the
campaign runner (:mod:`mastsway.campaign.distributed`).

A local cluster speaks TLS on 127.0.0.1 with credentials made for it alone
(``Security.temporary()``: a key and certificate that exist only in this process
and its workers), so another local user can neither connect to its scheduler
nor to its workers.  It serves no web pages unless :func:`dashboard` asks for
Dask's dashboard, which then listens on 127.0.0.1.  An existing scheduler at
``tls://`` is reached with the TLS settings of Dask's configuration
(``distributed.comm.tls.*``); one at ``tcp://`` works, with a warning: anyone
who can reach it can run code on its workers.
"""
from __future__ import annotations

import logging
import warnings
from contextlib import contextmanager
from typing import Callable, Iterator

from mastsway.errors import MastswayInputError, MastswayWarning

LOCAL_WORKERS = 2
CONNECT_TIMEOUT_S = 10.0
LOCAL_HOST = "127.0.0.1"

#: called with the dashboard's URL of each local cluster started inside :func:`dashboard`
_show_dashboard: Callable[[str], None] | None = None


class UnauthenticatedSchedulerWarning(MastswayWarning):
    """A scheduler reached over plain ``tcp://``: no authentication, no encryption."""


@contextmanager
def dashboard(show: Callable[[str], None]) -> Iterator[None]:
    """Local clusters started inside serve Dask's dashboard on 127.0.0.1 (a free port) and
    call ``show(url)`` with its address; outside, they serve no web pages at all."""
    global _show_dashboard
    previous, _show_dashboard = _show_dashboard, show
    try:
        yield
    finally:
        _show_dashboard = previous


@contextmanager
def local_cluster(n_workers: int = LOCAL_WORKERS) -> Iterator["distributed.LocalCluster"]:  # noqa: F821
    """A cluster of ``n_workers`` one-thread worker processes on 127.0.0.1, TLS with its own
    temporary credentials; its dashboard as :func:`dashboard` says."""
    import dask
    from distributed import LocalCluster
    from distributed.security import Security

    try:
        security = Security.temporary()
    except ImportError:
        raise MastswayInputError("a local Dask cluster needs the package cryptography for its TLS "
                                 "credentials (pip install cryptography)") from None
    show = _show_dashboard
    # the scheduler and the workers start an HTTP server in any case: without a dashboard it
    # serves nothing (no info, JSON, proxy or metrics pages)
    pages = {} if show else {"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []}
    with dask.config.set(pages), LocalCluster(
            n_workers=n_workers, threads_per_worker=1, processes=True, protocol="tls", host=LOCAL_HOST,
            security=security, dashboard_address=f"{LOCAL_HOST}:0", scheduler_kwargs={"dashboard": bool(show)},
            silence_logs=logging.CRITICAL) as cluster:
        if show:
            show(cluster.dashboard_link)
        yield cluster


@contextmanager
def dask_client(scheduler: str | None = None, n_workers: int = LOCAL_WORKERS,
                connect_timeout: float = CONNECT_TIMEOUT_S) -> Iterator["distributed.Client"]:  # noqa: F821
    """A ``distributed.Client`` on a fresh local cluster (:func:`local_cluster`) or on the
    scheduler at ``scheduler`` (``tls://`` with Dask's TLS configuration, or ``tcp://``)."""
    from mastsway.errors import require_extra

    require_extra("distributed", "dask")
    from distributed import Client

    if scheduler in (None, "local"):
        with local_cluster(n_workers) as cluster, Client(cluster) as client:
            yield client
        return
    if not scheduler.startswith(("tcp://", "tls://", "inproc://")) and "://" in scheduler:
        raise MastswayInputError.of("scheduler", f"{scheduler}", "unsupported protocol (use tls://HOST:PORT)")
    if scheduler.startswith("tls://"):
        _check_tls_configuration(scheduler)
    elif not scheduler.startswith("inproc://"):
        warnings.warn(f"--scheduler {scheduler}: plain tcp:// is neither authenticated nor encrypted: anyone "
                      f"who can reach the scheduler can run code on its workers (use tls://, see "
                      f"docs/security.md)", UnauthenticatedSchedulerWarning)
    try:
        client = Client(scheduler, timeout=connect_timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise MastswayInputError(f"--scheduler {scheduler}: no Dask scheduler answered within "
                                 f"{connect_timeout:g} s ({type(exc).__name__})") from None
    try:
        yield client
    finally:
        client.close()


def _check_tls_configuration(scheduler: str) -> None:
    """One line when Dask's configuration lacks the client's TLS credentials."""
    import dask

    missing = [name for name in ("ca-file", "client.cert")
               if not dask.config.get(f"distributed.comm.tls.{name}", None)]
    if missing:
        raise MastswayInputError(
            f"--scheduler {scheduler}: Dask's configuration has no distributed.comm.tls.{missing[0]} "
            f"(set distributed.comm.tls.ca-file, .client.cert and .client.key, e.g. "
            f"DASK_DISTRIBUTED__COMM__TLS__CA_FILE=ca.pem; see docs/security.md)")


def task_key(task_id: str, func: Callable, args: tuple) -> str:
    """Dask key of a task: its id plus a token of function and arguments (unique on a shared cluster)."""
    from mastsway.errors import require_extra

    tokenize = require_extra("dask.base", "dask").tokenize

    return f"mastsway-{task_id}-{tokenize(getattr(func, '__qualname__', repr(func)), func.__module__, args)}"
