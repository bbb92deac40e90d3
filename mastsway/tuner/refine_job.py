""""Fit from here": a refinement in a background thread, watched and cancellable.

:class:`RefineJob` runs exactly what ``mastsway fit --method refine`` runs
(:meth:`FitProblem.fit` with method "refine" on the space started at the
page's values, bounded least squares in log-parameters) with an
:class:`~mastsway.identification.store.EvaluationStore` in the tuner's output
folder, so every simulation is committed the moment it is computed.  The
evaluator is wrapped by :class:`WatchedEvaluator`, which records the progress
(simulations, J of each, the best so far) and raises :class:`RefineCancelled`
at the next batch once :meth:`RefineJob.cancel` was called: the least-squares
loop unwinds, the store keeps every row committed so far, the job ends
"cancelled" with its best point.
"""
from __future__ import annotations

import math
import threading
import time
import traceback
from pathlib import Path

from mastsway.errors import MastswayError

HISTORY = 400   #: J values kept for the page's convergence plot


class RefineCancelled(Exception):
    """Raised inside the refinement when the user cancelled it."""


class WatchedEvaluator:
    """A :class:`~mastsway.identification.batch.BatchEvaluator` that reports progress
    and can be cancelled (between batches); everything else is passed through."""

    def __init__(self, evaluator, objective, job: "RefineJob"):
        self._evaluator, self._objective, self._job = evaluator, objective, job

    def __getattr__(self, name):
        return getattr(self._evaluator, name)

    def evaluate(self, candidates, desc: str = "simulating", bar=None):
        if self._job.cancelled.is_set():
            raise RefineCancelled()
        evs = self._evaluator.evaluate(candidates, desc, bar)
        for ev in evs:   # a single candidate is a trial step, a batch a Jacobian
            J = self._objective.value(ev.trace).J if ev.ok else math.inf
            self._job.record(J, ev.parameters, step=len(evs) == 1)
        return evs


class RefineJob(threading.Thread):
    """One refinement of ``problem`` on ``space`` (its start = the page's values);
    ``store_path``: the SQLite store; ``log``: terminal messages."""

    def __init__(self, problem, space, store_path: Path, log=print):
        super().__init__(daemon=True, name="mastsway-refine")
        self.problem, self.space, self.store_path, self.log = problem, space, Path(store_path), log
        self.cancelled = threading.Event()
        self._lock = threading.Lock()
        self.state = "running"
        self.message = ""
        self.simulations = 0
        self.history: list[float] = []
        self.best: tuple[float, dict] | None = None
        self.result = None
        self.started = time.time()
        self.ended: float | None = None

    @property
    def running(self) -> bool:
        return self.state == "running"

    def record(self, J: float, parameters: dict, step: bool = True) -> None:
        """Count one simulation (J mm^2 at ``parameters``); ``step``: a trial point of
        the iteration (kept in the history), not a Jacobian probe."""
        with self._lock:
            self.simulations += 1
            if step and math.isfinite(J):
                self.history.append(J)
                del self.history[:-HISTORY]
            if math.isfinite(J) and (self.best is None or J < self.best[0]):
                self.best = (J, dict(parameters))

    def cancel(self) -> None:
        self.cancelled.set()

    def run(self) -> None:
        from mastsway.identification.store import EvaluationStore

        start = dict(self.space.start)
        self.log(f"refine from {_short(start, self.space.free)}")
        try:
            with EvaluationStore(self.store_path) as store:   # as `mastsway fit --method refine`
                result = self.problem.run("refine", store=store, workers=1, space=self.space,
                                          watch=lambda ev: WatchedEvaluator(ev, self.problem.objective, self))
            self._end("done", result=result,
                      message=f"J = {result.criterion:.6g} mm^2 after {result.evaluations} "
                              f"simulations ({result.cached} from the store), "
                              f"{result.wall_time:.1f} s"
                              + "".join(f"; {line}" for line in result.integration_notes()))
        except RefineCancelled:
            self._end("cancelled", message=f"cancelled after {self.simulations} simulations")
        except MastswayError as exc:
            self._end("failed", message=str(exc))
        except Exception as exc:  # noqa: BLE001 - the app must stay up; the terminal gets the trace
            traceback.print_exc()
            self._end("failed", message=f"{type(exc).__name__}: {exc}")

    def _end(self, state: str, message: str, result=None) -> None:
        with self._lock:
            self.result, self.message, self.ended = result, message, time.time()
            self.state = state
        prefix = "mastsway: error: refine: " if state == "failed" else "refine "
        self.log(prefix + (message if state == "failed" else f"{state}: {message}"))

    def status(self) -> dict:
        """JSON-ready progress: state (running, done, cancelled, failed), message,
        simulations so far, the J history (mm^2), the best point, and when done the
        result (parameters, J, RMS, evaluations, at_bound, undetermined, intervals, and the
        integration check: integration_error and fit_accuracy, mm)."""
        with self._lock:
            out = {"state": self.state, "message": self.message, "simulations": self.simulations,
                   "history": list(self.history), "start": dict(self.space.start),
                   "free": list(self.space.free),
                   "elapsed": (self.ended or time.time()) - self.started,
                   "best": None if self.best is None else {"J": self.best[0],
                                                           "parameters": self.best[1]}}
            r = self.result
        if r is not None:
            out["result"] = {"parameters": r.parameters, "J": r.criterion, "rms": r.rms,
                             "evaluations": r.evaluations, "cached": r.cached,
                             "at_bound": r.at_bound, "undetermined": r.undetermined,
                             "integration_error": r.integration_error, "fit_accuracy": r.fit_accuracy,
                             "intervals": {n: list(v) for n, v in r.identifiability.intervals.items()}}
        return out


def _short(values: dict, names) -> str:
    return ", ".join(f"{n}={values[n]:.4g}" for n in names)
