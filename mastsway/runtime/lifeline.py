"""Worker processes that exit when the process that started them dies.

A pool worker forked by ``mastsway fit`` would otherwise outlive a parent
killed by SIGKILL or SIGTERM (no clean-up runs then) and go on simulating,
adopted by PID 1.  :func:`exit_with_parent`, called once in each worker (the
pool's initializer), starts a daemon thread that checks every
:data:`POLL_S` seconds whether the worker's parent is still the one that
started it and ends the worker at once (``os._exit``) when it is not.  (Linux's
``PR_SET_PDEATHSIG`` is not used: it fires when the *thread* that forked the
worker ends, which for a pool created from a short-lived thread is too early.)
"""
from __future__ import annotations

import os
import threading
import time

POLL_S = 0.25   #: seconds between checks of the parent


def _watch(parent: int) -> None:
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(POLL_S)


def exit_with_parent() -> None:
    """End this (worker) process as soon as its current parent process is gone."""
    parent = os.getppid()
    threading.Thread(target=_watch, args=(parent,), name="mastsway-lifeline", daemon=True).start()
