"""Reach and lift commands, unshaped and shaped, through the nonlinear mast: residual sway and robustness.

A command is a trapezoid (:meth:`Profile.trapezoid`) of the reach carriage's
x (``reach``: the ``base_x`` motion) or of the fork height (``lift``: the
``lift`` motion), in mm, starting ``LEAD`` s after the sway test's pre-pull
equilibrium (locks released, pull off, clearance as in the model).  The mast is
simulated through the command and a residual window after its end; the
*residual sway* of a marker is the largest |x - x_final| in that window (mm,
x relative to the reach carriage, x_final its value at the static
equilibrium after the command: after a lift the mast stands at another height).
"""
from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mastsway.runtime.budget import check_seconds
from mastsway.errors import MastswayInputError
from mastsway.export.driven import DrivenRun, relative_marker_x
from mastsway.export.shaping import Shaper, design, vibration_ratio
from mastsway.export.statespace import linear_model
from mastsway.model.parameters import Parameters
from mastsway.model.system import MastSystem
from mastsway.physics.profiles import Profile
from mastsway.simulation.modes import LinearValidityWarning
from mastsway.simulation.simulate import Simulation
from mastsway.simulation.checkpoint import SwayCheckpoint

AXES = {"reach": "base_x", "lift": "lift"}
LEAD = 0.5          #: s between the equilibrium and the start of the command
DTOUT = 1 / 60      #: s, output interval (the measurements' 60 Hz)


@dataclass(frozen=True)
class Command:
    """A trapezoid move: axis (reach or lift), distance mm, v_max mm/s, a_max mm/s^2."""

    axis: str
    distance: float
    v_max: float
    a_max: float

    def profile(self, t0: float = 0.0) -> Profile:
        if self.axis not in AXES:
            raise MastswayInputError.of("axis", f"{self.axis}", f"unknown (known: {', '.join(AXES)})")
        if not (self.v_max > 0 and self.a_max > 0):
            raise MastswayInputError(f"--v-max {self.v_max:g}, --a-max {self.a_max:g}: must be > 0")
        return Profile.trapezoid(t0, self.distance, self.v_max, self.a_max)


@dataclass
class CommandRun:
    """One command through the mast: name ("unshaped", "ZV", "ZVD"); its profile (command time, s);
    duration s; time (n,) s from the command start; deflection marker -> (n,) mm from the final
    equilibrium; residual marker -> mm (largest |deflection| in the window after the command)."""

    name: str
    profile: Profile
    duration: float
    time: np.ndarray
    deflection: dict
    residual: dict


