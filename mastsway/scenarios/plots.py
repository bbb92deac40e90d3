"""Figures of a scenario run: motions above the sway, and an animated side view.

:func:`plot_scenario` draws the prescribed base and lift motions (only the
channels that move) above the x deflection of every marker and the load
relative to the reach carriage.  :func:`animate_scenario` writes a GIF of the
mast seen from the side (x forward, z up, mm) in which the deflections
relative to the reach carriage are exaggerated by a factor written on every
frame; the base pose (translation and pitch) is drawn true (the view follows a
truck that travels more than 2 m).
"""
from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.lines  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402

from mastsway.plotting import COLORS, save_figure, tight_layout  # noqa: E402
from mastsway.scenarios.results import ScenarioResult  # noqa: E402

MOTION_AXES = {"x": ("base x [mm]", 1.0), "z": ("base z [mm]", 1.0), "pitch": ("base pitch [mrad]", 1e3),
               "lift": ("fork height [mm]", None)}
MAST_BODIES = ("mast_frame", "middle_guide", "inner_guide")
CARRIAGE_BOX = [(450.0, 0.0), (960.0, 0.0), (960.0, 700.0), (450.0, 700.0), (450.0, 0.0)]  # mm, ASSUMPTION (drawing only)
FORK_SHAPE = [(930.0, 1100.0), (930.0, 100.0), (2300.0, 100.0)]                        # mm, drawing only
LOAD_HALF = (600.0, 500.0)   # mm, the 1200 x 1000 mm box of the load's inertia assumption
FOLLOW_TRAVEL = 2000.0       # mm: base travel beyond which the animation follows the truck


def plot_scenario(res: ScenarioResult, path, title: str = "") -> None:
    """PNG: moving base/lift channels on top, the sway (x deflection, mm) below."""
    moving = [k for k, p in res.motions.profiles.items() if np.ptp(p.evaluate(res.time)[0]) > 0]
    ratios = [1.0] * len(moving) + [2.6]
    fig, axes = plt.subplots(len(ratios), 1, figsize=(9, 2.0 * len(moving) + 4.2), sharex=True,
                             gridspec_kw={"height_ratios": ratios}, squeeze=False)
    axes = axes[:, 0]
    t0, t1 = res.window
    shown = res.time >= max(res.time[0], t0 - 1.0) - 1e-9
    for ax, name in zip(axes, moving):
        label, scale = MOTION_AXES[name]
        y = res.fork_height if name == "lift" else res.motions.channel(name, res.time) * scale
        ax.plot(res.time[shown], y[shown], color="0.2", lw=1.2)
        ax.set_ylabel(label)
    ax = axes[-1]
    for m, d in res.deflection.items():
        ax.plot(res.time[shown], d[shown], lw=1.2, color=COLORS.get(m, "tab:red" if m == "load" else None),
                label=m.replace("_", " "))
    main = max(res.metrics.values(), key=lambda v: abs(v.peak_deflection), default=None)
    if main is not None and main.rest_value is not None:
        ax.axhspan(main.rest_value - main.band, main.rest_value + main.band, color="0.85", zorder=0,
                   label=f"settling band ±{main.band:g} mm ({main.channel.replace('_', ' ')})")
    ax.set_ylabel("x deflection relative to\nthe reach carriage [mm]")
    ax.set_xlabel("script time [s]")
    ax.legend(loc="upper right", fontsize=8)
    for a in axes:
        a.axvspan(t0, t1, color="tab:blue", alpha=0.07, lw=0)
        a.grid(alpha=0.3)
    axes[0].set_xlim(max(res.time[0], t0 - 1.0), res.time[-1])
    fig.suptitle(title or f"{res.scenario}: h = {res.height / 1000:g} m, load = {res.load:g} kg")
    tight_layout(fig)
    save_figure(fig, path, dpi=110)
    plt.close(fig)


#: share of the mast's height the largest exaggerated deflection is drawn as in the side view
SHOWN_SHARE = 0.3


