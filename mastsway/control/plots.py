"""Open and closed loop of one scenario in one figure: the sway above the correction."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

CHANNELS = ("inner_guide", "load")


def plot_loops(open_run, closed_run, path, band: float = 10.0, title: str = "") -> None:
    """Inner guide and load deflection (mm) open vs closed loop; the correction's acceleration
    (mm/s^2) and position (mm) below; time from the start of the motion (s)."""
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True, gridspec_kw={"height_ratios": [2.4, 1, 1]})
    t0, t1 = closed_run.result.window
    horizon = closed_run.result.time[-1] - t0
    for run, style, label in ((open_run, "-", "open loop"), (closed_run, "-", "closed loop")):
        res = run.result
        keep = (res.time >= t0 - 0.5) & (res.time <= t0 + horizon)
        for ch, alpha in zip(CHANNELS, (1.0, 0.6)):
            if ch in res.deflection:
                axes[0].plot(res.time[keep] - t0, res.deflection[ch][keep], style, alpha=alpha,
                             label=f"{ch}, {label}")
    for y in (band, -band):
        axes[0].axhline(y, color="grey", lw=0.6, ls=":")
    axes[0].axvline(t1 - t0, color="grey", lw=0.6)
    axes[0].set_ylabel("x deflection [mm]")
    axes[0].legend(loc="upper right", fontsize=8)
    act = closed_run.actuator
    ts = act.time[:-1] - t0
    axes[1].step(ts, act.u, where="post")
    axes[1].set_ylabel("correction accel [mm/s²]")
    axes[2].plot(act.time - t0, act.position)
    axes[2].set_ylabel("correction [mm]")
    axes[2].set_xlabel("time from the start of the motion [s]")
    fig.suptitle(title or "sway, open and closed loop")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
