"""Real Dask processes on loopback for the scale-out tests: one `dask scheduler`, n `dask worker`s."""
import functools
import inspect
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHILD = "MASTSWAY_ISOLATED_TEST"
DASK = shutil.which("dask", path=str(Path(sys.executable).parent)) or shutil.which("dask")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_port(port: int, timeout: float = 30.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise TimeoutError(f"nothing listens on 127.0.0.1:{port}")


def start(*args: str) -> subprocess.Popen:
    return subprocess.Popen([DASK, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)


@contextmanager
def dask_processes(n_workers: int = 2):
    """Yield (scheduler address, {worker address: its process}) once every worker listens;
    everything is stopped afterwards.  Tests then talk to the cluster only through the
    client of the code under test (``distributed.default_client()``): a second client in
    the same process can break distributed's event loop."""
    port, ports = free_port(), [free_port() for _ in range(n_workers)]
    procs = [start("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard")]
    try:
        wait_port(port)
        address = f"tcp://127.0.0.1:{port}"
        workers = {f"tcp://127.0.0.1:{p}": start("worker", address, "--no-nanny", "--nthreads", "1", "--host",
                                                 "127.0.0.1", "--worker-port", str(p), "--no-dashboard")
                   for p in ports}
        procs += workers.values()
        for p in ports:
            wait_port(p, timeout=60)
        yield address, workers
    finally:
        for p in procs:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.kill(p.pid, signal.SIGKILL)


def isolated(test):
    """Run a Dask test alone in a fresh interpreter (pytest on just that test).

    distributed keeps per-process event-loop state: after one test's clusters
    and clients are gone, the next one's in the same process can fail with
    "bound to a different event loop".  Fixtures the test asks for are set up
    in the child; the parent only starts it and reports its outcome.
    """
    @functools.wraps(test)
    def wrapper(*args, **kwargs):
        if os.environ.get(CHILD) == test.__name__:
            return test(*args, **kwargs)
        node = f"{inspect.getsourcefile(test)}::{test.__name__}"
        proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:xdist", "-p", "no:cacheprovider",
                               "-x", node], env={**os.environ, CHILD: test.__name__}, cwd=ROOT,
                              capture_output=True, text=True, timeout=1500)
        if proc.returncode != 0:
            import pytest

            pytest.fail(f"{node} failed in its own process:\n{proc.stdout[-6000:]}\n{proc.stderr[-2000:]}")
    if os.environ.get(CHILD) != test.__name__:
        wrapper.__signature__ = inspect.Signature()     # the parent needs no fixtures
    return wrapper


def kill_a_busy_worker(workers) -> str | None:
    """SIGKILL one worker that is computing something right now (seen through the running
    client); return its address, or None when none is busy."""
    from distributed import default_client

    busy = sorted(w for w, keys in default_client().processing().items() if keys and w in workers)
    if not busy:
        return None
    os.kill(workers[busy[0]].pid, signal.SIGKILL)
    return busy[0]


def workers_alive() -> int:
    """Workers the running client's scheduler knows."""
    from distributed import default_client

    return len(default_client().scheduler_info()["workers"])
