"""The tuner's state: one fit set-up, the recording it is tuned against, and the
answers the page asks for (simulate, sensitivity, save, refine).

A :class:`TuneSession` is shared by every browser tab; its methods are
thread-safe (the web server calls them from a thread pool).  Values come in
and go out in file units (kappa N mm/rad, c N mm s/rad); J in mm^2 (eq. 7.1),
deflections mm, time s since release, f Hz, zeta -, A mm.
"""
from __future__ import annotations

import math
import os
import re
import threading
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Mapping

import numpy as np

from mastsway.errors import MastswayInputError, MastswaySolverError
from mastsway.identification.batch import BatchEvaluator
from mastsway.identification.problem import FitProblem, FitSetup
from mastsway.identification.search import JAC_STEP
from mastsway.model.parameter_set import format_parameter_set, unit_of
from mastsway.files.outputs import write_text
from mastsway.tuner.refine_job import RefineJob

LOG_SCALE_SPAN = 10.0     #: a slider is logarithmic when its bounds span this factor or more
_SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,80}$")


@dataclass(frozen=True)
class RecordingRequest:
    """Where the measured sway comes from: a file and how to read it (see
    :meth:`FitSetup.load`)."""

    path: str
    marker_map: str | None = None
    axis: str = "x"
    release_time: float | None = None
    sway_csv: bool = False


class SaveConflict(MastswayInputError):
    """A save that would replace an existing file without being told to (HTTP 409)."""


class Superseded(Exception):
    """An analysis stopped because a newer point was asked for."""


