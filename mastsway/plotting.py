"""Plots a person reads: sway traces like thesis Figures 5.1 and 7.2."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from mastsway.trace import SwayTrace  # noqa: E402

COLORS = {"mast_frame": "tab:blue", "middle_guide": "tab:orange", "inner_guide": "tab:green"}


def literal_text(fig) -> None:
    """Draw every title, axis label, legend entry and annotation of ``fig`` as written: names
    from files (a marker called ``$\\undefinedmacro$``) are never parsed as math text (which
    would fail or mislead); tick labels keep their own formatting."""
    from matplotlib.text import Text

    ticks = set()
    for ax in fig.axes:
        for axis in ax._axis_map.values() if hasattr(ax, "_axis_map") else (ax.xaxis, ax.yaxis):
            ticks.update(id(t) for t in axis.findobj(Text) if t is not axis.label)
    for text in fig.findobj(Text):
        if id(text) not in ticks:
            text.set_usetex(False)
            text.set_parse_math(False)


def tight_layout(fig) -> None:
    """``fig.tight_layout()`` (which measures, so parses, every text) after :func:`literal_text`."""
    literal_text(fig)
    fig.tight_layout()


def save_figure(fig, path, **kwargs) -> None:
    """``fig.savefig(path, **kwargs)`` with :func:`literal_text` applied first."""
    literal_text(fig)
    fig.savefig(path, **kwargs)


def plot_sway(trace: SwayTrace, path, title: str = "", compare: SwayTrace | None = None) -> None:
    """Deflection (mm) of each marker against time since release (s).

    With ``compare`` (e.g. a measurement) each marker gets its own panel with
    both traces, as in Figure 7.2; otherwise all markers share one axes.
    """
    markers = trace.markers
    if compare is None:
        fig, ax = plt.subplots(figsize=(9, 4.5))
        for m in markers:
            ax.plot(trace.time, trace.deflection[m], label=m.replace("_", " "), color=COLORS.get(m))
        ax.set_xlabel("time since release [s]")
        ax.set_ylabel("x deflection [mm]")
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.grid(alpha=0.3)
        ax.legend()
        ax.set_title(title)
    else:
        fig, axes = plt.subplots(len(markers), 1, figsize=(9, 2.6 * len(markers)), sharex=True)
        for ax, m in zip(list(axes) if len(markers) > 1 else [axes], markers):
            if m in compare.deflection:
                ax.plot(compare.time, compare.deflection[m], color="0.3", lw=1.0, label="measured")
            ax.plot(trace.time, trace.deflection[m], color=COLORS.get(m, "tab:red"), lw=1.3, label="simulated")
            ax.set_ylabel(f"{m.replace('_', ' ')}\n[mm]")
            ax.grid(alpha=0.3)
            ax.legend(loc="upper right")
        ax.set_xlabel("time since release [s]")
        fig.suptitle(title)
    tight_layout(fig)
    save_figure(fig, path, dpi=120)
    plt.close(fig)
