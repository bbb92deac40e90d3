"""A grid on real `dask scheduler` / `dask worker` processes, one worker killed mid-run."""

import numpy as np
import pytest

from mastsway.identification.batch import BatchEvaluator, SimConfig
from mastsway.identification.store import EvaluationStore
from mastsway.model.loader import PARAMETER_NAMES
from dask_cluster import DASK, dask_processes, isolated, kill_a_busy_worker

CONFIG = SimConfig(11000.0, 1000.0, 2.0)
BASE = dict(zip(PARAMETER_NAMES, (4e9, 1.8e9, 2e9, 5e8, 1.0, 1.0, 1e9, 1.0)))
CANDIDATES = [{**BASE, "kappa1": 3.6e9 + 4e7 * i, "kappa2": 1.5e9 + 2e7 * (i % 7)} for i in range(96)]


class KillOnFirstResult:
    """A progress 'bar' that SIGKILLs a busy worker when the first result arrives."""

    def __init__(self, workers):
        self.workers = workers
        self.victim = None

    def update(self, n):
        if self.victim is None and n:
            self.victim = kill_a_busy_worker(self.workers)

    def close(self):
        pass


@isolated  # its own interpreter: distributed's event-loop state is per process
@pytest.mark.skipif(DASK is None, reason="the `dask` command (package distributed) is not installed")
def test_grid_on_dask_survives_a_killed_worker(tmp_path):
    with dask_processes(2) as (address, workers):
        killer = KillOnFirstResult(workers)
        with EvaluationStore(tmp_path / "grid.sqlite") as store, \
                BatchEvaluator(CONFIG, store, scheduler=address) as evaluator:
            on_dask = evaluator.evaluate(CANDIDATES, bar=killer)
            assert store.count() == len(CANDIDATES)           # every candidate stored ...
            assert evaluator.computed == len(CANDIDATES)      # ... and computed once
        assert killer.victim is not None, "no worker was busy when the first result arrived"
    assert all(ev.ok for ev in on_dask)
    with BatchEvaluator(CONFIG, None, workers=1) as local:
        here = local.evaluate([CANDIDATES[0], CANDIDATES[-1]])
    for a, b in zip(here, (on_dask[0], on_dask[-1])):
        for m in a.trace.deflection:
            assert np.array_equal(a.trace.deflection[m], b.trace.deflection[m])   # bit for bit
    assert not np.array_equal(on_dask[0].trace.deflection["mast_frame"], on_dask[-1].trace.deflection["mast_frame"])
