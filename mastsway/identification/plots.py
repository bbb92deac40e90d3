"""Plots of the identification: fit (like thesis Figure 7.2), J over the grid,
one-at-a-time sweeps (like Appendix B) and sensitivity indices.  PNG via Agg."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import cm, colors  # noqa: E402

from mastsway.plotting import save_figure  # noqa: E402
from mastsway.trace import MODEL_MARKERS, SwayTrace  # noqa: E402

LABELS = {"mast_frame": "Mast frame", "middle_guide": "Middle guide", "inner_guide": "Inner guide"}
UNITS = {"kappa": "N mm/rad", "c": "N mm s/rad"}
OUTLIER = 5.0   #: sweep traces beyond this multiple of the base run's peak are left off the axes


def _unit(name: str) -> str:
    return UNITS["kappa" if name.startswith("kappa") else "c"]


def _pretty(name: str) -> str:
    return name.replace("kappa", "κ")


def plot_fit(measurement: SwayTrace, simulated: SwayTrace, path, weights: dict[str, float],
             window: float, shift: float = 0.0, title: str = "",
             offsets: dict[str, float] | None = None) -> None:
    """Measured against simulated deflection (mm) of every marker both have, the
    window of the criterion shaded, the markers in J named with their weight;
    ``offsets``: fitted reference offsets b_m (mm), added to the simulation."""
    markers = [m for m in MODEL_MARKERS if m in measurement.deflection and m in simulated.deflection]
    fig, axes = plt.subplots(len(markers), 1, figsize=(10, 2.6 * len(markers) + 0.6),
                             sharex=True, squeeze=False, constrained_layout=True)
    t_end = min(float(measurement.time[-1]), max(window * 1.5, float(simulated.time[-1])))
    for ax, m in zip(axes[:, 0], markers):
        sel = measurement.time <= t_end
        ax.plot(measurement.time[sel], measurement.deflection[m][sel], color="0.15", lw=0.9,
                label="measured")
        b = (offsets or {}).get(m, 0.0)
        ax.plot(simulated.time + shift, simulated.deflection[m] + b, color="tab:red", lw=1.3,
                label="simulated" + (f" {b:+.3f} mm" if b else ""))
        ax.axvspan(0, window, color="tab:blue", alpha=0.06, lw=0)
        used = f"in J, w = {weights[m]:g}" if m in weights else "not in J"
        ax.set_title(f"{LABELS.get(m, m)} ({used})", fontsize=10, loc="left")
        ax.set_ylabel("deflection [mm]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=9)
    axes[-1, 0].set_xlabel("time since release [s]")
    if title:
        fig.suptitle(title, fontsize=11)
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_grid(grid, path, final: dict[str, float] | None = None, final_J: float | None = None,
              title: str = "") -> None:
    """J (eq. 7.1, mm^2) of every grid candidate against each free parameter (log
    axes), with the profile (lowest J per value), the best grid point and the
    refined optimum.  Candidates the screening stopped (``grid.screened``) are drawn
    apart, at their lower bound of J, and the profile is drawn through the candidates
    simulated in full only."""
    names = grid.names
    k = max(len(names), 1)
    cols = min(k, 2)
    rows = int(np.ceil(k / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.6 * rows), squeeze=False,
                             constrained_layout=True)
    finite = np.isfinite(grid.J)
    stopped = grid.screened if grid.screened is not None else np.zeros(grid.n, bool)
    ok = finite & ~stopped
    for idx, name in enumerate(names):
        ax = axes[idx // cols, idx % cols]
        x = grid.values[:, idx]
        if stopped.any():
            ax.scatter(x[stopped], grid.J[stopped], s=6, color="0.65", alpha=0.3, lw=0,
                       label=f"J ≥ (first {grid.screen:g} s only)")
        ax.scatter(x[ok], grid.J[ok], s=8, color="tab:blue", alpha=0.35, lw=0,
                   label="candidates" if not stopped.any() else "simulated in full")
        if (~finite).any():
            ymax = np.max(grid.J[finite]) if finite.any() else 1.0
            ax.scatter(x[~finite], np.full((~finite).sum(), ymax), marker="x", color="0.4", s=18,
                       label="failed")
        if stopped.any():    # a lower bound of the profile: the least of the J and bounds per value
            ub = np.unique(x[finite])
            ax.plot(ub, [grid.J[finite][x[finite] == u].min() for u in ub], color="0.45", lw=1.0, ls="--",
                    label="lowest J is at least (--screen 0: exact)")
        ux = np.unique(x[ok])
        ax.plot(ux, [grid.J[ok][x[ok] == u].min() for u in ux], color="tab:blue", lw=1.2,
                label="lowest J" if not stopped.any() else "lowest J simulated in full")
        ax.scatter([grid.best[name]], [grid.J[grid.best_index]], marker="*", s=140,
                   color="tab:orange", zorder=5, label="best grid point")
        if final is not None and final_J is not None:
            ax.scatter([final[name]], [final_J], marker="o", s=50, facecolor="none",
                       edgecolor="tab:red", lw=1.5, zorder=6, label="refined")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"{_pretty(name)} [{_unit(name)}]")
        ax.set_ylabel("J [mm²]")
        ax.grid(alpha=0.3, which="both")
    for idx in range(k, rows * cols):
        axes[idx // cols, idx % cols].axis("off")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title or f"Criterion over the grid ({grid.n} candidates"
                 + (f", {grid.simulated} simulated in full" if stopped.any() else "") + ")", fontsize=11)
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_sweep(sweep, base_trace: SwayTrace, path, markers: list[str], title: str = "") -> None:
    """Superposed sway traces (mm against s after release) for every value of one
    parameter, one panel per marker, coloured by value (log scale when the values
    span more than a decade); the base run dashed.  The axes cover the traces up to
    ``OUTLIER`` times the base run's peak (a mast that nearly tips over would
    flatten the rest); the panel title counts those beyond."""
    vals = np.array(sweep.values, float)
    log = vals.min() > 0 and vals.max() / vals.min() > 10
    norm = (colors.LogNorm if log else colors.Normalize)(vals.min(), vals.max())
    cmap = plt.get_cmap("viridis")
    fig, axes = plt.subplots(len(markers), 1, figsize=(10, 2.5 * len(markers) + 0.8),
                             sharex=True, squeeze=False, constrained_layout=True)
    for ax, m in zip(axes[:, 0], markers):
        base_peak = float(np.max(np.abs(base_trace.deflection[m]))) or 1.0
        peaks, outside = [base_peak], 0
        for v, ev in zip(sweep.values, sweep.evaluations):
            if ev.ok:
                x = ev.trace.deflection[m]
                ax.plot(ev.trace.time, x, color=cmap(norm(v)), lw=1.0)
                peak = float(np.max(np.abs(x)))
                if peak <= OUTLIER * base_peak:
                    peaks.append(peak)
                else:
                    outside += 1
        ax.plot(base_trace.time, base_trace.deflection[m], color="k", lw=0.8, ls="--",
                label="base")
        ax.set_ylim(-1.08 * max(peaks), 1.08 * max(peaks))
        note = f"  ({outside} trace{'s' * (outside > 1)} beyond the axes)" if outside else ""
        ax.set_title(LABELS.get(m, m) + note, fontsize=10, loc="left")
        ax.set_ylabel("deflection [mm]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time since release [s]")
    bar = fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), ax=axes[:, 0], pad=0.01)
    bar.set_label(f"{_pretty(sweep.parameter)} [{_unit(sweep.parameter)}]")
    failed = sum(not e.ok for e in sweep.evaluations)
    fig.suptitle(title or f"One-at-a-time: {_pretty(sweep.parameter)}"
                 + (f" ({failed} failed)" if failed else ""), fontsize=11)
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_sensitivity(result, path, title: str = "") -> None:
    """:func:`sensitivity_figure` saved as PNG."""
    fig = sensitivity_figure(result, title)
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def sensitivity_figure(result, title: str = ""):
    """Bar chart of the sensitivity indices (Morris mu* relative to the largest, or
    Sobol ST and S1), the no-effect threshold dashed, no-effect bars grey; failed
    simulations and dropped groups written on the chart, with "NO CONCLUSION" when
    too many were lost to judge (:attr:`SensitivityResult.conclusive`)."""
    names = result.names
    fig, ax = plt.subplots(figsize=(7, 0.5 * len(names) + 1.8), constrained_layout=True)
    y = np.arange(len(names))
    if result.method == "morris":
        top = max(result.indices[n]["mu_star"] for n in names) or 1.0
        vals = np.array([result.indices[n]["relative"] for n in names])
        err = np.array([result.indices[n]["mu_star_conf"] for n in names]) / top
        label = "μ* / max μ*  (Morris)"
    else:
        vals = np.array([result.indices[n]["ST"] for n in names])
        err = np.array([result.indices[n]["ST_conf"] for n in names])
        ax.scatter([result.indices[n]["S1"] for n in names], y, color="k", s=14, zorder=4,
                   label="S1")
        label = "total-order index ST  (Sobol)"
    col = ["0.7" if n in result.no_effect else "tab:blue" for n in names]
    ax.barh(y, np.maximum(vals, 1e-12), xerr=err, color=col, capsize=2)
    ax.axvline(result.threshold, color="tab:red", ls="--", lw=1, label="no-effect threshold")
    ax.set_yticks(y, [_pretty(n) + ("  (no effect)" if n in result.no_effect else "") for n in names])
    ax.set_xscale("log")
    ax.set_xlim(left=min(result.threshold / 10, max(vals.min(), 1e-9)))
    ax.set_xlabel(label)
    ax.legend(fontsize=8, loc="lower right")
    heading = title or f"Sensitivity of {result.output} ({result.evaluations} simulations)"
    if result.failed:   # failures and dropped groups are shown where the result is
        heading += (f"\n{result.failed} of {result.evaluations} simulations failed, "
                    f"{result.dropped} of {result.groups} {result.group_name} dropped")
        if not result.conclusive:
            heading += "\nNO CONCLUSION: too many lost to tell which parameters have no effect"
    ax.set_title(heading, fontsize=10, color="black" if result.conclusive else "tab:red")
    return fig