class TuneSession:
    """Shared state of ``mastsway tune``.

    setup: a calibrated :class:`FitSetup`; out: the folder where "save" writes
    parameter sets and the refine keeps its store (``evaluations.sqlite``, as
    ``mastsway fit --out`` does); log: where messages for the terminal go.
    """

    def __init__(self, setup: FitSetup, out: str | Path, log=print):
        self.setup = setup.calibrate()
        self.out = Path(out)
        self.store_path = self.out / "evaluations.sqlite"
        self.log = log
        self.problem: FitProblem | None = None
        self.recording: RecordingRequest | None = None
        self.load_error: str | None = None
        self.generation = 0
        self._lock = threading.Lock()
        self._sim = BatchEvaluator(self.setup.config, None, workers=1)
        self.job: RefineJob | None = None
        self._measured_characteristics: dict = {}
        self._serial = 0        # simulations asked for so far: an analysis of an older point stops
        self.rtol = float(self.setup.config.case().solver.fit_rtol)

    # --------------------------------------------------------- recording --
    def load(self, request: RecordingRequest) -> str | None:
        """Read ``request``; on failure keep the message (the page shows it) and return it
        (the caller prints it)."""
        if self.job is not None and self.job.running:
            return self._fail("a refinement is running: cancel it before loading another recording")
        try:
            _require_regular_file(request.path)
            problem = self.setup.load_recording(request.path, request.marker_map or None, request.axis,
                                      request.release_time, request.sway_csv)
        except MastswayInputError as exc:
            with self._lock:
                self.problem, self.recording, self.load_error = None, request, str(exc)
                self.generation += 1
            return self._fail(str(exc))
        measured = self._shown_measurement(problem)
        held = problem.measurement.meta.get("deflection_before_release")
        chars = _characteristics(measured, held)
        with self._lock:
            self.problem, self.recording, self.load_error = problem, request, None
            self._measured_characteristics = chars
            self.generation += 1
        self.log(f"recording {request.path}: {len(problem.objective.time)} samples in the "
                 f"{self.setup.criterion.window:g} s window, markers "
                 f"{', '.join(problem.measurement.markers)}")
        return None

    @staticmethod
    def _fail(message: str) -> str:
        return message

    def _require(self) -> FitProblem:
        problem = self.problem
        if problem is None:
            raise MastswayInputError(self.load_error or "no recording loaded")
        return problem

    def _shown_measurement(self, problem: FitProblem) -> dict[str, np.ndarray]:
        """Every measured marker within the criterion's window: {"time": s, marker: mm}."""
        m = problem.measurement
        t = np.asarray(m.time, float)
        sel = (t >= -1e-9) & (t <= self.setup.criterion.window + 1e-9)
        return {"time": t[sel], **{k: np.asarray(v, float)[sel] for k, v in m.deflection.items()}}

    # ---------------------------------------------------------- describe --
    def start_values(self) -> dict[str, float]:
        """The space's start point (base parameters, fixed values) with the free
        parameters clipped into their bounds, as the refinement clips its start."""
        space = self.setup.space
        bounds = space.bounds()
        return {n: float(min(max(v, bounds[n][0]), bounds[n][1])) if n in bounds else v
                for n, v in space.start.items()}

    def parameters(self) -> list[dict]:
        """The sliders: every parameter with its start value and, for the free ones of
        the space, the bounds (file units) and whether the slider is logarithmic."""
        bounds = self.setup.space.bounds()
        out = []
        for name, value in self.start_values().items():
            lo, hi = bounds.get(name, (value, value))
            out.append({"name": name, "unit": unit_of(name), "value": value, "start": value,
                        "lower": lo, "upper": hi, "free": name in bounds,
                        "log": name in bounds and lo > 0 and hi / lo >= LOG_SCALE_SPAN})
        return out

    def describe(self) -> dict:
        """Everything the page shows that does not depend on the slider values."""
        crit = self.setup.criterion
        info = {"generation": self.generation, "height": self.setup.height,
                "load": self.setup.load, "model": self.setup.model.source,
                "space": self.setup.space.source, "parameters": self.parameters(),
                "criterion": {"markers": dict(crit.weights), "window": crit.window,
                              "max_shift": crit.max_shift, "fit_offset": crit.fit_offset},
                "rtol": self.rtol,
                "out": str(self.out),
                "recording": None if self.recording is None else vars(self.recording),
                "error": self.load_error, "measured": None}
        problem = self.problem
        if problem is not None:
            shown = self._shown_measurement(problem)
            info["measured"] = {"time": shown["time"].tolist(),
                                "markers": {k: v.tolist() for k, v in shown.items() if k != "time"},
                                "characteristics": self._measured_characteristics}
        return info

    # ---------------------------------------------------------- simulate --
    def values(self, given: Mapping[str, object]) -> dict[str, float]:
        """All parameters from the page's ``given`` ones (the rest: the start point),
        checked: known names, finite numbers, free ones within the space's bounds."""
        space = self.setup.space
        bounds = space.bounds()
        out = self.start_values()
        for name, raw in given.items():
            if name not in out:
                raise MastswayInputError(f"parameter {name!r}: unknown (known: {', '.join(out)})")
            try:
                value = float(raw)
            except (TypeError, ValueError):
                raise MastswayInputError(f"{name} = {raw!r}: not a number") from None
            if not math.isfinite(value):
                raise MastswayInputError(f"{name} = {raw!r}: not a finite number")
            if name in bounds:
                lo, hi = bounds[name]
                if not lo <= value <= hi:
                    raise MastswayInputError(
                        f"{name} = {value:.6g} {unit_of(name)}: outside the bounds of the space "
                        f"{space.source} ({lo:.6g} .. {hi:.6g})")
            elif value != out[name]:
                raise MastswayInputError(f"{name} is fixed at {out[name]:.6g} {unit_of(name)} by "
                                         f"the space {space.source}; it cannot be {value:.6g}")
            out[name] = value
        return out

    def _evaluate(self, candidates: list[dict], ticket: int | None = None) -> list:
        """Simulate one candidate at a time under the lock (so a slider's request gets in
        between the points of an analysis); with a ``ticket``, stop with
        :class:`Superseded` once a newer simulation was asked for."""
        out = []
        for candidate in candidates:
            if ticket is not None and ticket != self._serial:
                raise Superseded()
            with self._lock:
                out += self._sim.evaluate([candidate])
        return out

    def _exact(self, values: dict):
        """The sway test's trace itself (not the store's rounded form), under the lock."""
        from mastsway.identification.batch import checkpoint_for, to_parameters

        config = self.setup.config
        with self._lock:
            try:
                return checkpoint_for(config).run(to_parameters(values), duration=config.duration)
            except MastswaySolverError as exc:
                raise MastswaySolverError(f"the simulation at these values fails: {exc}") from None

    def simulate(self, given: Mapping[str, object]) -> dict:
        """The simulated sway at ``given`` (the sway test's fast path, exactly
        :class:`~mastsway.simulation.checkpoint.SwayCheckpoint`: time s, mm per marker), J
        (mm^2), RMS (mm), shift (s) and reference offsets (mm); ``seconds``: time spent
        here.  What the page needs to draw the curves, nothing slower."""
        start = time.perf_counter()
        problem = self._require()
        values = self.values(given)
        self._serial += 1
        trace = self._exact(values)
        cv = problem.objective.value(trace)
        return {"parameters": values, "time": np.asarray(trace.time).tolist(),
                "markers": {m: np.asarray(v).tolist() for m, v in trace.deflection.items()},
                "J": cv.J, "rms": cv.rms, "shift": cv.shift, "offsets": cv.offsets,
                "seconds": time.perf_counter() - start}

    def analysis(self, given: Mapping[str, object]) -> dict:
        """What follows the curves: f, zeta, A per marker of the simulated sway (section
        8.2) and the sensitivity strip (:meth:`sensitivity`); ``{"superseded": true}``
        when the slider moved on meanwhile (the page asks again for the new point)."""
        ticket = self._serial
        values = self.values(given)
        try:
            ev = self._evaluate([values], ticket)[0]
            if not ev.ok:
                raise MastswayInputError(f"the simulation at these values fails: {ev.message}")
            chars = _characteristics({"time": np.asarray(ev.trace.time), **ev.trace.deflection})
            return {"parameters": values, "characteristics": chars,
                    "sensitivity": self.sensitivity(values, ticket=ticket)}
        except Superseded:
            return {"parameters": values, "superseded": True}

    def sensitivity(self, given: Mapping[str, object], step: float = JAC_STEP,
                    ticket: int | None = None) -> dict:
        """dJ/d(ln p) per free parameter (mm^2) by central differences (step ``step`` in
        ln p, clipped into the bounds), and each one's share |g| / max |g| (the strip)."""
        problem = self._require()
        values = self.values(given)
        bounds = self.setup.space.bounds()
        points, steps = [values], {}
        for name, (lo, hi) in bounds.items():
            up = min(values[name] * math.exp(step), hi)
            down = max(values[name] * math.exp(-step), lo)
            steps[name] = math.log(up / down)
            points += [{**values, name: up}, {**values, name: down}]
        evs = self._evaluate(points, ticket)
        J = [problem.objective.value(e.trace).J if e.ok else math.nan for e in evs]
        grad = {n: (J[1 + 2 * i] - J[2 + 2 * i]) / steps[n] if steps[n] > 0 else 0.0
                for i, n in enumerate(bounds)}
        scale = max((abs(g) for g in grad.values() if math.isfinite(g)), default=0.0)
        return {"J": J[0], "gradient": grad,
                "relative": {n: abs(g) / scale if scale > 0 and math.isfinite(g) else 0.0
                             for n, g in grad.items()}}

    # -------------------------------------------------------------- save --
    def save(self, given: Mapping[str, object], name: str, overwrite: bool = False) -> dict:
        """Write the values as a parameter-set TOML ``OUT/<name>.toml`` (J and RMS at
        them in the metadata) atomically (:mod:`mastsway.files.outputs`); returns {"path"}.

        An existing file is replaced only with ``overwrite`` (else :class:`SaveConflict`),
        a symbolic link or a folder never."""
        name = (name or "").strip()
        stem = name[:-5] if name.endswith(".toml") else name
        if not _SAFE_NAME.match(stem):
            raise MastswayInputError(f"save {name!r}: use a plain file name (letters, digits, "
                                     f". _ -), no folders; it is written to {self.out}")
        target = self.out / f"{stem}.toml"
        result = self.simulate(given)
        rec = self.recording.path if self.recording else None
        meta = {"height": self.setup.height, "load": self.setup.load,
                "model": self.setup.model.source, "source": f"mastsway tune {rec}",
                "created": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
                "criterion": result["J"], "rms": result["rms"]}
        self.out.mkdir(parents=True, exist_ok=True)
        if target.is_symlink():
            raise MastswayInputError(f"save {target}: is a symbolic link; not replaced, "
                                     f"choose another name")
        if target.is_dir():
            raise MastswayInputError(f"save {target}: is a folder; choose another name")
        if os.path.lexists(target) and not overwrite:
            raise SaveConflict(f"save {target}: exists; confirm to overwrite it or choose "
                               f"another name")
        path = write_text(target, format_parameter_set(result["parameters"], meta,
                                                       list(result["parameters"])), "save")
        self.log(f"saved {path}")
        return {"path": str(path), "parameters": result["parameters"]}

    # ------------------------------------------------------------ refine --
    def start_refine(self, given: Mapping[str, object]) -> dict:
        """Start "fit from here": ``mastsway fit --method refine`` from ``given``, in a
        background thread; one at a time (a second request gets the running one's status)."""
        problem = self._require()
        values = self.values(given)
        with self._lock:
            if self.job is not None and self.job.running:
                raise MastswayInputError("a refinement is already running (another tab?); "
                                         "cancel it first")
            self.job = RefineJob(problem, self.setup.start_at(values), self.store_path, self.log)
            self.job.start()
        return self.job.status()

    def refine_status(self) -> dict:
        return {"state": "idle"} if self.job is None else self.job.status()

    def cancel_refine(self) -> dict:
        if self.job is not None:
            self.job.cancel()
        return self.refine_status()

    def close(self) -> None:
        if self.job is not None:
            self.job.cancel()
            self.job.join(timeout=30)
        self._sim.close()


def _require_regular_file(path: str) -> None:
    """Refuse a recording path that does not resolve to a regular file (a folder, a
    device such as /dev/zero, a FIFO); one message whether it is missing or not a file."""
    try:
        regular = Path(path).expanduser().resolve().is_file()
    except (OSError, RuntimeError, ValueError):
        regular = False
    if not regular:
        raise MastswayInputError(f"recording {path}: not an existing regular file")


def _characteristics(trace: Mapping[str, np.ndarray], held: dict | None = None) -> dict:
    """Per marker {"f": Hz, "zeta": -, "A": mm} (section 8.2); None where it cannot be found."""
    from mastsway.campaign.fitting import characteristics_json, trace_json

    raw = characteristics_json(trace_json(trace["time"], {k: v for k, v in trace.items()
                                                          if k != "time"}), held)
    return {m: {k: (v if math.isfinite(v) else None) for k, v in zip(("f", "zeta", "A"), fza)}
            for m, fza in raw.items()}
