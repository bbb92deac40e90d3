"""From a recording to a sway trace (thesis section 5.3, the test procedure).

The steps, each a function of its own:

1. :func:`resolve_marker_map` -- which recorded marker (or 6DOF body) is which
   model marker (``mast_frame``, ``middle_guide``, ``inner_guide``);
2. :func:`fill_gaps` -- interpolate short gaps, refuse long ones;
3. :func:`sway_axis` -- the direction of sway in the capture frame: a named axis,
   a rotation of the capture frame about its vertical axis, or automatic (the
   principal direction of motion);
4. :func:`detect_events` -- the pull (step 6) and the release (step 7), found
   in the trace of the marker that moves most, the release refined by one
   hold-then-kink fit of all mapped markers;
5. the reference: the equilibrium before the pull (step 4), the mean position
   over a quiet second before the pull starts;
6. :func:`resample` -- to the model's output rate (60 Hz, table 5.1) when the
   recording's rate differs;
7. the window the fit uses: 6 s after the release by default (section 8.4).

:func:`extract_sway` runs them all and returns a :class:`SwayExtraction`, whose
``trace`` is a :class:`mastsway.trace.SwayTrace` (time s since release, x
deflection mm relative to the pre-pull equilibrium).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np
from scipy import interpolate, ndimage, optimize, signal

from mastsway.errors import MastswayInputError
from mastsway.measurements.characteristics import noise_level
from mastsway.measurements.recording import Recording, find_gaps
from mastsway.trace import MODEL_MARKERS, SwayTrace

MODEL_RATE = 60.0       #: Hz, the model's output rate (thesis table 5.1)
FIT_WINDOW = 6.0        #: s after release used by the fit (thesis section 8.4)
MAX_GAP = 0.1           #: s, the longest gap that is filled by interpolation
REFERENCE_LENGTH = 1.0  #: s of equilibrium averaged for the reference
REFERENCE_GUARD = 0.5   #: s left out between the reference window and the pull
HOLD_AVERAGE = 0.5      #: s before release averaged for the deflection before release
_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass
class SwayEvents:
    """The pull and the release found in a recording (times s, file time base).

    release_time is the refined (sub-sample) estimate; release_index the sample
    nearest to it, where the sway trace starts.  ``detected`` is False when the
    release time was given by the user (method "given"; else "kink").  plateau is the held deflection (mm) of
    the detection marker relative to the start of the recording, with sign.
    """

    pull_index: int
    pull_time: float
    release_index: int
    release_time: float
    plateau: float
    detection_marker: str
    detected: bool = True
    method: str = "kink"


@dataclass
class SwayExtraction:
    """Everything :func:`extract_sway` found, with the trace the fit uses.

    time, deflection : the whole recording (s file time base; mm along the sway
        axis relative to the reference, gaps filled), at the recording's rate.
    trace : the sway trace after release (time s since release, model rate).
    """

    trace: SwayTrace
    events: SwayEvents
    marker_map: dict[str, str]
    axis: np.ndarray
    reference: dict[str, np.ndarray]
    reference_window: tuple[float, float] | None
    time: np.ndarray
    deflection: dict[str, np.ndarray]
    filled: dict[str, int] = field(default_factory=dict)
    source: str = ""


# --------------------------------------------------------------------- markers

def parse_marker_map(text: str | None) -> dict[str, str]:
    """``"mast_frame=NAME,inner_guide=NAME2"`` -> {model marker: recorded name}."""
    if not text:
        return {}
    mapping: dict[str, str] = {}
    for item in text.split(","):
        if not item.strip():
            continue
        key, sep, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not key or not value:
            raise MastswayInputError(f"--marker-map: {item.strip()!r} must be MODEL=NAME")
        if key not in MODEL_MARKERS:
            raise MastswayInputError(f"--marker-map: {key!r} is not a model marker "
                                     f"({', '.join(MODEL_MARKERS)})")
        if key in mapping:
            raise MastswayInputError(f"--marker-map: {key} is given twice ({mapping[key]!r} and {value!r})")
        if value in mapping.values():
            twin = next(k for k, v in mapping.items() if v == value)
            raise MastswayInputError(f"--marker-map: recorded marker {value!r} is given for both {twin} "
                                     f"and {key}")
        mapping[key] = value
    return mapping


def _normal(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def resolve_marker_map(recording: Recording, marker_map: dict[str, str] | None = None,
                       vertical: int = 2) -> dict[str, str]:
    """Model marker -> recorded marker name.

    An explicit ``marker_map`` wins (every name must be in the file).  Otherwise
    recorded names that match a model marker ignoring case, spaces and
    punctuation ("Inner guide", "INNER_GUIDE", "InnerGuideTop") are used.
    Failing that, a 3D recording of exactly three markers is mapped by height
    (``vertical`` axis index): mast frame lowest, inner guide highest, since the
    markers sit on the tops of the extended mast parts (thesis section 5.1).
    """
    src = recording.source
    if marker_map:
        for model, name in marker_map.items():
            if model not in MODEL_MARKERS:
                raise MastswayInputError(f"{src}: {model!r} is not a model marker "
                                         f"({', '.join(MODEL_MARKERS)})")
            recording.marker(name)  # raises naming the marker and the file
        return {m: marker_map[m] for m in MODEL_MARKERS if m in marker_map}
    found: dict[str, str] = {}
    for model in MODEL_MARKERS:
        hits = [n for n in recording.markers if _normal(n) == _normal(model)] or \
               [n for n in recording.markers if _normal(model) in _normal(n)]
        if len(hits) == 1:
            found[model] = hits[0]
    if found:
        return found
    if recording.kind != "1d" and len(recording.markers) == 3:
        heights = {n: np.nanmedian(recording.positions[n][:, vertical]) for n in recording.markers}
        order = sorted(recording.markers, key=lambda n: heights[n])
        if np.all(np.diff([heights[n] for n in order]) > 50.0):
            return dict(zip(MODEL_MARKERS, order))
    shown = ", ".join(repr(n) for n in recording.markers[:12])
    more = f" and {len(recording.markers) - 12} more" if len(recording.markers) > 12 else ""
    raise MastswayInputError(
        f"{src}: cannot tell which marker is which; give --marker-map "
        f"mast_frame=NAME,middle_guide=NAME,inner_guide=NAME (markers in the file: "
        f"{shown}{more})")


# ------------------------------------------------------------------------ gaps

def fill_gaps(time: np.ndarray, xyz: np.ndarray, max_gap: float, label: str
              ) -> tuple[np.ndarray, int]:
    """Fill interior gaps of at most ``max_gap`` s by a cubic spline through the valid
    samples; return (filled (N, 3) mm, number of samples filled).

    A longer gap raises a :class:`MastswayInputError` naming ``label`` and the time.
    Leading and trailing gaps must have been cut off before.
    """
    missing = np.isnan(xyz).any(axis=1)
    if not missing.any():
        return xyz, 0
    rate = 1.0 / np.median(np.diff(time))
    for gap in find_gaps(missing):
        duration = gap.length / rate
        if duration > max_gap + 1e-9:
            raise MastswayInputError(
                f"{label}: gap of {gap.length} frames ({duration:.3f} s) at t = "
                f"{time[gap.start]:.3f} s is longer than the {max_gap:g} s that may be "
                f"filled; fill it in QTM or allow a longer gap (--max-gap)")
    valid = ~missing
    spline = interpolate.make_interp_spline(time[valid], xyz[valid], k=3)
    out = xyz.copy()
    out[missing] = spline(time[missing])
    return out, int(missing.sum())


def _valid_span(recording: Recording, names: list[str]) -> slice:
    """The rows from the first to the last frame in which all ``names`` are seen."""
    seen = np.ones(recording.n_frames, bool)
    for name in names:
        ok = ~recording.missing(name)
        if not ok.any():
            raise MastswayInputError(f"{recording.source}: marker {name!r} has no valid "
                                     f"samples")
        seen &= ok
    if not seen.any():
        raise MastswayInputError(f"{recording.source}: markers "
                                 f"{', '.join(map(repr, names))} are never seen together")
    rows = np.flatnonzero(seen)
    return slice(int(rows[0]), int(rows[-1]) + 1)


# ------------------------------------------------------------------------ axis

def parse_axis(spec: str | float | None) -> str | float:
    """An axis spec: "x", "-y", ... , "auto", or an angle in degrees (number or "15deg")."""
    if spec is None:
        return "x"
    text = str(spec).strip().lower()
    if text == "auto" or text.lstrip("+-") in _AXES:
        return text.lstrip("+")
    try:
        angle = float(text.removesuffix("deg").strip())
    except ValueError:
        angle = math.nan
    if not math.isfinite(angle):
        raise MastswayInputError(f"--axis: {spec!r} must be x, y, z (optionally with '-'), "
                                 f"auto, or a finite angle in degrees")
    return angle


def sway_axis(spec: str | float, displacements: np.ndarray | None = None) -> np.ndarray:
    """The unit sway direction (3,) in the capture frame.

    ``spec``: a named axis ("x", "-y"); an angle in degrees, the sway direction
    being the capture frame's +X rotated by that angle about +Z towards +Y (for a
    capture frame not aligned with the truck, thesis section 5.1); or "auto": the
    principal direction of the (M, 3) ``displacements`` (mm), signed so that it
    points along +X (or +Y when perpendicular to X).
    """
    spec = parse_axis(spec)
    if isinstance(spec, float):
        a = np.radians(spec)
        return np.array([np.cos(a), np.sin(a), 0.0])
    if spec != "auto":
        axis = np.zeros(3)
        axis[_AXES[spec.lstrip("-")]] = -1.0 if spec.startswith("-") else 1.0
        return axis
    if displacements is None or len(displacements) < 3:
        raise MastswayInputError("--axis auto needs a 3D recording with motion")
    centred = displacements - displacements.mean(axis=0)
    axis = np.linalg.svd(centred, full_matrices=False)[2][0]
    ref = 0 if abs(axis[0]) > 1e-3 else 1
    return axis if axis[ref] >= 0 else -axis


# ---------------------------------------------------------------------- events

def detect_events(time: np.ndarray, x: np.ndarray, source: str, marker: str,
                  release_time: float | None = None,
                  others: dict[str, np.ndarray] | None = None) -> SwayEvents:
    """Find the pull and the release in the sway coordinate ``x`` (mm) of one marker.

    The pull is held (thesis 5.3 step 6), so the held deflection is the largest
    value of a 1 s running median; the release is where the signal leaves that
    plateau, refined by a hold-then-kink fit (:func:`_release_by_kink`) of ``x``
    together with ``others`` (the sway coordinates, mm, of the other mapped
    markers on the same time base), which share the release instant.
    ``release_time`` (s, file time base) overrides the release.
    """
    rate = 1.0 / np.median(np.diff(time))
    n = len(x)
    sigma = max(noise_level(x), 1e-6)
    base = float(np.median(x[:max(int(0.5 * rate), 3)]))
    x0 = x - base
    win = max(int(round(1.0 * rate)) | 1, 5)
    running = ndimage.median_filter(x0, size=win, mode="nearest")
    smooth = signal.savgol_filter(x0, max(int(0.1 * rate) | 1, 5), 2)
    hint = "; give the release with --release-time SECONDS"
    if release_time is not None:
        k_rel = int(np.argmin(np.abs(time - release_time)))
        if not 0 < k_rel < n - 1:
            raise MastswayInputError(f"{source}: release time {release_time:g} s is outside "
                                     f"the recording ({time[0]:g} to {time[-1]:g} s)")
        before = running[:k_rel + 1]
        k_pk = int(np.argmax(np.abs(before)))
    else:
        k_pk = int(np.argmax(np.abs(running)))
    sign = 1.0 if running[k_pk] >= 0 else -1.0
    plateau = float(abs(running[k_pk]))
    if plateau < max(10 * sigma, 0.2):
        raise MastswayInputError(
            f"{source}: marker {marker!r}: no pull found (largest held deflection "
            f"{plateau:.2f} mm against noise {sigma:.3f} mm)")
    k_pull = _pull_onset(x0, sign, plateau, sigma, k_pk, rate)
    if release_time is not None:
        return SwayEvents(k_pull, float(time[k_pull]), k_rel, float(release_time),
                          sign * plateau, marker, detected=False, method="given")
    after = np.flatnonzero(sign * smooth[k_pk:] < 0.5 * plateau)
    if not after.size:
        raise MastswayInputError(
            f"{source}: marker {marker!r}: no release found: the deflection of "
            f"{sign * plateau:.1f} mm at t = {time[k_pk]:.2f} s never returns towards "
            f"equilibrium{hint}")
    k_cross = k_pk + int(after[0])
    if (time[-1] - time[k_cross]) < 0.5:
        raise MastswayInputError(f"{source}: marker {marker!r}: the recording ends "
                                 f"{time[-1] - time[k_cross]:.2f} s after the release")
    traces = [x0] + [v - np.median(v[:max(int(0.5 * rate), 3)]) for v in (others or {}).values()]
    try:
        t_rel = _release_by_kink(time, np.column_stack(traces), sign * smooth, plateau,
                                 k_pk, k_cross)
    except (ValueError, np.linalg.LinAlgError) as exc:
        t_rel, why = None, str(exc)
    else:
        why = "the hold-then-kink fit does not find it"
    if t_rel is None:
        raise MastswayInputError(f"{source}: marker {marker!r}: cannot locate the release "
                                 f"near t = {time[k_cross] - time[0]:.2f} s ({why}){hint}")
    k_rel = int(np.argmin(np.abs(time - t_rel)))
    return SwayEvents(k_pull, float(time[k_pull]), k_rel, float(t_rel), sign * plateau,
                      marker, method="kink")


def _pull_onset(x0: np.ndarray, sign: float, plateau: float, sigma: float, k_pk: int,
                rate: float) -> int:
    """Index where the pull starts: the last sample before the plateau below
    max(3 noise std, 2 % of the plateau), then back along a 0.5 s running mean
    while it is above the starting level and still falls by more than twice its
    noise std per 0.25 s (a smooth ramp leaves the noise late)."""
    n = max(int(0.5 * rate), 3)
    smooth = ndimage.uniform_filter1d(sign * x0, size=n, mode="nearest")
    below = np.flatnonzero(smooth[:k_pk] <= max(3 * sigma, 0.02 * plateau))
    k = int(below[-1]) if below.size else 0
    quiet = 2 * sigma / np.sqrt(n)
    step = n // 2
    while k > step and smooth[k] > quiet and smooth[k - step] < smooth[k] - quiet:
        k -= 1
    return k


KINK_COARSE = 0.05  #: fall (fraction of the held deflection) ending the coarse kink fit
KINK_FINE = 0.35    #: fall ending the fine kink fit
KINK_HOLD = 1.0     #: s of hold in the kink fits
KINK_SEARCH = 2.0   #: samples either side of the coarse release searched by the fine fit


def _release_by_kink(time: np.ndarray, traces: np.ndarray, held: np.ndarray, plateau: float,
                     k_pk: int, k_cross: int) -> float | None:
    """Release time (s) from the kink the release leaves in every marker, or None.

    The release removes the pull at once: position and velocity (zero, the
    mast is at rest) stay continuous, the acceleration jumps.  Each column of
    ``traces`` (N, M) mm is fitted, with one common release t_r, by a constant
    before t_r and a polynomial in u = t - t_r without a linear term after it
    (:func:`_kink_sse`).  A coarse fit (u^2, up to a fall of
    :data:`KINK_COARSE` of the ``plateau``, mm) locates it robustly; a fine fit
    (u^2, u^4, up to a fall of :data:`KINK_FINE`) within :data:`KINK_SEARCH`
    samples of it removes the bias of a constant acceleration when higher
    modes ride on the sway.  ``held`` is the smoothed detection trace (mm,
    signed so the hold is positive); ``k_pk`` an index on the hold and
    ``k_cross`` one after the release (the fall to half the plateau).
    """
    dt = float(np.median(np.diff(time)))
    coarse = _kink_window(held, plateau, k_pk, k_cross, KINK_COARSE, round(KINK_HOLD / dt), 6)
    fine = _kink_window(held, plateau, k_pk, k_cross, KINK_FINE, round(KINK_HOLD / dt), 10)
    if coarse is None or fine is None:
        return None
    t_c = _kink_minimum(time[coarse], traces[coarse], (2,), time[coarse][1],
                        time[coarse][-5], dt)
    t_f = _kink_minimum(time[fine], traces[fine], (2, 4), t_c - KINK_SEARCH * dt,
                        t_c + KINK_SEARCH * dt, dt)
    if not time[fine][0] < t_f < time[k_cross]:
        return None
    return t_f


def _kink_window(held: np.ndarray, plateau: float, k_pk: int, k_cross: int, fall: float,
                 n_hold: int, n_min: int) -> slice | None:
    """The samples of a kink fit: from ``n_hold`` before the release (the last sample
    between ``k_pk`` and ``k_cross`` above 1 - ``fall`` / 2 of the ``plateau``, mm),
    but not before the pull reaches 99 % of it, to the fall below 1 - ``fall``;
    at least ``n_min`` samples either side of the release; None if too short."""
    on = k_pk + np.flatnonzero(held[k_pk:k_cross + 1] >= (1 - 0.5 * fall) * plateau)
    if not on.size:
        return None
    k_end = int(on[-1])
    full = np.flatnonzero(held[:k_end + 1] >= 0.99 * plateau)
    reached = int(full[0]) if full.size else k_pk
    start = min(max(k_end - n_hold, reached), k_end - n_min)
    down = np.flatnonzero(held[k_end:] < (1 - fall) * plateau)
    stop = k_end + max(int(down[0]) if down.size else 0, n_min) + 1
    if start < 0 or stop > len(held):
        return None
    return slice(start, stop)


def _kink_sse(t: np.ndarray, y: np.ndarray, t_r: float, powers: tuple[int, ...]) -> float:
    """Sum of squared residuals (mm^2) of the best fit of every column of ``y`` (n, M)
    by a constant before ``t_r`` (s) and constant + sum a_j (t - t_r)^j after it."""
    u = np.maximum(t - t_r, 0.0)
    basis = np.column_stack([np.ones_like(u)] + [u ** j for j in powers])
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return float(np.sum((basis @ coef - y) ** 2))


def _kink_minimum(t: np.ndarray, y: np.ndarray, powers: tuple[int, ...], lo: float,
                  hi: float, dt: float) -> float:
    """The t_r (s) in [lo, hi] minimising :func:`_kink_sse`: the best sample, then a
    bounded scalar search within one sample of it."""
    grid = np.append(t[(t >= lo) & (t <= hi)], [lo, hi])
    best = grid[int(np.argmin([_kink_sse(t, y, g, powers) for g in grid]))]
    opt = optimize.minimize_scalar(lambda tr: _kink_sse(t, y, tr, powers), method="bounded",
                                   bounds=(max(best - dt, lo), min(best + dt, hi)),
                                   options={"xatol": 1e-4 * dt})
    return float(opt.x)


# -------------------------------------------------------------------- resample

def resample(time: np.ndarray, values: np.ndarray, new_time: np.ndarray) -> np.ndarray:
    """``values`` (N,) sampled at ``time`` (s) evaluated at ``new_time`` (s).

    When the new rate is lower, a 4th-order Butterworth low-pass at 40 % of the
    new rate (zero-phase) is applied first against aliasing; then a cubic
    interpolating spline.
    """
    rate = 1.0 / np.median(np.diff(time))
    new_rate = 1.0 / np.median(np.diff(new_time)) if len(new_time) > 1 else rate
    if rate > new_rate * 1.0001 and len(values) > 27:
        sos = signal.butter(4, 0.4 * new_rate, fs=rate, output="sos")
        values = signal.sosfiltfilt(sos, values)
    return interpolate.make_interp_spline(time, values, k=3)(new_time)


# ------------------------------------------------------------------- pipeline

def extract_sway(recording: Recording, marker_map: dict[str, str] | None = None,
                 axis: str | float = "x", release_time: float | None = None,
                 window: float | None = FIT_WINDOW, rate: float = MODEL_RATE,
                 max_gap: float = MAX_GAP, reference: str = "pre-pull") -> SwayExtraction:
    """Turn ``recording`` into a sway trace (thesis section 5.3).

    Parameters
    ----------
    marker_map : model marker -> recorded name (see :func:`resolve_marker_map`).
    axis : "x", "-x", "y", ..., an angle in degrees, or "auto" (:func:`sway_axis`).
    release_time : s from the file's first sample, to override the detected release.
    window : s after release kept in the trace (None: to the end of the recording).
    rate : Hz of the trace (the model's output rate).
    max_gap : s, longest gap filled by interpolation.
    reference : "pre-pull" (mean over 1 s before the pull, step 4), "end" (mean
        over the last second), or "none" (the capture frame already has its origin
        at the equilibrium).
    """
    src = recording.source
    if reference not in ("pre-pull", "end", "none"):
        raise MastswayInputError(f"--reference: {reference!r} must be pre-pull, end or none")
    mapping = resolve_marker_map(recording, marker_map)
    names = list(mapping.values())
    span = _valid_span(recording, names)
    time = recording.time[span]
    if len(time) < 10:
        raise MastswayInputError(f"{src}: only {len(time)} frames in which all markers are seen")
    xyz, filled = {}, {}
    for model, name in mapping.items():
        xyz[model], filled[model] = fill_gaps(time, recording.positions[name][span], max_gap,
                                              f"{src}: marker {name!r} ({model})")
    axis_spec = parse_axis(axis)
    if recording.kind == "1d" and axis_spec not in ("x", "auto"):
        raise MastswayInputError(f"{src}: a CSV with one column per marker has no axis to "
                                 f"choose (--axis {axis})")
    if recording.kind == "1d":
        axis_spec = "x"
    start = {m: np.median(v[:max(int(0.5 * recording.rate), 3)], axis=0) for m, v in xyz.items()}
    disp = np.concatenate([v - start[m] for m, v in xyz.items()])
    direction = sway_axis(axis_spec, disp)
    raw = {m: v @ direction for m, v in xyz.items()}
    detect = max(raw, key=lambda m: np.ptp(raw[m]))
    t_override = None if release_time is None else float(release_time) + recording.time[0]
    events = detect_events(time, raw[detect], src, f"{mapping[detect]} ({detect})", t_override,
                           others={m: v for m, v in raw.items() if m != detect})

    ref_window = _reference_window(time, events, reference, src)
    if ref_window is None:
        ref = {m: np.zeros(3) for m in xyz}
    else:
        sel = (time >= ref_window[0]) & (time <= ref_window[1])
        ref = {m: v[sel].mean(axis=0) for m, v in xyz.items()}
    deflection = {m: (v - ref[m]) @ direction for m, v in xyz.items()}

    trace = _cut_trace(time, deflection, events, window, rate, recording.rate, src)
    k = events.release_index
    hold = (time >= time[k] - HOLD_AVERAGE) & (time < time[k])
    t0 = float(recording.time[0])
    frame = recording.frames[span][k] if recording.frames is not None else span.start + k + 1
    trace.meta.update({
        "release_time": float(time[k]) - t0,
        "release_time_estimate": events.release_time - t0,
        "release_time_file": float(time[k]),
        "release_frame": int(frame),
        "release_detected": events.detected,
        "pull_time": events.pull_time - t0,
        "deflection_before_release": {m: float(d[hold].mean()) if hold.any() else float(d[k])
                                      for m, d in deflection.items()},
        "marker_map": dict(mapping),
        "axis": direction.tolist(),
        "reference": {m: r.tolist() for m, r in ref.items()},
        "reference_window": None if ref_window is None else [w - t0 for w in ref_window],
        "rate_in": float(recording.rate),
        "resampled": not np.isclose(recording.rate, rate, rtol=1e-4),
        "filled_samples": dict(filled),
    })
    return SwayExtraction(trace, events, mapping, direction, ref, ref_window, time,
                          deflection, filled, src)


def _reference_window(time: np.ndarray, events: SwayEvents, reference: str,
                      src: str) -> tuple[float, float] | None:
    """The time span (s, file time base) averaged for the equilibrium reference."""
    if reference == "none":
        return None
    if reference == "end":
        if time[-1] - time[events.release_index] < 3 * REFERENCE_LENGTH:
            raise MastswayInputError(f"{src}: the recording ends too soon after the release "
                                     f"to take the equilibrium at the end")
        return (float(time[-1] - REFERENCE_LENGTH), float(time[-1]))
    stop = events.pull_time - REFERENCE_GUARD
    start = max(float(time[0]), stop - REFERENCE_LENGTH)
    if stop - start < 0.2:
        raise MastswayInputError(
            f"{src}: no equilibrium before the pull (the pull starts at t = "
            f"{events.pull_time - time[0]:.2f} s); record at rest first, or use "
            f"--reference end or none")
    return (start, float(stop))


def _cut_trace(time: np.ndarray, deflection: dict[str, np.ndarray], events: SwayEvents,
               window: float | None, rate: float, in_rate: float, src: str) -> SwayTrace:
    """The trace from the release sample on, resampled from ``in_rate`` to ``rate`` Hz
    (unless equal), ``window`` s long."""
    k = events.release_index
    t_rel = float(time[k])
    available = float(time[-1] - t_rel)
    if available < 1.0:
        raise MastswayInputError(f"{src}: only {available:.2f} s recorded after the release")
    length = available if window is None else min(window, available)
    n_out = int(np.floor(length * rate + 1e-6)) + 1
    new_t = np.arange(n_out) / rate
    uniform = np.allclose(np.diff(time), 1.0 / in_rate, rtol=1e-3, atol=1e-6)
    if np.isclose(in_rate, rate, rtol=1e-4) and uniform:
        out = {m: d[k:k + n_out].copy() for m, d in deflection.items()}
    else:
        out = {m: resample(time, d, t_rel + new_t) for m, d in deflection.items()}
    meta = {"window": window, "window_short": window is not None and available < window}
    return SwayTrace(new_t, out, src, meta)


# ------------------------------------------------------ traces stored as CSV

def is_sway_trace(recording: Recording) -> bool:
    """True for a CSV that already is a sway trace (the ``mastsway simulate`` CSV):
    one column per model marker, time from the release -- it starts at or before
    0 s and at time 0 the deflection is held (the largest of the trace)."""
    if recording.kind != "1d" or not recording.markers:
        return False
    if not set(recording.markers) <= set(MODEL_MARKERS):
        return False
    time = recording.time
    if time[0] < -1e-9:
        return time[-1] > 0
    if time[0] > 0.5 / recording.rate:
        return False
    x = {m: recording.positions[m][:, 0] for m in recording.markers}
    big = max(x, key=lambda m: np.nanmax(np.abs(x[m])))
    return bool(abs(x[big][0]) >= 0.9 * np.nanmax(np.abs(x[big])))


def trace_from_recording(recording: Recording, window: float | None = FIT_WINDOW
                         ) -> SwayTrace:
    """The :class:`SwayTrace` of a CSV that is one already (:func:`is_sway_trace`),
    from time 0 (the release) on, ``window`` s long (None: all)."""
    time = recording.time
    for m in recording.markers:
        if recording.missing(m).any():
            raise MastswayInputError(f"{recording.source}: column {m!r} has empty cells")
    keep = time >= -1e-9
    if window is not None:
        keep &= time <= window + 1e-9
    pre = (time < -1e-9) & (time >= -HOLD_AVERAGE)
    trace = SwayTrace(time[keep], {m: recording.positions[m][keep, 0]
                                   for m in recording.markers}, recording.source)
    trace.meta.update({"release_time": float(-time[0]) if time[0] < 0 else 0.0,
                       "release_detected": False, "window": window})
    if pre.any():
        trace.meta["deflection_before_release"] = {
            m: float(recording.positions[m][pre, 0].mean()) for m in recording.markers}
    return trace
