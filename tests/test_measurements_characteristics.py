"""Sway characteristics (thesis 8.2) of analytic traces with known f and zeta."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mastsway.measurements.characteristics import (characterize, characterize_marker,
                                                   dominant_frequency, fit_damped_sine,
                                                   log_decrement, noise_level,
                                                   zeta_from_decrement)
from mastsway.measurements.synth import free_decay
from mastsway.trace import SwayTrace

RATE = 60.0
T6 = np.arange(0.0, 6.0 + 1e-9, 1.0 / RATE)  # the 6 s fit window at the model rate


def decay(f: float, zeta: float, amplitude: float = 20.0, noise: float = 0.2, seed: int = 0,
          t: np.ndarray = T6, offset: float = 0.3) -> np.ndarray:
    """A released-from-rest damped oscillation (damped frequency f Hz) with white noise."""
    rng = np.random.default_rng(seed)
    return offset + amplitude * free_decay(t, f, zeta) + rng.normal(0.0, noise, t.size)


@pytest.mark.parametrize("f", [0.8, 1.5, 2.5])
@pytest.mark.parametrize("zeta", [0.02, 0.05, 0.1])
def test_frequency_and_damping_recovered(f, zeta):
    """Realistic noise: 0.2 mm on a 20 mm deflection, 6 s at 60 Hz."""
    for seed in range(3):
        r = characterize_marker(T6, decay(f, zeta, seed=seed))
        assert r.frequency == pytest.approx(f, rel=0.005)
        assert r.damping_ratio == pytest.approx(zeta, rel=0.05)
        assert r.natural_frequency == pytest.approx(f / math.sqrt(1 - zeta ** 2), rel=0.005)
        assert r.frequency_spectral == pytest.approx(f, rel=0.05)
        # the log decrement is the cruder method: 10 %
        assert r.damping_ratio_logdec == pytest.approx(zeta, rel=0.10)
        assert r.noise == pytest.approx(0.2, rel=0.3)


def test_reported_uncertainty_matches_the_scatter():
    f, zeta = 1.2, 0.04
    fits = [characterize_marker(T6, decay(f, zeta, amplitude=8.0, noise=0.4, seed=s))
            for s in range(20)]
    z = np.array([r.damping_ratio for r in fits])
    fr = np.array([r.frequency for r in fits])
    z_std = np.mean([r.damping_ratio_std for r in fits])
    f_std = np.mean([r.frequency_std for r in fits])
    assert 0.5 < np.std(z) / z_std < 2.0
    assert 0.5 < np.std(fr) / f_std < 2.0
    assert abs(np.mean(z) - zeta) < 3 * z_std


def test_fit_of_a_phase_shifted_sinusoid():
    t = T6
    wd = 2 * np.pi * 1.7
    x = -4.0 + 15.0 * np.exp(-0.06 / math.sqrt(1 - 0.06 ** 2) * wd * t) * np.cos(wd * t + 1.1)
    fit = fit_damped_sine(t, x)
    assert fit.success
    assert fit.frequency == pytest.approx(1.7, rel=1e-6)
    assert fit.damping_ratio == pytest.approx(0.06, rel=1e-5)
    assert fit.offset == pytest.approx(-4.0, abs=1e-5)
    assert fit.amplitude == pytest.approx(15.0, rel=1e-5)
    assert fit.phase == pytest.approx(1.1, abs=1e-5)
    np.testing.assert_allclose(fit(t), x, atol=1e-5)
    np.testing.assert_allclose(fit.envelope(t)[[0, -1]],
                               15.0 * np.exp(-fit.decay_rate * t[[0, -1]]))


def test_log_decrement_of_exact_decay():
    t = np.arange(0, 8, 1 / RATE)
    x = 10.0 * free_decay(t, 1.0, 0.03)
    ld = log_decrement(t, x, 1.0)
    assert ld.damping_ratio == pytest.approx(0.03, rel=0.01)
    # extrema of a free decay from rest are at k / (2 f)
    np.testing.assert_allclose(ld.peak_times, np.arange(len(ld.peak_times)) * 0.5, atol=5e-3)
    assert np.all(np.sign(ld.peak_values[:-1]) != np.sign(ld.peak_values[1:]))
    # linear system: the same zeta at every amplitude
    np.testing.assert_allclose(ld.damping_ratios, 0.03, rtol=0.02)
    assert abs(ld.trend) < 1e-4


def test_amplitude_dependent_damping_is_reported():
    """Viscous plus Coulomb friction (like roller clearance, damping depends on amplitude):
    the equivalent zeta grows as the amplitude falls."""
    w = 2 * np.pi * 1.2

    def rhs(_t, y):
        return [y[1], -w ** 2 * y[0] - 2 * 0.01 * w * y[1] - 40.0 * np.tanh(y[1] / 0.5)]

    t = np.arange(0, 6 + 1e-9, 1 / RATE)
    sol = solve_ivp(rhs, (0, 6), [30.0, 0.0], t_eval=t, rtol=1e-9, atol=1e-9)
    x = sol.y[0] + np.random.default_rng(0).normal(0, 0.1, t.size)
    r = characterize_marker(t, x)
    amps, zetas = np.array(r.amplitude_dependence).T
    assert len(amps) >= 6
    assert r.damping_trend < 0 and abs(r.damping_trend) > 3 * r.damping_trend_std
    assert zetas[np.argmin(amps)] > 2 * zetas[np.argmax(amps)]


def test_settling_time_measured_and_extrapolated():
    f, zeta, amp = 1.5, 0.08, 20.0
    decay_rate = zeta / math.sqrt(1 - zeta ** 2) * 2 * math.pi * f
    t_env = math.log(1 / 0.02) / decay_rate  # envelope reaches 2 % of the deflection
    t15 = np.arange(0, 15, 1 / RATE)
    long = characterize_marker(t15, decay(f, zeta, amp, noise=0.05, t=t15, offset=0.0))
    assert long.settling_method == "measured"
    assert long.settling_band == pytest.approx(0.02 * amp, rel=0.02)
    assert t_env - 0.5 / f <= long.settling_time <= t_env + 0.1
    short = characterize_marker(T6[:180], decay(f, zeta, amp, noise=0.05, t=T6[:180],
                                                offset=0.0))
    assert short.settling_method == "extrapolated"
    assert short.settling_time == pytest.approx(t_env, rel=0.05)


def test_deflection_from_meta_or_first_sample():
    x = decay(1.0, 0.05)
    trace = SwayTrace(T6, {"inner_guide": x, "mast_frame": 0.5 * x})
    res = characterize(trace)
    assert list(res) == ["inner_guide", "mast_frame"]
    assert res["inner_guide"].deflection == x[0]
    trace.meta["deflection_before_release"] = {"inner_guide": 20.3, "mast_frame": 10.1}
    res = characterize(trace, ["mast_frame"])
    assert list(res) == ["mast_frame"] and res["mast_frame"].deflection == 10.1


def test_to_dict_is_json_ready():
    import json

    d = characterize_marker(T6[:60], decay(1.0, 0.3, t=T6[:60])).to_dict()
    text = json.dumps(d, allow_nan=False)
    assert "frequency" in d and "damping_ratio" in d and "amplitude_dependence" in d
    assert json.loads(text)["marker"] == ""


def test_helpers():
    assert zeta_from_decrement(2 * math.pi * 0.05 / math.sqrt(1 - 0.05 ** 2)) == \
        pytest.approx(0.05)
    rng = np.random.default_rng(1)
    t = np.arange(0, 10, 1 / RATE)
    x = 30 * np.sin(2 * np.pi * 0.7 * t) + rng.normal(0, 0.25, t.size)
    assert noise_level(x) == pytest.approx(0.25, rel=0.2)
    assert dominant_frequency(x, RATE) == pytest.approx(0.7, abs=0.01)


def test_characteristics_do_not_import_the_readers():
    """``simulate``'s summary needs only the characteristics: importing them leaves the
    package's readers, pre-processing and synthesiser unimported; the package still
    offers them by name."""
    import subprocess
    import sys

    code = ("import sys, mastsway.measurements.characteristics\n"
            "heavy = [m for m in ('mastsway.measurements.preprocess', 'mastsway.measurements.io',\n"
            "         'mastsway.measurements.synth') if m in sys.modules]\n"
            "assert not heavy, heavy\n"
            "from mastsway.measurements import extract_sway, read_recording\n"
            "assert 'mastsway.measurements.preprocess' in sys.modules\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
