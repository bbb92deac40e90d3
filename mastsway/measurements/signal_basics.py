"""The few scipy.signal and scipy.stats routines the sway characteristics use, in numpy.

Importing ``scipy.signal`` takes 0.8 s and ``scipy.stats`` 0.65 s (scipy 1.17
on a 2-core machine: both decorate every public function's docstring at
import), a third of ``mastsway simulate``'s wall time for a summary that
needs five small routines (issue 12).  Each function here computes what the
scipy routine named in its docstring computes, for the arguments used here
(:func:`detrend` refuses NaN or infinite samples, as scipy's does);
``tests/test_measurements_signal_basics.py`` checks them against scipy on
noisy, quantised and decaying traces.
"""
from __future__ import annotations

import math

import numpy as np


def _finite(x) -> np.ndarray:
    """x as a float array; ValueError (scipy's message) if a sample is NaN or infinite."""
    x = np.asarray(x, float)
    if not np.all(np.isfinite(x)):
        raise ValueError("array must not contain infs or NaNs")
    return x


def savgol_coeffs(window: int, order: int) -> np.ndarray:
    """``scipy.signal.savgol_coeffs(window, order)``: the weights (window,) that give the
    least-squares polynomial of ``order`` through an odd ``window`` of samples at its centre."""
    half = window // 2
    z = np.arange(-half, half + 1, dtype=float)
    return np.linalg.pinv(np.vander(z, order + 1, increasing=True))[0][::-1]


def savgol_filter(x: np.ndarray, window: int, order: int) -> np.ndarray:
    """``scipy.signal.savgol_filter(x, window, order)`` (mode ``"interp"``): each sample replaced
    by the least-squares polynomial of ``order`` over the odd ``window`` centred on it; the first
    and last window // 2 samples by the polynomial fitted to the first and last ``window``."""
    x = np.asarray(x, float)
    half = window // 2
    out = np.convolve(x, savgol_coeffs(window, order)[::-1], mode="same")
    z = np.arange(window, dtype=float)
    out[:half] = np.polyval(np.polyfit(z, x[:window], order), z[:half])
    out[-half:] = np.polyval(np.polyfit(z, x[-window:], order), z[-half:])
    return out


def detrend(x: np.ndarray) -> np.ndarray:
    """``scipy.signal.detrend(x)``: x less its least-squares straight line."""
    x = _finite(x)
    k = np.arange(len(x), dtype=float)
    return x - np.polyval(np.polyfit(k, x, 1), k)


def periodogram(x: np.ndarray, rate: float, nfft: int) -> tuple[np.ndarray, np.ndarray]:
    """``scipy.signal.periodogram(x, fs=rate, window="boxcar", nfft=nfft)``: frequencies (Hz)
    and the one-sided power spectral density (unit of x squared per Hz) of x less its mean,
    zero-padded to ``nfft`` samples."""
    x = np.asarray(x, float)
    power = np.abs(np.fft.rfft(x - x.mean(), nfft)) ** 2 / (rate * len(x))
    power[1:(nfft + 1) // 2] *= 2.0          # one-sided: all but the zero (and Nyquist) bins twice
    return np.fft.rfftfreq(nfft, 1.0 / rate), power


def _local_maxima(x: np.ndarray) -> np.ndarray:
    """Indices of the local maxima of x; a flat top counts once, at its middle (left if even)."""
    peaks, i, last = [], 1, len(x) - 1
    while i < last:
        if x[i - 1] < x[i]:
            ahead = i + 1
            while ahead < last and x[ahead] == x[i]:
                ahead += 1
            if x[ahead] < x[i]:
                peaks.append((i + ahead - 1) // 2)
                i = ahead
        i += 1
    return np.array(peaks, dtype=np.intp)


def _apart(peaks: np.ndarray, heights: np.ndarray, distance: int) -> np.ndarray:
    """Which peaks to keep so that none is within ``distance`` samples of a higher kept one."""
    keep = np.ones(len(peaks), dtype=bool)
    for j in np.argsort(heights)[::-1]:
        if not keep[j]:
            continue
        near = np.abs(peaks - peaks[j]) < distance
        near[j] = False
        keep[near] = False
    return keep


def _prominence(x: np.ndarray, peak: int) -> float:
    """How far x falls from ``peak`` before it reaches a higher sample (or an end), on the side
    where it falls less."""
    top = x[peak]
    left = np.flatnonzero(x[:peak] > top)
    right = np.flatnonzero(x[peak + 1:] > top)
    lo = left[-1] + 1 if left.size else 0
    hi = peak + 1 + right[0] if right.size else len(x)
    return float(top - max(x[lo:peak + 1].min(), x[peak:hi].min()))


def find_peaks(x: np.ndarray, distance: int, prominence: float) -> np.ndarray:
    """``scipy.signal.find_peaks(x, distance=distance, prominence=prominence)[0]``: the local
    maxima of x at least ``distance`` samples apart (the higher one kept) whose prominence is at
    least ``prominence`` (unit of x)."""
    x = np.asarray(x, float)
    peaks = _local_maxima(x)
    if peaks.size and distance > 1:
        peaks = peaks[_apart(peaks, x[peaks], math.ceil(distance))]
    return np.array([p for p in peaks if _prominence(x, p) >= prominence], dtype=np.intp)


def line_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Slope of the least-squares line through (x, y) and its standard error (unit of y per unit
    of x): ``scipy.stats.linregress(x, y)``'s ``slope`` and ``stderr`` (at least 3 points)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    sxx, sxy, _, syy = np.cov(x, y, bias=True).flat
    slope = sxy / sxx
    r2 = min(sxy * sxy / (sxx * syy), 1.0) if sxx > 0 and syy > 0 else 0.0
    return float(slope), float(math.sqrt((1.0 - r2) * syy / sxx / (len(x) - 2)))
