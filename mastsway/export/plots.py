"""Figures of a shaping study: commands and sway side by side, robustness."""
from __future__ import annotations

import numpy as np

from mastsway.export.commands import ShapingStudy
from mastsway.export.shaping import vibration_ratio
from mastsway.plotting import COLORS, plt, save_figure, tight_layout


def plot_shaping(result: ShapingStudy, path) -> None:
    """One column per run (unshaped, ZV, ZVD): the command (mm) above, the marker sway (mm) below."""
    runs = result.runs
    fig, axes = plt.subplots(2, len(runs), figsize=(4.2 * len(runs), 6.0), sharex=True, sharey="row", squeeze=False)
    t_max = max(r.time[-1] for r in runs)
    unit = "reach x" if result.command.axis == "reach" else "fork height change"
    for k, r in enumerate(runs):
        t = np.linspace(0.0, t_max, 600)
        axes[0, k].plot(t, r.profile.evaluate(t)[0], color="k")
        axes[0, k].set_title(f"{r.name}: command {r.duration:.2f} s")
        for m, d in r.deflection.items():
            axes[1, k].plot(r.time, d, color=COLORS.get(m), lw=1.1,
                            label=f"{m.replace('_', ' ')}: residual {r.residual[m]:.2f} mm")
        axes[1, k].axvline(r.duration, color="0.5", ls="--", lw=0.8)
        axes[1, k].legend(fontsize=7, loc="upper right")
        axes[1, k].set_xlabel("time from command start [s]")
        for ax in axes[:, k]:
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel(f"{unit} [mm]")
    axes[1, 0].set_ylabel("x deflection from final equilibrium [mm]")
    fig.suptitle(f"{result.command.axis} {result.command.distance:g} mm at h = {result.height:g} mm, "
                 f"m = {result.load:g} kg; shapers on {result.frequency:.3f} Hz, zeta {result.damping_ratio:.3f}")
    tight_layout(fig)
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_robustness(result: ShapingStudy, path) -> None:
    """Residual relative to the unshaped command against the varied load or height (left), and
    against the sway-frequency ratio with the linear sensitivity curves (right)."""
    rows = result.robustness
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
    names = [s.name for s in result.shapers]
    values = [r["value"] for r in rows]
    for n in names:
        left.plot(values, [100 * r[f"ratio_{n}"] for r in rows], "o-", label=n)
        right.plot([r["frequency_ratio"] for r in rows], [100 * r[f"ratio_{n}"] for r in rows], "o", label=f"{n} mast")
    ratio = np.linspace(0.5, 1.5, 201)
    for s in result.shapers:
        right.plot(ratio, 100 * vibration_ratio(s, ratio * result.frequency, result.damping_ratio), lw=1.0,
                   label=f"{s.name} linear mode")
    unit = "kg" if rows and rows[0]["vary"] == "load" else "mm"
    left.axvline(result.load if unit == "kg" else result.height, color="0.5", ls="--", lw=0.8)
    left.set_xlabel(f"{rows[0]['vary'] if rows else 'load'} [{unit}] (design point dashed)")
    right.set_xlabel("sway frequency / design frequency")
    for ax in (left, right):
        ax.set_ylabel(f"residual sway, % of unshaped ({result.marker.replace('_', ' ')})")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    tight_layout(fig)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
