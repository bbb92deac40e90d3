"""Sway metrics of one deflection trace in operation (a marker or the load).

For a deflection x(t) (mm, relative to the reach carriage, zero at the start
of the motion) and the time span of the motion [t_start, t_end] (s) -- and
the peak and residual again for the trace relative to the floor
(``peak_floor``, ``residual_floor``; :mod:`mastsway.scenarios.results`):

* peak deflection: the largest |x| from t_start on (signed, with its time);
* rest value: where the mast comes to rest after the motion (the offset of the
  damped-sinusoid fit when the residual sway oscillates, else the last sample);
* residual amplitude: the largest |x - rest| after t_end;
* settling time: from t_end until x stays within rest +- band (±10 mm by
  default); 0 when it never leaves the band, None when it is still outside at
  the end of the run;
* dominant frequency and damping ratio of the residual sway, from
  :mod:`mastsway.measurements.characteristics` (periodogram, damped-sinusoid
  fit, logarithmic decrement, the swing test ``oscillates``) -- only when the
  residual really oscillates; otherwise "no oscillation" and no f, zeta.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from mastsway.files.jsonsafe import json_safe
from mastsway.measurements.characteristics import (dominant_frequency, fit_damped_sine, log_decrement,
                                                   noise_level, oscillates)

DEFAULT_BAND = 10.0          #: mm, settling band half-width
MIN_AMPLITUDE = 0.01         #: mm, residual sway smaller than this is no oscillation
MIN_SAMPLES = 16


@dataclass
class SwayMetrics:
    """Metrics of one trace; lengths mm, times s (script time unless stated), f Hz."""

    channel: str
    peak_deflection: float
    peak_time: float
    rest_value: float | None
    residual_amplitude: float | None
    settling_time: float | None          # s after the end of the motion
    band: float
    oscillation: bool
    frequency: float | None
    damping_ratio: float | None
    note: str = ""
    # the same trace relative to the floor (global x less the base's travel, pitch kept; what
    # rack clearance needs): peak (signed) and its time, residual amplitude after the motion
    peak_floor: float | None = None
    peak_floor_time: float | None = None
    residual_floor: float | None = None

    def with_floor(self, floor: "SwayMetrics") -> "SwayMetrics":
        """These metrics with the floor-relative peak and residual of ``floor`` (the same
        channel's metrics of its floor-relative trace)."""
        from dataclasses import replace

        return replace(self, peak_floor=floor.peak_deflection, peak_floor_time=floor.peak_time,
                       residual_floor=floor.residual_amplitude)

    def to_dict(self) -> dict:
        return json_safe(asdict(self))

    def describe(self) -> str:
        """Frequency and damping, or why there are none."""
        if self.oscillation:
            return f"f = {self.frequency:.3f} Hz, zeta = {self.damping_ratio:.4f}"
        return self.note or "no oscillation"


def sway_metrics(channel: str, t: np.ndarray, x: np.ndarray, t_start: float, t_end: float,
                 band: float = DEFAULT_BAND) -> SwayMetrics:
    """Metrics of deflection ``x`` (mm) at script times ``t`` (s) for a motion on [t_start, t_end] s."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    during = t >= t_start - 1e-9
    k = int(np.argmax(np.abs(np.where(during, x, 0.0))))
    peak, peak_t = float(x[k]), float(t[k])
    after = t >= t_end - 1e-9
    if after.sum() < MIN_SAMPLES:
        return SwayMetrics(channel, peak, peak_t, None, None, None, band, False, None, None,
                           "the run ends before the motion does")
    tr, xr = t[after], x[after]
    osc = residual_oscillation(tr - tr[0], xr)
    rest = osc[2] if osc else float(xr[-1])
    resid = xr - rest
    outside = np.flatnonzero(np.abs(resid) > band)
    if not outside.size:
        settle = 0.0
    elif outside[-1] == resid.size - 1:
        settle = None
    else:
        settle = float(tr[outside[-1] + 1] - t_end)
    note = "" if osc else "no oscillation"
    return SwayMetrics(channel, peak, peak_t, rest, float(np.abs(resid).max()), settle, band,
                       osc is not None, osc[0] if osc else None, osc[1] if osc else None, note)


def residual_oscillation(tau: np.ndarray, x: np.ndarray) -> tuple[float, float, float] | None:
    """(frequency Hz, damping ratio, offset mm) of the free sway x(tau), or None if it does not oscillate.

    It oscillates when a damped sinusoid (started from the periodogram peak and
    the logarithmic decrement) explains the trace -- amplitude above
    MIN_AMPLITUDE, rms residual below 30 % of it -- and the trace swings through
    the fitted rest position at least twice within at least one fitted period
    (:func:`mastsway.measurements.characteristics.oscillates`).
    """
    if np.ptp(x) < 2 * MIN_AMPLITUDE or tau[-1] <= 0:
        return None
    rate = 1.0 / float(np.median(np.diff(tau)))
    f0 = dominant_frequency(x, rate, fmin=max(0.1, 1.5 / tau[-1]))
    if not np.isfinite(f0) or f0 <= 0:
        return None
    rough = log_decrement(tau, x, f0, float(np.median(x)), from_rest=False)
    z0 = rough.damping_ratio if np.isfinite(rough.damping_ratio) else 0.05
    fit = fit_damped_sine(tau, x, f0, z0)
    if not fit.success or abs(fit.amplitude) < MIN_AMPLITUDE or fit.rms_residual > 0.3 * abs(fit.amplitude):
        return None
    if not oscillates(tau, x, fit, noise_level(x)):
        return None
    return float(fit.frequency), float(fit.damping_ratio), float(fit.offset)
