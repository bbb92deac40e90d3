"""Synthetic recordings: a simulated sway test written as a QTM 3D TSV export.

No real mast recordings are available, so tests and demos use simulations
dressed up as measurements: the three markers (thesis section 5.1: tops of the
mast frame, middle guide and inner guide) in a capture frame with an offset and
a small rotation, measurement noise, idle time at equilibrium before the pull,
the pull, the hold, the release and the sway (procedure of section 5.3), and a
few short gaps written as empty cells, in the layout of the real QTM files in
``/work/shared/testdata/qtm`` (header keys, trailing tab on the column-header
row, 3-decimal mm, 5-decimal s, CRLF).

:func:`write_synthetic_recording` takes any object shaped like
``mastsway.simulation.SimulationResult`` (``time``, ``recorded_positions()``,
``pre_pull_time``, ``release_time``, ``reference``, ``sway()``);
:func:`analytic_sway_result` builds one from damped sinusoids, for tests and
for demos without the simulator.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from mastsway.measurements.characteristics import free_decay
from mastsway.trace import MODEL_MARKERS, SwayTrace

__all__ = ["AnalyticSwayResult", "SyntheticRecording", "analytic_sway_result",
           "capture_rotation", "format_qtm_tsv", "free_decay", "pull_shape",
           "write_synthetic_recording"]

#: recorded marker names used by default (as a QTM user might label them)
DEFAULT_NAMES = {"mast_frame": "Mast frame", "middle_guide": "Middle guide",
                 "inner_guide": "Inner guide"}
#: lateral (y) position of each marker on the mast, mm
DEFAULT_LATERAL = {"mast_frame": 420.0, "middle_guide": 380.0, "inner_guide": 340.0}
RAMP_DELAY = 0.5     #: s from the pre-pull equilibrium to the start of the pull
RAMP_DURATION = 2.5  #: s over which the pull force ramps up


@dataclass
class AnalyticSwayResult:
    """A stand-in for ``SimulationResult`` made of analytic signals (mm, s).

    The deflection of each marker follows the pull ramp quasi-statically, is held,
    and after ``release_time`` is the free response from rest of a damped
    oscillator of damped frequency ``frequency`` (Hz) and damping ratio
    ``damping_ratio``.  Before ``pre_pull_time`` the forks are being raised (the
    markers move up); that part is not part of a recording.
    """

    time: np.ndarray
    marker_positions: dict[str, np.ndarray]
    pre_pull_time: float
    release_time: float
    reference: dict[str, np.ndarray]
    frequency: float
    damping_ratio: float
    amplitudes: dict[str, float]

    def sway(self) -> SwayTrace:
        """The deflection after release (time s since release, x mm from the reference)."""
        sel = self.time >= self.release_time - 1e-9
        return SwayTrace(self.time[sel] - self.release_time,
                         {m: p[sel, 0] - self.reference[m][0]
                          for m, p in self.marker_positions.items()},
                         "analytic", {"frequency": self.frequency,
                                      "damping_ratio": self.damping_ratio})

    def recorded_positions(self) -> dict[str, np.ndarray]:
        """The marker positions a recording shows (here the pull is already quasi-static)."""
        return self.marker_positions


def pull_shape(t: np.ndarray, pull_start: float, ramp: float = RAMP_DURATION) -> np.ndarray:
    """0 before ``pull_start`` (s), a smooth (1 - cos) / 2 ramp over ``ramp`` s, then 1."""
    s = np.clip((t - pull_start) / ramp, 0.0, 1.0)
    return 0.5 * (1 - np.cos(np.pi * s))


def analytic_sway_result(amplitudes: dict[str, float] | None = None, frequency: float = 1.2,
                         damping_ratio: float = 0.04, rate: float = 60.0,
                         pre_pull_time: float = 1.5, hold: float = 2.0,
                         sway_duration: float = 10.0) -> AnalyticSwayResult:
    """A :class:`AnalyticSwayResult` on a ``rate`` Hz grid.

    amplitudes : mm, held deflection per model marker (default 12, 25, 40).
    The pull starts 0.5 s after ``pre_pull_time`` and ramps over 2.5 s; the
    release follows ``hold`` s later; the sway lasts ``sway_duration`` s.
    """
    amplitudes = amplitudes or {"mast_frame": 12.0, "middle_guide": 25.0, "inner_guide": 40.0}
    release = pre_pull_time + RAMP_DELAY + RAMP_DURATION + hold
    n = int(round((release + sway_duration) * rate)) + 1
    t = np.arange(n) / rate
    release = round(release * rate) / rate  # on the sample grid, as the simulator's output
    shape = np.where(t < release, pull_shape(t, pre_pull_time + RAMP_DELAY),
                     free_decay(np.maximum(t - release, 0.0), frequency, damping_ratio))
    heights = {"mast_frame": 5200.0, "middle_guide": 8300.0, "inner_guide": 11400.0}
    reference, positions = {}, {}
    for k, m in enumerate(amplitudes):
        x0, z0 = 905.0 + 4.0 * k, heights.get(m, 6000.0 + 2000.0 * k)
        reference[m] = np.array([x0, z0])
        d = amplitudes[m] * shape
        raise_part = np.clip((t - pre_pull_time) / pre_pull_time, -1.0, 0.0) * 800.0
        positions[m] = np.column_stack([x0 + d, z0 - d ** 2 / (2 * z0) + raise_part])
    return AnalyticSwayResult(t, positions, pre_pull_time, release, reference, frequency,
                              damping_ratio, dict(amplitudes))


@dataclass
class SyntheticRecording:
    """What :func:`write_synthetic_recording` wrote, with the truth to compare against.

    release_time, pull_time : s from the file's start; release_frame : 1-based frame.
    rotation (3, 3), offset (3,) mm : capture = rotation @ model + offset.
    gaps : (recorded name, first 0-based row, length in frames).
    truth : the simulation's sway trace (``result.sway()``).
    """

    path: Path
    rate: float
    n_frames: int
    release_time: float
    release_frame: int
    pull_time: float
    marker_names: dict[str, str]
    rotation: np.ndarray
    offset: np.ndarray
    noise: float
    gaps: list[tuple[str, int, int]]
    truth: SwayTrace
    meta: dict = field(default_factory=dict)


def capture_rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Rotation (3, 3) of the capture frame: z-y-x Euler angles in degrees."""
    return Rotation.from_euler("ZYX", [yaw, pitch, roll], degrees=True).as_matrix()


