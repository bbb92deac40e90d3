"""Scale-out: real `dask scheduler` / `dask worker` processes on loopback, one killed mid-run."""
import collections
import math
import time

import numpy as np
import pytest

from mastsway.campaign.distributed import run_tasks
from mastsway.campaign.tasks import simulate_sway
from mastsway.errors import MastswayInputError
from dask_cluster import DASK, dask_processes, free_port, isolated, kill_a_busy_worker, workers_alive

# enough work (48 tasks of a 6 s sway with the Rosenbrock at fit_rtol 1e-7, ~40 ms each: the sway
# integrates at fit_rtol, not rtol) that a worker is still busy when the first results come back,
# also when the kernels were compiled by the workers themselves just before
TASKS = {f"k{i}": (11000.0, 1000.0, {"kappa1": 3.5e9 + 2e7 * i, "c3": 1e9}, 6.0,
                   ("solver.fit_rtol=1e-7", "solver.fit_method=rosenbrock"), None, "table-7.2")
         for i in range(48)}


@isolated  # its own interpreter: distributed's event-loop state is per process
@pytest.mark.skipif(DASK is None, reason="the `dask` command (package distributed) is not installed")
def test_killed_worker_campaign_finishes_with_every_result_once():
    with dask_processes(2) as (address, workers):
        calls, killed, alive = collections.Counter(), [], []

        def on_result(task_id, value):
            calls[task_id] += 1
            if not killed:
                victim = kill_a_busy_worker(workers)
                if victim:
                    killed.append(victim)
            elif len(calls) == len(TASKS):
                alive.append(workers_alive())

        results = run_tasks(simulate_sway, TASKS, address, on_result=on_result)
        assert killed, "no worker was busy when the first result arrived"
        assert alive == [1]                      # the killed worker is gone, the other did the rest
    assert set(results) == set(TASKS) and set(calls.values()) == {1}
    serial = run_tasks(simulate_sway, {k: TASKS[k] for k in ("k0", "k5")}, "serial")
    for k, ref in serial.items():
        assert ref.keys() == results[k].keys()
        for name in ref:
            assert np.array_equal(ref[name], results[k][name]), (k, name)   # bit for bit
    assert not np.array_equal(results["k0"]["mast_frame"], results["k5"]["mast_frame"])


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
