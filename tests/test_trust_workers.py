"""Issue 9: the pool workers of `fit`, `sweep` and `sensitivity` end when their parent is killed."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

PARENT = textwrap.dedent("""
    import os, sys, time
    from mastsway.identification.batch import BatchEvaluator, SimConfig

    ev = BatchEvaluator(SimConfig(11000.0, 1000.0, 0.5, None, ("solver.rtol=1e-4",)), None, workers=2)
    pool = ev._pool()
    for f in [pool.submit(os.getpid) for _ in range(2)]:
        f.result()
    print(" ".join(str(p) for p in pool._processes), flush=True)
    time.sleep(120)
""")


def alive(pid: int) -> bool:
    """Running (not gone and not a zombie left unreaped by PID 1 of a container)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc (Linux)")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_pool_workers_exit_when_their_parent_dies(sig):
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    parent = subprocess.Popen([sys.executable, "-c", PARENT], stdout=subprocess.PIPE, text=True, env=env)
    try:
        workers = [int(p) for p in parent.stdout.readline().split()]
        assert len(workers) == 2 and all(alive(p) for p in workers)
        parent.send_signal(sig)
        parent.wait(timeout=30)
        deadline = time.monotonic() + 10.0
        while any(alive(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(alive(p) for p in workers), "pool workers outlived their parent"
    finally:
        if parent.poll() is None:
            parent.kill()
        for p in workers if "workers" in locals() else []:
            if alive(p):
                os.kill(p, signal.SIGKILL)
