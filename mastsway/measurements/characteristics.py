"""Sway characteristics of a trace: frequency, damping, deflection, settling time.

Thesis section 8.2 describes the measured sway by its oscillation frequency
f, damping ratio zeta and initial deflection A.  For one marker of a
:class:`mastsway.trace.SwayTrace` (measured or simulated alike) this module gives

* the dominant frequency: periodogram peak, refined by a damped-sinusoid fit
  (:func:`fit_damped_sine`, with a standard error from the fit covariance);
* the damping ratio, two ways: the damped-sinusoid fit, and the logarithmic
  decrement of the peak-to-peak amplitudes (:func:`log_decrement`) which also
  gives zeta cycle by cycle against amplitude -- the roller clearance makes the
  damping amplitude-dependent, so a single zeta is an average;
* the deflection before release (mm);
* the settling time (s) into a band of 2 % of the deflection (at least three
  noise standard deviations), measured where the trace shows it, otherwise
  extrapolated from the fitted envelope.

Standard errors assume white residuals; for a nonlinear (clearance) response
they are a lower bound.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import optimize

from mastsway.files.jsonsafe import json_safe
from mastsway.measurements import signal_basics as sb
from mastsway.trace import SwayTrace

SETTLING_FRACTION = 0.02  #: settling band, fraction of the deflection before release


# ---------------------------------------------------------------- basic measures

def noise_level(x: np.ndarray) -> float:
    """Robust measurement-noise estimate, mm: the spread (MAD) of the residual of a
    9-point quartic Savitzky-Golay smoothing, which follows sway of up to 1/20 of
    the sample rate (3 Hz at 60 Hz).  For white noise of std s the residual has std
    s*sqrt(1 - h0), h0 the filter's central weight."""
    x = np.asarray(x, float)
    if len(x) < 9:
        return float(np.std(np.diff(x)) / np.sqrt(2)) if len(x) > 1 else 0.0
    h0 = sb.savgol_coeffs(9, 4)[4]
    r = x - sb.savgol_filter(x, 9, 4)
    return float(1.4826 * np.median(np.abs(r - np.median(r))) / np.sqrt(1 - h0))


def dominant_frequency(x: np.ndarray, rate: float, fmin: float = 0.1) -> float:
    """The periodogram peak (Hz) of ``x`` above ``fmin`` Hz, zero-padded to 0.01 Hz bins
    and refined by a parabola through the peak bin and its neighbours.

    No taper: a free decay is strongest at its start, which a window would suppress.
    """
    x = sb.detrend(np.asarray(x, float))
    nfft = max(len(x), int(2 ** np.ceil(np.log2(rate / 0.01))))
    freqs, power = sb.periodogram(x, rate, nfft)
    power[freqs < fmin] = 0.0
    k = int(np.argmax(power))
    if 0 < k < len(power) - 1 and power[k] > 0:
        a, b, c = np.log(power[k - 1:k + 2] + 1e-300)
        denom = a - 2 * b + c
        shift = 0.5 * (a - c) / denom if denom < 0 else 0.0
        return float(freqs[k] + np.clip(shift, -0.5, 0.5) * (freqs[1] - freqs[0]))
    return float(freqs[k])


def free_decay(tau: np.ndarray, frequency: float, damping_ratio: float) -> np.ndarray:
    """Free response from rest with unit initial displacement, for tau >= 0 s.

    x(tau) = exp(-zeta wn tau) (cos wd tau + zeta wn / wd sin wd tau), with the
    damped frequency wd = 2 pi ``frequency`` (Hz) and wn = wd / sqrt(1 - zeta^2):
    the sway of a linear mast released from a held deflection (section 5.3, step 7).
    """
    wd = 2 * np.pi * frequency
    wn = wd / np.sqrt(1 - damping_ratio ** 2)
    return np.exp(-damping_ratio * wn * tau) * (
        np.cos(wd * tau) + damping_ratio * wn / wd * np.sin(wd * tau))


def zeta_from_decrement(delta: float) -> float:
    """Damping ratio from the logarithmic decrement per period, zeta = d / sqrt(4 pi^2 + d^2)."""
    return float(delta / math.sqrt(4 * math.pi ** 2 + delta ** 2))