def write_synthetic_recording(result, path: str | Path, *, idle: float = 2.0,
                              noise: float = 0.1, rotation_deg=(1.5, 0.4, -0.3),
                              offset=(1843.2, -612.5, 21.7), n_gaps: int = 3,
                              gap_frames: tuple[int, int] = (2, 5),
                              marker_names: dict[str, str] | None = None,
                              seed: int = 0, description: str | None = None,
                              gap_style: str = "empty", events: bool = False,
                              long_gap: tuple[str, float, float] | None = None
                              ) -> SyntheticRecording:
    """Write ``result`` (a simulation result) as a QTM 3D TSV recording.

    The recording starts ``idle`` s at the pre-pull equilibrium, then follows the
    simulation from ``pre_pull_time`` to its end.  Markers: model [x, y, z]
    (x, z from the simulation, y lateral) -> capture frame by
    ``capture_rotation(*rotation_deg)`` and ``offset`` (mm), plus Gaussian
    noise of std ``noise`` mm, rounded to 0.001 mm.  ``n_gaps`` gaps of
    ``gap_frames`` frames (written as empty cells, or "0.000" triplets with
    ``gap_style="zeros"``) fall at random rows away from the ends.  ``long_gap``
    = (model marker, start s, duration s) adds one more gap, for tests.
    ``events`` adds EVENT lines for the pull and the release.
    """
    path = Path(path)
    rng = np.random.default_rng(seed)
    names = {**DEFAULT_NAMES, **(marker_names or {})}
    recorded = result.recorded_positions()
    markers = [m for m in MODEL_MARKERS if m in recorded]
    t_sim, keep = _increasing(np.asarray(result.time, float))
    rate = float(round(1.0 / np.median(np.diff(t_sim)), 6))
    n_idle = int(round(idle * rate))
    n_sim = int(np.floor((t_sim[-1] - result.pre_pull_time) * rate + 1e-6)) + 1
    n = n_idle + n_sim
    t_file = np.arange(n) / rate
    t_script = np.maximum(t_file - n_idle / rate, 0.0) + result.pre_pull_time
    rot = capture_rotation(*rotation_deg)
    offset = np.asarray(offset, float)
    positions = {}
    for m in markers:
        xz = np.asarray(recorded[m], float)[keep]
        x = np.interp(t_script, t_sim, xz[:, 0])
        z = np.interp(t_script, t_sim, xz[:, 1])
        x[:n_idle], z[:n_idle] = result.reference[m][0], result.reference[m][1]
        model = np.column_stack([x, np.full(n, DEFAULT_LATERAL.get(m, 400.0)), z])
        positions[names[m]] = model @ rot.T + offset + rng.normal(0.0, noise, (n, 3))
    gaps = _add_gaps(positions, rate, n_gaps, gap_frames, rng)
    if long_gap is not None:
        model, start, duration = long_gap
        k0, k1 = int(round(start * rate)), int(round((start + duration) * rate))
        positions[names[model]][k0:k1] = np.nan
        gaps.append((names[model], k0, k1 - k0))
    release_time = n_idle / rate + (result.release_time - result.pre_pull_time)
    pull_time = n_idle / rate + RAMP_DELAY
    event_list = [("Pull", pull_time), ("Release", release_time)] if events else []
    text = format_qtm_tsv([names[m] for m in markers], positions, rate,
                          description=description or "mastsway synthetic sway test",
                          gap_style=gap_style, events=event_list)
    path.write_bytes(text.encode("ascii", errors="replace"))
    return SyntheticRecording(path, rate, n, release_time, int(round(release_time * rate)) + 1,
                              pull_time, {m: names[m] for m in markers}, rot, offset, noise,
                              gaps, result.sway())


