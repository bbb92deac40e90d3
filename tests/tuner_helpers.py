"""Shared pieces of the tuner tests: a measured sway trace at known parameters, a
small parameter space, and `mastsway tune` run as a real server process."""
import re
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from mastsway.identification.batch import SimConfig, evaluate_one
from mastsway.model.parameters import resolve_parameters
from mastsway.trace import SwayTrace

ROOT = Path(__file__).resolve().parents[1]
H, M = 11000.0, 1000.0
WINDOW = 3.0
MARKERS = "mast_frame,middle_guide,inner_guide"
TRUTH = {"c1": 1.0, "c2": 1.0, "kappa1": 4.2e9, "kappa2": 1.75e9, "kappa3": 2.1e9, "c3": 1e9}
#: four free parameters, two of them on log sliders (kappa3, c3 span more than a decade)
SPACE = """fixed = { c1 = 1.0, c2 = 1.0 }
[theta1]
kappa1 = "3.5e9..5e9"
kappa2 = "1.2e9..2.4e9"
kappa3 = "2e8..4e9"
c3 = "1e7..4e9"
"""


def write_measurement(folder: Path, window: float = WINDOW) -> Path:
    """A noisy simulated sway trace ``window`` + 0.2 s long (sway CSV: time s since
    release, mm) and space.toml."""
    config = SimConfig(H, M, window + 0.2, None, ())
    base = resolve_parameters(config.model(), "table-7.2", H, M).as_dict()
    sim = evaluate_one(config, {**base, **TRUTH}).trace
    rng = np.random.default_rng(5)
    SwayTrace(sim.time, {m: v + rng.normal(0, 0.1, v.size) for m, v in sim.deflection.items()}
              ).to_csv(folder / "meas.csv")
    (folder / "space.toml").write_text(SPACE)
    return folder / "meas.csv"


def tune_args(folder: Path, *extra: str, window: float = WINDOW) -> list[str]:
    """`mastsway tune` options for the measurement of :func:`write_measurement`."""
    return [str(folder / "meas.csv"), "--sway-csv", "--height", str(H), "--load", str(M),
            "--params", "table-7.2", "--space", str(folder / "space.toml"),
            "--window", str(window), "--markers", MARKERS, *extra]


class TuneServer:
    """A running `mastsway tune` process: its URL and what it wrote to the terminal."""

    def __init__(self, proc: subprocess.Popen, url: str, first: list[str]):
        self.proc, self.url, self.lines = proc, url, list(first)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.append(line.rstrip("\n"))

    @property
    def terminal(self) -> str:
        return "\n".join(self.lines)

    def shows(self, text: str, timeout: float = 10.0) -> bool:
        """Whether ``text`` reaches the terminal within ``timeout`` s: a line the server logs
        as it answers a request may arrive after the page has the answer."""
        end = time.monotonic() + timeout
        while text not in self.terminal and time.monotonic() < end:
            time.sleep(0.05)
        return text in self.terminal


@contextmanager
def tune_server(args: list[str], timeout: float = 120.0):
    """Start `python -m mastsway.cli tune ARGS`, wait for its URL, stop it afterwards."""
    proc = subprocess.Popen([sys.executable, "-m", "mastsway.cli", "tune", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    first: list[str] = []
    url = None
    timer = threading.Timer(timeout, proc.kill)
    timer.start()
    try:
        line = proc.stdout.readline()        # blocks until the server prints its URL
        match = re.search(r"http://\S+", line)
        if not match:
            first += proc.stderr.read().splitlines()
            raise AssertionError(f"tune did not start: {line!r} {first}")
        url = match.group(0)
    finally:
        timer.cancel()
    server = TuneServer(proc, url, first)
    try:
        yield server
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