# ------------------------------------------------------------ damped sinusoid

@dataclass
class DampedSineFit:
    """x(t) = offset + amplitude exp(-zeta wn t) cos(2 pi frequency t + phase).

    frequency is the damped (observed) frequency, Hz; wn = 2 pi frequency /
    sqrt(1 - zeta^2).  amplitude, offset, rms_residual in mm, t in s, phase rad.
    The *_std fields are standard errors from the fit covariance.
    """

    amplitude: float
    frequency: float
    damping_ratio: float
    phase: float
    offset: float
    amplitude_std: float
    frequency_std: float
    damping_ratio_std: float
    offset_std: float
    rms_residual: float
    success: bool
    message: str = ""

    @property
    def natural_frequency(self) -> float:
        """Undamped natural frequency, Hz."""
        return self.frequency / math.sqrt(1 - self.damping_ratio ** 2)

    @property
    def decay_rate(self) -> float:
        """zeta * wn, 1/s."""
        return self.damping_ratio * 2 * math.pi * self.natural_frequency

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """The fitted curve at times ``t`` (s), mm."""
        return _damped_sine(np.asarray(t, float), self.amplitude, self.frequency,
                            self.damping_ratio, self.phase, self.offset)

    def envelope(self, t: np.ndarray) -> np.ndarray:
        """|amplitude| exp(-zeta wn t), mm (add/subtract to ``offset`` for the envelope)."""
        return abs(self.amplitude) * np.exp(-self.decay_rate * np.asarray(t, float))


def _damped_sine(t, amplitude, frequency, zeta, phase, offset):
    wd = 2 * np.pi * frequency
    rate = zeta / np.sqrt(1 - zeta ** 2) * wd
    return offset + amplitude * np.exp(-rate * t) * np.cos(wd * t + phase)


def fit_damped_sine(t: np.ndarray, x: np.ndarray, frequency: float | None = None,
                    damping_ratio: float = 0.05) -> DampedSineFit:
    """Least-squares fit of a damped sinusoid to ``x`` (mm) at ``t`` (s) with
    :func:`scipy.optimize.curve_fit`.

    The start values: ``frequency`` (default: the periodogram peak) and
    ``damping_ratio``; amplitude, phase and offset then follow from a linear
    least-squares solve.
    """
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    rate = 1.0 / np.median(np.diff(t))
    f0 = frequency or dominant_frequency(x, rate)
    z0 = float(np.clip(damping_ratio, 1e-3, 0.5))
    wd = 2 * np.pi * f0
    env = np.exp(-z0 / np.sqrt(1 - z0 ** 2) * wd * t)
    basis = np.column_stack([env * np.cos(wd * t), env * np.sin(wd * t), np.ones_like(t)])
    (a, b, c), *_ = np.linalg.lstsq(basis, x, rcond=None)
    p0 = [math.hypot(a, b), f0, z0, math.atan2(-b, a), c]
    lower = [0.0, 0.3 * f0, 0.0, -4 * math.pi, -np.inf]
    upper = [np.inf, 3.0 * f0, 0.95, 4 * math.pi, np.inf]
    try:
        popt, pcov = optimize.curve_fit(_damped_sine, t, x, p0=p0, bounds=(lower, upper),
                                        x_scale=[max(p0[0], 1e-3), f0, 0.05, 1.0,
                                                 max(p0[0], 1e-3)], max_nfev=2000)
        ok, msg = True, ""
    except (RuntimeError, ValueError) as exc:
        popt, pcov, ok, msg = np.asarray(p0), np.full((5, 5), np.nan), False, str(exc)
    std = np.sqrt(np.clip(np.diag(pcov), 0, None)) if np.all(np.isfinite(pcov)) \
        else np.full(5, np.nan)
    resid = x - _damped_sine(t, *popt)
    phase = float((popt[3] + math.pi) % (2 * math.pi) - math.pi)
    return DampedSineFit(float(popt[0]), float(popt[1]), float(popt[2]), phase,
                         float(popt[4]), float(std[0]), float(std[1]), float(std[2]),
                         float(std[4]), float(np.sqrt(np.mean(resid ** 2))), ok, msg)


