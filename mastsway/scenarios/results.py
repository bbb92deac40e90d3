"""Results of a scenario run: sway relative to the reach carriage, in thesis units.

:class:`ScenarioResult` wraps a :class:`~mastsway.simulation.results.SimulationResult`
with the scenario's motions.  For every marker and the load (its centre of
mass) it gives the position in the reach carriage's own coordinates (model
coordinates, mm: the base translation and pitch are taken out, so a point
fixed to the reach carriage stays put), the x deflection there relative to
the start of the motion (mm), the absolute (global) positions (mm), and the
sway metrics of :mod:`mastsway.scenarios.metrics`.

Relative to the floor (what rack clearance needs) a point is at its global
position less the base's translation x(t), z(t) (the truck's travel and the
floor's rise under the pitch pivot), its pitch kept: on a floor slope or in a
braking dive the whole mast tilts with the chassis, which the reach carriage's
frame takes out.  ``floor_deflection`` and the metrics' ``peak_floor`` and
``residual_floor`` are that trace's.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mastsway.scenarios.metrics import DEFAULT_BAND, SwayMetrics, sway_metrics
from mastsway.scenarios.motions import Motions

LOAD = "load"


@dataclass
class ScenarioResult:
    """A scenario run.

    time: (N,) s script time of the output samples (block boundaries once);
    base: (N, 3) reach-carriage [x mm, z mm, pitch rad]; fork_height: (N,) mm
    commanded; relative / absolute: channel -> (N, 2) [x, z] mm in
    reach-carriage / global coordinates (markers, then "load"); deflection:
    channel -> (N,) mm, relative x minus its value at ``window[0]`` (sample
    ``reference_index``);
    joint_angles: (N, n) rad; chain_tensions: name -> (N,) N; window:
    (start, end) s of the motion; metrics: channel -> SwayMetrics;
    floor_deflection: channel -> (N,) mm, x relative to the floor (module doc)
    minus its value at ``window[0]``.
    """

    scenario: str
    height: float
    load: float
    constants: dict
    motions: Motions
    time: np.ndarray
    base: np.ndarray
    fork_height: np.ndarray
    relative: dict
    absolute: dict
    deflection: dict
    joint_angles: np.ndarray
    chain_tensions: dict
    window: tuple[float, float]
    reference_index: int = 0
    metrics: dict = field(default_factory=dict)
    simulation: object = None
    floor_deflection: dict = field(default_factory=dict)

    @classmethod
    def from_simulation(cls, scenario: str, constants: dict, motions: Motions, sim,
                        band: float = DEFAULT_BAND, window: tuple[float, float] | None = None) -> "ScenarioResult":
        """Post-process ``sim`` (SimulationResult of the bound system); ``window``: the motion's
        (start, end) s when it is not that of ``motions`` (a controller's correction added to them)."""
        keep = _last_of_equal_times(sim.time)
        t = sim.time[keep]
        absolute = {m: xz[keep] for m, xz in sim.marker_positions.items()}
        if LOAD in sim.body_positions:
            absolute[LOAD] = sim.body_positions[LOAD][keep, :2]
        relative = {m: motions.to_carriage(t, xz) for m, xz in absolute.items()}
        window = window if window is not None else motion_window(motions, sim)
        i0 = max(int(np.searchsorted(t, window[0] + 1e-9)) - 1, 0)
        deflection = {m: xz[:, 0] - xz[i0, 0] for m, xz in relative.items()}
        base = np.column_stack(motions.base_pose(t))
        out = cls(scenario, float(sim.system.height), float(sim.system.load), constants, motions, t, base,
                  sim.system.height + motions.channel("lift", t), relative, absolute, deflection,
                  sim.joint_angles[keep], {c: v[keep] for c, v in sim.chain_tensions.items()}, window,
                  i0, simulation=sim)
        bx = motions.channel("x", t)
        out.floor_deflection = {m: (xz[:, 0] - bx) - (xz[i0, 0] - bx[i0]) for m, xz in absolute.items()}
        out.metrics = {m: sway_metrics(m, t, d, window[0], window[1], band).with_floor(
            sway_metrics(m, t, out.floor_deflection[m], window[0], window[1], band))
            for m, d in deflection.items()}
        return out

    @property
    def channels(self) -> list[str]:
        return list(self.relative)

    def trace_table(self) -> tuple[list[str], np.ndarray]:
        """``time`` (s, script time) and each marker's x in reach-carriage coordinates (mm)."""
        markers = [m for m in self.channels if m != LOAD]
        return ["time", *markers], np.column_stack([self.time] + [self.relative[m][:, 0] for m in markers])

    def write_trace(self, path) -> None:
        """The trace CSV: time (s from the start of the script), marker x relative to the reach carriage (mm)."""
        cols, data = self.trace_table()
        np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.6f")

    def summary(self) -> dict:
        """JSON-ready: configuration, scenario constants, motion window, metrics per channel."""
        from mastsway.files.jsonsafe import json_safe

        return json_safe({"scenario": self.scenario, "height": self.height, "load": self.load,
                          "constants": self.constants, "motion_start": self.window[0],
                          "motion_end": self.window[1],
                          "metrics": {m: v.to_dict() for m, v in self.metrics.items()}})


def motion_window(motions: Motions, sim) -> tuple[float, float]:
    """(start, end) s of what the scenario does to the mast.

    The span in which a prescribed motion accelerates; without motions, the
    pull and its release (pre-pull equilibrium to release); else the last
    output time (everything before is set-up).
    """
    span = motions.active
    if span is not None:
        return span
    if sim.release_time is not None:
        start = sim.pre_pull_time if sim.pre_pull_time is not None else sim.release_time
        return float(start), float(sim.release_time)
    return float(sim.time[-1]), float(sim.time[-1])


def _last_of_equal_times(time: np.ndarray) -> np.ndarray:
    """Indices of the samples, the later one where a block boundary repeats a time."""
    time = np.asarray(time)
    if time.size == 0:
        return np.zeros(0, dtype=int)
    later_equal = np.r_[time[1:] <= time[:-1] + 1e-12, False]
    return np.flatnonzero(~later_equal)


def peak_summary(metrics: dict[str, SwayMetrics]) -> str:
    """One line per channel for the terminal."""
    lines = [f"{'channel':<14}{'peak [mm]':>11}{'residual [mm]':>15}{'settling [s]':>14}"
             f"{'peak floor [mm]':>17}   residual sway"]
    for m, v in metrics.items():
        res = "-" if v.residual_amplitude is None else f"{v.residual_amplitude:.2f}"
        settle = ("not settled" if v.settling_time is None and v.residual_amplitude is not None
                  else "-" if v.settling_time is None else f"{v.settling_time:.2f}")
        floor = "-" if v.peak_floor is None else f"{v.peak_floor:.2f}"
        lines.append(f"{m:<14}{v.peak_deflection:>11.2f}{res:>15}{settle:>14}{floor:>17}   {v.describe()}")
    return "\n".join(lines)