def exaggeration(res: ScenarioResult, shown: float | None = None) -> float:
    """A round factor (1, 2, 5 x 10^n, at most 1000) that shows the largest deflection as about
    ``shown`` mm; default :data:`SHOWN_SHARE` of the highest marker's height, so that a sway of
    a few hundredths of the height is plainly visible beside the mast."""
    peak = max((abs(v.peak_deflection) for v in res.metrics.values()), default=0.0)
    if peak <= 0:
        return 1.0
    if shown is None:
        top = max((float(np.max(v[:, 1])) for v in res.absolute.values()), default=0.0)
        shown = SHOWN_SHARE * max(top, 1000.0)
    raw = shown / peak
    mag = 10 ** math.floor(math.log10(raw))
    factor = max(f * mag for f in (1, 2, 5) if f * mag <= raw) if raw >= 1 else 1.0
    return float(min(max(factor, 1.0), 1000.0))


def side_view_lines(res: ScenarioResult, i: int, factor: float) -> dict[str, np.ndarray]:
    """Global (x, z) mm polylines of reach carriage, mast parts, forks and load at sample i.

    In the reach carriage's coordinates each point's x deflection from the
    start of the motion (sample ``res.reference_index``, as the metrics count
    it) is multiplied by ``factor``; z and the base pose are drawn true.
    """
    t = res.time[i:i + 1]
    lines = {"reach_carriage": _carriage_to_global(res, t, np.array(CARRIAGE_BOX))}
    now, ref = _carriage_outlines(res, i), _carriage_outlines(res, res.reference_index)
    for b, rel in now.items():
        rel[:, 0] = ref[b][:, 0] + factor * (rel[:, 0] - ref[b][:, 0])
        lines[b] = _carriage_to_global(res, t, rel)
    return lines


def _carriage_outlines(res: ScenarioResult, i: int) -> dict[str, np.ndarray]:
    """Outline points of the moving bodies at sample i in reach-carriage coordinates, mm."""
    model = res.simulation.system.model.data
    bodies = res.simulation.body_positions
    t = res.time[i:i + 1]
    keep = _sample_index(res, i)
    out = {}
    for b in (*MAST_BODIES, "forks", "load"):
        if b not in bodies:
            continue
        pts = _body_outline(model, b)
        cm0 = np.array([model["bodies"][b]["cm"][0], model["bodies"][b]["cm"][2]])
        x, z, phi = bodies[b][keep]
        c, s = math.cos(phi), math.sin(phi)
        d = pts - cm0
        glob = np.column_stack([x + c * d[:, 0] + s * d[:, 1], z - s * d[:, 0] + c * d[:, 1]])
        out[b] = res.motions.to_carriage(np.repeat(t, len(pts)), glob)
    return out


