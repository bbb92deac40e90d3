"""Plots of sway characteristics: the trace, its fitted damped sinusoid and envelope,
the peaks of the log decrement, and zeta against amplitude (thesis section 8.2)."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mastsway.measurements.characteristics import SwayCharacteristics  # noqa: E402
from mastsway.plotting import save_figure  # noqa: E402
from mastsway.trace import SwayTrace  # noqa: E402

COLORS = {"mast_frame": "tab:blue", "middle_guide": "tab:orange", "inner_guide": "tab:green"}


def plot_characteristics(trace: SwayTrace, results: dict[str, SwayCharacteristics], path,
                         extraction=None, title: str = "") -> None:
    """Save a PNG: optionally the whole recording with pull, release and reference
    window (``extraction``, a :class:`~mastsway.measurements.preprocess.SwayExtraction`),
    then per marker the trace (mm vs s since release) with the fit and its envelope,
    and zeta per period against amplitude."""
    markers = list(results)
    rows = len(markers) + (extraction is not None)
    fig = plt.figure(figsize=(11, 2.8 * rows + 0.4), constrained_layout=True)
    grid = fig.add_gridspec(rows, 4)
    row = 0
    if extraction is not None:
        _overview(fig.add_subplot(grid[0, :]), extraction, markers)
        row = 1
    t_fine = np.linspace(trace.time[0], trace.time[-1], 2000)
    for k, m in enumerate(markers):
        r = results[m]
        ax = fig.add_subplot(grid[row + k, :3])
        color = COLORS.get(m, "tab:red")
        ax.plot(trace.time, trace.deflection[m], ".", ms=2.5, color="0.35", label="trace")
        ax.plot(t_fine, r.fit(t_fine), color=color, lw=1.2, label="damped-sine fit")
        env = r.fit.envelope(t_fine)
        ax.plot(t_fine, r.fit.offset + env, "--", color=color, lw=0.9, label="envelope")
        ax.plot(t_fine, r.fit.offset - env, "--", color=color, lw=0.9)
        if len(r.logdec.peak_times):
            ax.plot(r.logdec.peak_times, r.logdec.peak_values + r.fit.offset, "v", ms=5,
                    mfc="none", color="k", label="peaks (log decrement)")
        ax.axhline(0.0, color="0.7", lw=0.7)
        ax.set_ylabel(f"{m.replace('_', ' ')}\nx deflection [mm]")
        ax.grid(alpha=0.3)
        swing = (f"f = {r.frequency:.3f} Hz, ζ = {r.damping_ratio:.4f} (fit), {r.damping_ratio_logdec:.4f} "
                 f"(log dec.)" if r.oscillates else "overdamped / no oscillation")
        ax.set_title(f"{m.replace('_', ' ')}: {swing}, deflection {r.deflection:.1f} mm, settling "
                     f"{r.settling_time:.1f} s ({r.settling_method})", fontsize=9, loc="left")
        if k == 0:
            ax.legend(loc="upper right", fontsize=8, ncol=2)
        if k == len(markers) - 1:
            ax.set_xlabel("time since release [s]")
        ax2 = fig.add_subplot(grid[row + k, 3])
        if r.amplitude_dependence:
            amp, zeta = np.array(r.amplitude_dependence).T
            ax2.plot(amp, zeta, "o", color=color, ms=4)
        ax2.axhline(r.damping_ratio, color="0.4", lw=0.8, ls=":", label="fit ζ")
        ax2.set_xlabel("amplitude [mm]")
        ax2.set_ylabel("ζ per period")
        ax2.grid(alpha=0.3)
        ax2.legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title, fontsize=10)
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def _overview(ax, extraction, markers: list[str]) -> None:
    """The whole recording: deflection (mm) vs file time (s) with the detected events."""
    t = extraction.time - extraction.time[0]
    t0 = extraction.time[0]
    for m in markers:
        if m in extraction.deflection:
            ax.plot(t, extraction.deflection[m], lw=0.9, color=COLORS.get(m),
                    label=m.replace("_", " "))
    if extraction.reference_window is not None:
        a, b = extraction.reference_window
        ax.axvspan(a - t0, b - t0, color="0.85", label="reference (equilibrium)")
    ev = extraction.events
    ax.axvline(ev.pull_time - t0, color="tab:purple", ls="--", lw=1, label="pull")
    ax.axvline(ev.release_time - t0, color="tab:red", ls="--", lw=1, label="release")
    window = extraction.trace.time[-1]
    ax.axvspan(ev.release_time - t0, ev.release_time - t0 + window, color="tab:red",
               alpha=0.06, label="fit window")
    ax.set_xlabel("time from the start of the file [s]")
    ax.set_ylabel("deflection [mm]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8, ncol=3)
    ax.set_title(f"{extraction.source}: release at {ev.release_time - t0:.3f} s", fontsize=9,
                 loc="left")
