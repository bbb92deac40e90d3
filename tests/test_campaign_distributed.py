"""Scale-out: real `dask scheduler` / `dask worker` processes on loopback, one killed mid-run."""
import collections
import math
import os
import signal
import time

import numpy as np
import pytest

from mastsway.campaign.distributed import run_tasks
from mastsway.campaign.tasks import simulate_sway
from mastsway.errors import MastswayInputError
from dask_cluster import DASK, dask_processes, free_port, isolated

TASKS = {f"k{i}": (11000.0, 1000.0, {"kappa1": 3.5e9 + 1e8 * i, "c3": 1e9}, 2.5, ("solver.rtol=1e-4",),
                   None, "table-7.2") for i in range(8)}


@isolated  # its own interpreter: distributed's event-loop state is per process
@pytest.mark.skipif(DASK is None, reason="the `dask` command (package distributed) is not installed")
def test_killed_worker_campaign_finishes_with_every_result_once():
    from distributed import Client

    with dask_processes(2) as (address, workers):
        watcher = Client(address, timeout=30)
        watcher.wait_for_workers(2, timeout=60)
        calls, killed = collections.Counter(), {}

        def on_result(task_id, value):
            calls[task_id] += 1
            if killed:
                return
            busy = {w: keys for w, keys in watcher.processing().items() if keys}
            victim = sorted(busy)[0]
            killed[victim] = busy[victim]
            os.kill(workers[victim].pid, signal.SIGKILL)

        results = run_tasks(simulate_sway, TASKS, address, on_result=on_result)
        watcher.close()
        assert killed, "no worker was busy when the first result arrived"
        lost = [k for keys in killed.values() for k in keys]
        assert lost and all(k.startswith("mastsway-") for k in lost)
        assert len(watcher_workers_left(address)) == 1
    assert set(results) == set(TASKS) and set(calls.values()) == {1}
    serial = run_tasks(simulate_sway, {k: TASKS[k] for k in ("k0", "k5")}, "serial")
    for k, ref in serial.items():
        assert ref.keys() == results[k].keys()
        for name in ref:
            assert np.array_equal(ref[name], results[k][name]), (k, name)   # bit for bit
    assert not np.array_equal(results["k0"]["mast_frame"], results["k5"]["mast_frame"])


def watcher_workers_left(address: str) -> list[str]:
    from distributed import Client

    with Client(address, timeout=10) as c:
        return list(c.scheduler_info()["workers"])
@isolated  # its own interpreter: distributed's event-loop state is per process
def test_local_cluster_and_serial_agree():
    tasks = {f"t{i}": (2.0, 0.5 + i) for i in range(4)}
    seen = []
    local = run_tasks(math.pow, tasks, on_result=lambda k, v: seen.append(k))
    assert local == run_tasks(math.pow, tasks, "serial") == {k: math.pow(*a) for k, a in tasks.items()}
    assert sorted(seen) == sorted(tasks)
@isolated  # its own interpreter: distributed's event-loop state is per process
def test_scheduler_that_does_not_answer():
    address = f"tcp://127.0.0.1:{free_port()}"
    start_t = time.monotonic()
    with pytest.raises(MastswayInputError, match=rf"--scheduler {address}: no Dask scheduler answered within 2 s"):
        run_tasks(math.pow, {"a": (2.0, 1.0)}, address, connect_timeout=2.0)
    assert time.monotonic() - start_t < 20
