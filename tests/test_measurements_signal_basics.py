"""The numpy stand-ins for scipy.signal / scipy.stats (signal_basics) against scipy itself."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy import signal, stats

from mastsway.measurements import characteristics, signal_basics as sb
from mastsway.measurements.synth import free_decay


def traces():
    """Noise, a noisy decay, a decay quantised to 0.5 (flat tops, equal peaks), short ones."""
    rng = np.random.default_rng(7)
    t = np.arange(0.0, 6.0, 1 / 60)
    decay = 40 * free_decay(t, 0.47, 0.02) + rng.normal(0, 0.1, t.size)
    return {"noise": rng.normal(0, 1, 400), "decay": decay, "quantised": np.round(decay * 2) / 2,
            "steps": np.repeat(rng.integers(0, 4, 60), 3).astype(float), "short": rng.normal(0, 1, 11)}


def flat(value, path=""):
    """A nested result as {path: number}, its strings and flags in the path (pytest.approx
    compares flat dicts only)."""
    if isinstance(value, dict):
        return {k: v for key, item in value.items() for k, v in flat(item, f"{path}/{key}").items()}
    if isinstance(value, (list, tuple)):
        return {k: v for i, item in enumerate(value) for k, v in flat(item, f"{path}/{i}").items()}
    if isinstance(value, (str, bool)) or value is None:
        return {f"{path}={value}": 0.0}
    return {path: float(value)}


@pytest.mark.parametrize("name", list(traces()))
def test_find_peaks_equals_scipy(name):
    x = traces()[name]
    for sgn in (1.0, -1.0):
        for distance, prominence in ((1, 0.0), (5, 0.2), (17, 2.0), (60, 0.0)):
            ours = sb.find_peaks(sgn * x, distance, prominence)
            theirs, _ = signal.find_peaks(sgn * x, distance=distance, prominence=prominence)
            assert ours.tolist() == theirs.tolist(), (sgn, distance, prominence)


@pytest.mark.parametrize("name", ["noise", "decay", "quantised", "short"])
def test_filters_spectra_and_lines_equal_scipy(name):
    x = traces()[name]
    for window, order in ((9, 4), (5, 2), (11, 2)):
        assert np.allclose(sb.savgol_coeffs(window, order), signal.savgol_coeffs(window, order), atol=1e-12)
        if len(x) >= window:
            assert np.allclose(sb.savgol_filter(x, window, order), signal.savgol_filter(x, window, order),
                               rtol=0, atol=1e-9 * np.abs(x).max())
    assert np.allclose(sb.detrend(x), signal.detrend(x), atol=1e-9 * np.abs(x).max())
    for nfft in (len(x), 8192, 8193):
        f, p = sb.periodogram(x, 60.0, nfft)
        f_s, p_s = signal.periodogram(x, fs=60.0, window="boxcar", nfft=nfft)
        assert np.allclose(f, f_s) and np.allclose(p, p_s, rtol=1e-9, atol=1e-12 * p_s.max())
    k = np.arange(len(x), dtype=float)
    reg = stats.linregress(k, x)
    assert np.allclose(sb.line_fit(k, x), (reg.slope, reg.stderr), rtol=1e-9, atol=1e-15)


def test_non_finite_samples_are_refused_as_scipy_refuses_them():
    """scipy's detrend refuses a NaN or infinite sample, and so characterize_marker did; they still
    do (a summary of a broken trace is an error, not a number)."""
    t = np.arange(0.0, 6.0, 1 / 60)
    for value in (np.nan, np.inf):
        x = traces()["decay"].copy()
        x[100] = value
        with pytest.raises(ValueError, match="infs or NaNs"):
            signal.detrend(x)
        with pytest.raises(ValueError, match="infs or NaNs"):
            sb.detrend(x)
        with pytest.raises(ValueError, match="infs or NaNs"):
            characteristics.characterize_marker(t, x)


def test_characteristics_unchanged_by_the_stand_ins(monkeypatch):
    """Every characteristic of noisy decays (frequency, both dampings, their errors, the
    amplitude dependence, settling) is what the scipy routines give."""
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 12.0, 1 / 60)
    cases = [5.0 + a * free_decay(t, f, z) + rng.normal(0, 0.15, t.size)
             for a, f, z in ((80, 0.47, 0.012), (12, 0.9, 0.05), (30, 1.6, 0.003))]
    ours = [characteristics.characterize_marker(t, x).to_dict() for x in cases]
    monkeypatch.setattr(sb, "savgol_filter", lambda x, w, o: signal.savgol_filter(x, w, o))
    monkeypatch.setattr(sb, "detrend", signal.detrend)
    monkeypatch.setattr(sb, "periodogram",
                        lambda x, rate, nfft: signal.periodogram(x, fs=rate, window="boxcar", nfft=nfft))
    monkeypatch.setattr(sb, "find_peaks", lambda x, d, p: signal.find_peaks(x, distance=d, prominence=p)[0])
    monkeypatch.setattr(sb, "line_fit", lambda x, y: tuple(getattr(stats.linregress(x, y), a)
                                                           for a in ("slope", "stderr")))
    theirs = [characteristics.characterize_marker(t, x).to_dict() for x in cases]
    assert flat(ours) == pytest.approx(flat(theirs), rel=1e-9, nan_ok=True)


def test_the_summary_imports_neither_scipy_signal_nor_scipy_stats():
    """The point of the stand-ins: ``simulate``'s summary loads without the 1.5 s of imports."""
    code = ("import sys, mastsway.measurements.characteristics\n"
            "slow = [m for m in ('scipy.signal', 'scipy.stats') if m in sys.modules]\n"
            "assert not slow, slow\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