def _increasing(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Strictly increasing times and the indices they come from: of samples sharing a
    time (a script step ending where the next begins) the last is kept."""
    rev = t[::-1]
    _, first_in_rev = np.unique(rev, return_index=True)
    idx = len(t) - 1 - first_in_rev
    return t[idx], idx


def _add_gaps(positions: dict[str, np.ndarray], rate: float, n_gaps: int,
              gap_frames: tuple[int, int], rng: np.random.Generator) -> list[tuple[str, int, int]]:
    """Blank ``n_gaps`` short runs of frames (NaN) at random, away from the first and
    last second; return them as (name, first row, length)."""
    names = list(positions)
    n = len(next(iter(positions.values())))
    gaps = []
    for _ in range(n_gaps):
        name = names[rng.integers(len(names))]
        length = int(rng.integers(gap_frames[0], gap_frames[1] + 1))
        start = int(rng.integers(int(rate), max(int(rate) + 1, n - int(rate) - length)))
        positions[name][start:start + length] = np.nan
        gaps.append((name, start, length))
    return gaps


def format_qtm_tsv(names: list[str], positions: dict[str, np.ndarray], rate: float, *,
                   description: str = "--", n_cameras: int = 11,
                   timestamp: datetime | None = None, gap_style: str = "empty",
                   events: list[tuple[str, float]] = ()) -> str:
    """A QTM 3D TSV export (text with CRLF line ends) of ``positions`` (mm, NaN gaps).

    The layout copies QTM's: the key lines NO_OF_FRAMES ... TRAJECTORY_TYPES,
    optional EVENT lines, the ``Frame Time NAME X ...`` row with a trailing tab,
    then one row per frame (frame from 1, time 5 decimals s, positions 3 decimals mm).
    """
    n = len(positions[names[0]])
    stamp = timestamp or datetime(2024, 5, 14, 10, 32, 7, 412000)
    header = [
        f"NO_OF_FRAMES\t{n}", f"NO_OF_CAMERAS\t{n_cameras}", f"NO_OF_MARKERS\t{len(names)}",
        f"FREQUENCY\t{rate:g}", "NO_OF_ANALOG\t0", "ANALOG_FREQUENCY\t0",
        f"DESCRIPTION\t{description}",
        f"TIME_STAMP\t{stamp:%Y-%m-%d, %H:%M:%S}.{stamp.microsecond // 1000:03d}\t"
        f"{2051.73268850 + 0.0:.8f}",
        "DATA_INCLUDED\t3D", "MARKER_NAMES\t" + "\t".join(names),
        "TRAJECTORY_TYPES\t" + "\t".join("Measured" for _ in names),
    ]
    header += [f"EVENT\t{name}\t{int(round(t * rate)) + 1}\t{t:.3f}" for name, t in events]
    columns = "Frame\tTime\t" + "\t".join(f"{nm} {ax}" for nm in names for ax in "XYZ") + "\t"
    data = np.column_stack([positions[nm] for nm in names])
    empty = "0.000" if gap_style == "zeros" else ""
    rows = []
    for k in range(n):
        cells = [empty if np.isnan(v) else f"{v:.3f}" for v in data[k]]
        rows.append(f"{k + 1}\t{k / rate:.5f}\t" + "\t".join(cells))
    return "\r\n".join(header + [columns] + rows) + "\r\n"
