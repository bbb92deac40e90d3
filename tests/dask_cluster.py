"""Real Dask processes on loopback for the scale-out tests: one `dask scheduler`, n `dask worker`s."""
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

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
    """Yield (scheduler address, {worker address: its process}); everything is stopped afterwards."""
    port, ports = free_port(), [free_port() for _ in range(n_workers)]
    procs = [start("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard")]
    try:
        wait_port(port)
        address = f"tcp://127.0.0.1:{port}"
        workers = {f"tcp://127.0.0.1:{p}": start("worker", address, "--no-nanny", "--nthreads", "1", "--host",
                                                 "127.0.0.1", "--worker-port", str(p), "--no-dashboard")
                   for p in ports}
        procs += workers.values()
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