# ------------------------------------------------------------- log decrement

@dataclass
class LogDecrement:
    """Damping from the decay of the peaks (logarithmic decrement).

    peak_times (s), peak_values (mm, relative to the offset, signed): the
    alternating extrema, each refined by a parabola through the samples around
    it.  damping_ratio (std) from the straight-line fit of log peak-to-peak
    amplitude against half-periods.  amplitudes (mm) / damping_ratios: zeta
    over each full period against the mean amplitude in it -- the amplitude
    dependence.  trend (1/mm, std): the slope of damping_ratios against
    amplitudes.
    """

    peak_times: np.ndarray
    peak_values: np.ndarray
    damping_ratio: float
    damping_ratio_std: float
    amplitudes: np.ndarray
    damping_ratios: np.ndarray
    trend: float
    trend_std: float


def find_extrema(t: np.ndarray, x: np.ndarray, frequency: float, threshold: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Alternating maxima and minima of ``x`` (mm, about 0) larger than ``threshold``.

    Peaks come from :func:`~mastsway.measurements.signal_basics.find_peaks` at least 0.6 period apart;
    each is refined by a least-squares parabola over +-1/8 period, which
    averages the noise.  Returns (times s, values mm).
    """
    rate = 1.0 / np.median(np.diff(t))
    period = 1.0 / frequency
    distance = max(int(0.6 * period * rate), 1)
    half = max(int(round(period * rate / 8)), 2)
    found = []
    for sgn in (1.0, -1.0):
        idx = sb.find_peaks(sgn * x, distance, 2 * threshold)
        for k in idx:
            lo, hi = max(k - half, 0), min(k + half + 1, len(x))
            if hi - lo < 5 or k - half < 0 or k + half >= len(x):
                continue  # too close to the ends to refine
            tt = t[lo:hi] - t[k]
            c2, c1, c0 = np.polyfit(tt, x[lo:hi], 2)
            if c2 * sgn >= 0:
                continue
            tv = -c1 / (2 * c2)
            if abs(tv) > half / rate:
                continue
            value = c0 - c1 ** 2 / (4 * c2)
            if sgn * value > threshold:
                found.append((t[k] + tv, value))
    found.sort()
    # keep them alternating: of two same-sign neighbours keep the larger
    times, values = [], []
    for tk, vk in found:
        if values and np.sign(vk) == np.sign(values[-1]):
            if abs(vk) > abs(values[-1]):
                times[-1], values[-1] = tk, vk
            continue
        times.append(tk)
        values.append(vk)
    return np.array(times), np.array(values)


def start_extremum(t: np.ndarray, y: np.ndarray, frequency: float
                   ) -> tuple[float, float] | None:
    """The extremum at the start of a trace released from rest: (time s, value mm).

    A least-squares parabola through the first 1/8 period; its vertex counts when
    it lies within one sample or 1/32 period of the first sample (the release,
    where the mast is at rest, falls between samples), so that a trace that does
    not start at rest is not extrapolated.  None otherwise.
    """
    t = np.asarray(t, float)
    sel = t - t[0] <= 0.125 / frequency
    if sel.sum() < 4:
        return None
    c2, c1, c0 = np.polyfit(t[sel] - t[0], y[sel], 2)
    if c2 == 0 or np.sign(c2) == np.sign(c0):
        return None
    tv = -c1 / (2 * c2)
    if abs(tv) > max(float(t[1] - t[0]), 1.0 / (32 * frequency)):
        return None
    return float(t[0] + tv), float(c0 - c1 ** 2 / (4 * c2))


def log_decrement(t: np.ndarray, x: np.ndarray, frequency: float, offset: float = 0.0,
                  noise: float = 0.0, from_rest: bool = True) -> LogDecrement:
    """Log decrement of the trace ``x`` (mm) at ``t`` (s) oscillating at ``frequency`` Hz.

    Uses peak-to-peak amplitudes of successive extrema, which do not depend on
    the offset; extrema smaller than 5 noise std (``noise``, mm) are ignored.
    ``from_rest``: the trace starts at the release, where the mast is at rest, so
    its start counts as the first extremum (:func:`start_extremum`).
    """
    t = np.asarray(t, float)
    y = np.asarray(x, float) - offset
    threshold = max(5.0 * noise, 0.01 * float(np.max(np.abs(y))))
    times, values = find_extrema(t, y, frequency, threshold)
    start = start_extremum(t, y, frequency) if from_rest else None
    if start is not None and abs(start[1]) > threshold and (
            not len(values) or np.sign(values[0]) != np.sign(start[1])):
        times, values = np.r_[start[0], times], np.r_[start[1], values]
    nan = float("nan")
    if len(values) < 3:
        return LogDecrement(times, values, nan, nan, np.array([]), np.array([]), nan, nan)
    p2p = np.abs(np.diff(values))                      # half-period peak-to-peak
    k = np.arange(len(p2p))
    if len(p2p) >= 3:
        slope, stderr = sb.line_fit(k, np.log(p2p))
        delta, delta_std = -2 * slope, 2 * stderr
    else:
        delta, delta_std = 2 * math.log(p2p[0] / p2p[1]), nan
    zeta = zeta_from_decrement(delta)
    zeta_std = delta_std * 4 * math.pi ** 2 / (4 * math.pi ** 2 + delta ** 2) ** 1.5
    if len(p2p) >= 3:
        ratios = np.array([zeta_from_decrement(math.log(p2p[i] / p2p[i + 2]))
                           for i in range(len(p2p) - 2)])
        amps = (p2p[:-2] + p2p[2:]) / 4.0              # mean amplitude over that period
    else:
        ratios, amps = np.array([]), np.array([])
    if len(amps) >= 3 and np.ptp(amps) > 0:
        slope, slope_std = sb.line_fit(amps, ratios)
    else:
        slope, slope_std = nan, nan
    return LogDecrement(times, values, float(zeta), float(zeta_std), amps, ratios,
                        slope, slope_std)


# ------------------------------------------------------------- settling time

def settling_time(t: np.ndarray, x: np.ndarray, offset: float, band: float,
                  frequency: float) -> float:
    """Time (s) after which ``x`` (mm) stays within ``offset`` +- ``band`` (mm), or NaN
    when the trace still leaves the band in its last half period.

    ``x`` is smoothed over 1/8 period (Savitzky-Golay) first, so noise alone does
    not count as leaving the band.
    """
    rate = 1.0 / np.median(np.diff(t))
    win = max(int(rate / frequency / 8) | 1, 5)
    smooth = sb.savgol_filter(x, win, 2) if len(x) > win else np.asarray(x, float)
    outside = np.flatnonzero(np.abs(smooth - offset) > band)
    if not outside.size:
        return 0.0
    last = int(outside[-1])
    if t[-1] - t[last] < 0.5 / frequency:
        return float("nan")
    return float(t[last + 1])


# ------------------------------------------------------------------- summary

@dataclass
class SwayCharacteristics:
    """Sway characteristics of one marker (thesis section 8.2: f, zeta, A).

    frequency (Hz, damped, from the fit) with frequency_std; natural_frequency
    (Hz); frequency_spectral (Hz, periodogram peak); damping_ratio (fit) with
    damping_ratio_std; damping_ratio_logdec with its std; deflection (mm, before
    release); settling_time (s after release) and how it was found
    ("measured" or "extrapolated") for a band of settling_band mm; noise (mm);
    amplitude_dependence: (amplitude mm, zeta) per period; damping_trend
    (1/mm) with std; fit and logdec: the full method results.
    """

    marker: str
    frequency: float
    frequency_std: float
    natural_frequency: float
    frequency_spectral: float
    damping_ratio: float
    damping_ratio_std: float
    damping_ratio_logdec: float
    damping_ratio_logdec_std: float
    deflection: float
    settling_time: float
    settling_method: str
    settling_band: float
    noise: float
    amplitude_dependence: list[tuple[float, float]]
    damping_trend: float
    damping_trend_std: float
    duration: float
    fit: DampedSineFit = field(repr=False)
    logdec: LogDecrement = field(repr=False)
    #: False for a trace that does not swing through its equilibrium (overdamped, constant,
    #: or too slow for its window): then the frequencies (the periodogram's peak too) and the
    #: damping ratios are NaN, not invented
    oscillates: bool = True

    def to_dict(self) -> dict:
        """JSON-ready summary (NaN becomes None)."""
        out = {k: v for k, v in asdict(self).items() if k not in ("fit", "logdec")}
        out["amplitude_dependence"] = [{"amplitude": a, "damping_ratio": z}
                                       for a, z in self.amplitude_dependence]
        out["fit"] = {k: v for k, v in asdict(self.fit).items()}
        out["peaks"] = {"time": self.logdec.peak_times.tolist(),
                        "value": self.logdec.peak_values.tolist()}
        return json_safe(out)




def oscillates(t: np.ndarray, x: np.ndarray, fit: DampedSineFit, noise: float) -> bool:
    """Whether ``x`` (mm) at ``t`` (s) is an oscillation that f and zeta can describe: it
    swings through the fitted equilibrium at least twice (crossings counted with a
    hysteresis of 3 noise levels, so noise does not count) and the fitted period fits
    in the trace at least once.  An overdamped release creeps to its equilibrium and
    crosses it at most once."""
    if not np.isfinite(fit.frequency) or fit.frequency * float(t[-1] - t[0]) < 1.0:
        return False
    y = np.asarray(x, float) - fit.offset
    band = max(3.0 * noise, 1e-3 * float(np.max(np.abs(y))), 1e-12)
    side = np.sign(y[np.abs(y) > band])
    return int(np.count_nonzero(np.diff(side))) >= 2


def characterize_marker(t: np.ndarray, x: np.ndarray, deflection: float | None = None,
                        marker: str = "") -> SwayCharacteristics:
    """Characteristics of one sway trace ``x`` (mm) at ``t`` (s since release).

    ``deflection`` (mm): the deflection before release if known (a measured
    trace carries it in its meta), else the first sample.
    """
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    rate = 1.0 / np.median(np.diff(t))
    noise = noise_level(x)
    f_spec = dominant_frequency(x, rate)
    rough = log_decrement(t, x, f_spec, float(np.median(x)), noise)
    z0 = rough.damping_ratio if np.isfinite(rough.damping_ratio) else 0.05
    fit = fit_damped_sine(t, x, f_spec, z0)
    logdec = log_decrement(t, x, fit.frequency, fit.offset, noise)
    held = float(x[0]) if deflection is None else float(deflection)
    band = max(SETTLING_FRACTION * abs(held - fit.offset), 3.0 * noise)
    ts = settling_time(t, x, fit.offset, band, fit.frequency)
    method = "measured"
    if not np.isfinite(ts):
        ts = float(math.log(max(abs(fit.amplitude), band) / band) / fit.decay_rate) \
            if fit.decay_rate > 0 else float("inf")
        method = "extrapolated"
    swings = oscillates(t, x, fit, noise)
    nan = float("nan")
    return SwayCharacteristics(
        marker=marker, frequency=fit.frequency if swings else nan,
        frequency_std=fit.frequency_std if swings else nan,
        natural_frequency=fit.natural_frequency if swings else nan,
        frequency_spectral=f_spec if swings else nan,
        damping_ratio=fit.damping_ratio if swings else nan,
        damping_ratio_std=fit.damping_ratio_std if swings else nan,
        damping_ratio_logdec=logdec.damping_ratio if swings else nan,
        damping_ratio_logdec_std=logdec.damping_ratio_std if swings else nan, deflection=held,
        settling_time=ts, settling_method=method, settling_band=band, noise=noise,
        amplitude_dependence=list(zip(logdec.amplitudes.tolist(),
                                      logdec.damping_ratios.tolist())),
        damping_trend=logdec.trend, damping_trend_std=logdec.trend_std,
        duration=float(t[-1] - t[0]), fit=fit, logdec=logdec, oscillates=swings)


def characterize(trace: SwayTrace, markers: list[str] | None = None
                 ) -> dict[str, SwayCharacteristics]:
    """Characteristics of every marker of ``trace`` (measured or simulated alike)."""
    held = trace.meta.get("deflection_before_release", {})
    return {m: characterize_marker(trace.time, trace.deflection[m], held.get(m), m)
            for m in (markers or trace.markers)}