def sway_mode(system: MastSystem, parameters: Parameters) -> tuple[float, float]:
    """(frequency Hz, damping ratio) of the linear model's first oscillating mode at the configuration
    (the shaper's design point; the linear model's validity warnings are not shown, the shaped
    command is simulated on the nonlinear mast)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LinearValidityWarning)
        lm = linear_model(system, parameters, ["base_x"], ["markers"])
    if lm.frequencies.size == 0:
        raise MastswayInputError(f"shape: at height={system.height:g} mm, load={system.load:g} kg the mast does "
                                 f"not oscillate (every mode overdamped): no shaper to design")
    return float(lm.frequencies[0]), float(lm.damping_ratios[0])


def run_command(system: MastSystem, parameters: Parameters, command: Command, profile: Profile, name: str,
                window: float, rtol: float | None = None) -> CommandRun:
    """Simulate ``profile`` (command time, starting at 0) on ``command.axis`` and measure the residual."""
    test = SwayCheckpoint(system)
    pre, _ = test.equilibria(parameters)
    sw = test.switches
    sw[system.km.sw_pull] = 0.0
    t0 = test.t_unlock
    start = t0 + LEAD
    duration = LEAD + profile.t_end + window
    motion = {AXES[command.axis]: profile.shifted(start)}
    run = DrivenRun(system, parameters, pre[:system.ndof], t0, sw, rtol)
    out = run.run(duration, DTOUT, motions=motion)
    moved = system.with_motions(**motion)
    t_final = float(out.time[-1])
    final = Simulation(moved, parameters, [], rtol=rtol).static(t_final, out.states[-1], sw)
    par = parameters.si()
    x_final = relative_marker_x(moved, np.array([t_final]), final[None], sw, par)
    x_start = relative_marker_x(system, np.array([t0]), pre[None], sw, par)
    defl = {m: out.markers[m] - (x_final[m][0] - x_start[m][0]) for m in out.markers}
    t = out.time - start
    after = t >= profile.t_end - 1e-9
    return CommandRun(name, profile, profile.t_end, t, defl,
                      {m: float(np.abs(d[after]).max()) for m, d in defl.items()})


@dataclass
class ShapingStudy:
    """Unshaped and shaped runs at the design point and, optionally, off it (robustness)."""

    height: float
    load: float
    command: Command
    frequency: float
    damping_ratio: float
    mode_source: str
    shapers: list
    runs: list
    robustness: list = field(default_factory=list)

    @property
    def marker(self) -> str:
        """The marker the headline figures use: the one swinging most without shaping."""
        plain = self.runs[0].residual
        return max(plain, key=plain.get)

    def as_json(self) -> dict:
        m = self.marker
        plain = self.runs[0]
        return {"height": self.height, "load": self.load, "axis": self.command.axis,
                "command": vars(self.command), "frequency_hz": self.frequency, "damping_ratio": self.damping_ratio,
                "mode_from": self.mode_source, "marker": m,
                "shapers": [{"name": s.name, "times_s": s.times.tolist(), "amplitudes": s.amplitudes.tolist()}
                            for s in self.shapers],
                "runs": [{"name": r.name, "duration_s": r.duration, "time_cost_s": r.duration - plain.duration,
                          "residual_mm": r.residual, "residual_ratio": r.residual[m] / plain.residual[m]}
                         for r in self.runs],
                "robustness": self.robustness}


def study(system: MastSystem, parameters: Parameters, command: Command, names=("zv", "zvd"),
          mode: tuple[float, float] | None = None, window: float | None = None, rtol: float | None = None,
          off_design: list[tuple[str, float, MastSystem, Parameters]] = (),
          progress: Callable[[str], None] | None = None) -> ShapingStudy:
    """Design the shapers on the first mode (or ``mode`` = (Hz, zeta) from a fit), run them, and
    re-run them unchanged on the ``off_design`` configurations (label, value, system, parameters).
    ``progress(text)`` is told before each simulation ("3 of 15: ZV, load 750")."""
    source = "given" if mode is not None else "linear model, first mode"
    f, zeta = mode if mode is not None else sway_mode(system, parameters)
    shapers: list[Shaper] = [design(n, f, zeta) for n in names]
    if window is not None:
        check_seconds(window, f"shape: window = {window:g} s")
    window = window if window is not None else 3.0 / f
    base = command.profile()
    profiles = [("unshaped", base)] + [(s.name, s.shape(base)) for s in shapers]
    longest = LEAD + max(p.t_end for _, p in profiles) + window
    check_seconds(longest, f"shape: the commands and the residual window ({window:.3g} s) of a "
                           f"{f:.3g} Hz mode last {longest:.3g} s")
    total, done = len(profiles) * (1 + len(off_design)), iter(range(1, 10 ** 9))

    def run(sys_r, par_r, p, n, where):
        if progress is not None:
            progress(f"{next(done)} of {total}: {n}{where}")
        return run_command(sys_r, par_r, command, p, n, window, rtol)

    runs = [run(system, parameters, p, n, "") for n, p in profiles]
    result = ShapingStudy(system.height, system.load, command, f, zeta, source, shapers, runs)
    marker = result.marker
    for label, value, sys_v, par_v in off_design:
        f_v = sway_mode(sys_v, par_v)[0]
        row = {"vary": label, "value": value, "frequency_hz": f_v, "frequency_ratio": f_v / f}
        plain = None
        for n, p in profiles:
            r = run(sys_v, par_v, p, n, f", {label} {value:g}").residual[marker]
            plain = r if plain is None else plain
            row[f"residual_mm_{n}"] = r
            row[f"ratio_{n}"] = r / plain
        row.update({f"linear_ratio_{s.name}": float(vibration_ratio(s, f_v, zeta)[0]) for s in shapers})
        result.robustness.append(row)
    return result