def animate_scenario(res: ScenarioResult, path, fps: float = 10.0, max_frames: int = 240,
                     factor: float | None = None) -> float:
    """Write an animated GIF of the side view; returns the exaggeration factor used.

    The axes are drawn once; each frame redraws only the moving lines onto
    that background (Agg blitting) and Pillow writes the frames.
    """
    from PIL import Image

    factor = exaggeration(res) if factor is None else factor
    rate = 1.0 / float(np.median(np.diff(res.time)))
    first = int(np.searchsorted(res.time, res.window[0] - 0.5))
    stride = max(1, int(round(rate / fps)), math.ceil((len(res.time) - first) / max_frames))
    frames = list(range(first, len(res.time), stride))
    travel = res.base[frames, 0]
    follow = float(np.ptp(travel)) > FOLLOW_TRAVEL       # a travelling truck: the view moves with it
    shift = {k: (res.base[k, 0] - travel[0] if follow else 0.0) for k in frames}

    def lines(k):
        out = side_view_lines(res, k, factor)
        for pts in out.values():
            pts[:, 0] -= shift[k]
        return out

    drawn = {k: lines(k) for k in frames}
    all_pts = np.vstack([pts for k in frames for pts in drawn[k].values()])
    fig, ax = plt.subplots(figsize=(6.0, 7.6), dpi=90)
    ax.set_aspect("equal")
    x_lo, x_hi = all_pts[:, 0].min() - 700, all_pts[:, 0].max() + 700
    centre, half = 0.5 * (x_lo + x_hi), 0.5 * max(x_hi - x_lo, 4000.0)
    ax.set_xlim(centre - half, centre + half)
    ax.set_ylim(-300, all_pts[:, 1].max() + 700)
    ax.axhline(0.0, color="0.6", lw=0.8, ls="--")
    in_m = matplotlib.ticker.FuncFormatter(lambda v, _: f"{v / 1000:g}")
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(5))
    ax.xaxis.set_major_formatter(in_m)
    ax.yaxis.set_major_formatter(in_m)
    ax.set_xlabel("x [m] (deflections exaggerated)")
    ax.set_ylabel("z [m]")
    ax.set_title(f"{res.scenario}: h = {res.height / 1000:g} m, {res.load:g} kg. x deflections relative\n"
                 f"to the reach carriage from {res.window[0]:g} s exaggerated x{factor:g}"
                 + ("; the view follows the truck" if follow else ""), fontsize=9)
    style = {name: {"lw": 2.2 if name in MAST_BODIES else 1.5,
                    "color": COLORS.get(name, {"load": "tab:red", "forks": "0.35"}.get(name, "0.2"))}
             for name in drawn[frames[0]]}
    artists = {name: ax.plot([], [], animated=True, **style[name])[0] for name in style}
    ax.legend([matplotlib.lines.Line2D([], [], **style[n]) for n in style],
              [n.replace("_", " ") for n in style], loc="upper left", bbox_to_anchor=(1.02, 1.0),
              fontsize=8, frameon=False)
    clock = ax.text(0.97, 0.02, "", transform=ax.transAxes, ha="right", fontsize=8, animated=True)
    tight_layout(fig)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    images = []
    for k in frames:
        fig.canvas.restore_region(background)
        for name, pts in drawn[k].items():
            artists[name].set_data(pts[:, 0], pts[:, 1])
            ax.draw_artist(artists[name])
        clock.set_text(f"t = {res.time[k]:5.2f} s")
        ax.draw_artist(clock)
        rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3]
        images.append(Image.fromarray(rgb.copy()).convert("P", palette=Image.Palette.ADAPTIVE, colors=32))
    plt.close(fig)
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)
    return factor


def _sample_index(res: ScenarioResult, i: int) -> int:
    """Index into the SimulationResult's arrays of ScenarioResult sample i."""
    from mastsway.scenarios.results import _last_of_equal_times

    return int(_last_of_equal_times(res.simulation.time)[i])


def _carriage_to_global(res: ScenarioResult, t: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Reach-carriage (model) coordinates -> global mm at time t (1,)."""
    bx, bz, phi = (float(v[0]) for v in res.motions.base_pose(t))
    px, pz = res.motions.base_pivot if res.motions.base_pivot is not None else (0.0, 0.0)
    c, s = math.cos(phi), math.sin(phi)
    d = pts - np.array([px, pz])
    return np.column_stack([px + bx + c * d[:, 0] + s * d[:, 1], pz + bz - s * d[:, 0] + c * d[:, 1]])


def _body_outline(model: dict, body: str) -> np.ndarray:
    """Material points (initial model x, z, mm) that outline a body in the side view."""
    cm = model["bodies"][body]["cm"]
    if body == "load":
        hx, hz = LOAD_HALF
        return np.array([(cm[0] - hx, cm[2] - hz), (cm[0] + hx, cm[2] - hz), (cm[0] + hx, cm[2] + hz),
                         (cm[0] - hx, cm[2] + hz), (cm[0] - hx, cm[2] - hz)])
    if body == "forks":
        return np.array(FORK_SHAPE)
    marker = model["markers"].get(body)
    top = (marker[1], marker[3]) if marker and marker[0] == body else (cm[0], 2 * cm[2])
    bottom_z = max(0.0, 2 * cm[2] - top[1])
    return np.array([(top[0], bottom_z), top])
