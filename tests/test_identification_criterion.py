"""The criterion J of eq. 7.1: window, marker weights, time shift, bad input."""
import numpy as np
import pytest

from mastsway.errors import MastswayInputError
from mastsway.identification.criterion import Criterion, parse_markers
from mastsway.identification.measurement import load_measurement
from mastsway.trace import SwayTrace


def _trace(duration=8.0, shift=0.0, rate=60.0, amp=(10.0, 30.0, 60.0), source="m"):
    t = np.arange(int(round(duration * rate)) + 1) / rate
    shape = np.exp(-0.2 * np.maximum(t - shift, 0)) * np.cos(2 * np.pi * 0.5 * np.maximum(t - shift, 0))
    names = ("mast_frame", "middle_guide", "inner_guide")
    return SwayTrace(t, {m: a * shape for m, a in zip(names, amp)}, source)


def test_J_is_the_sum_of_squares_over_the_window():
    meas = _trace(8.0)
    rng = np.random.default_rng(1)
    meas.deflection["mast_frame"] = meas.deflection["mast_frame"] + rng.normal(0, 0.2, meas.time.size)
    sim = _trace(6.1)
    obj = Criterion.from_options("mast_frame", 6.0).bind(meas)
    sel = meas.time <= 6.0 + 1e-9
    expected = np.sum((sim.deflection["mast_frame"][:sel.sum()] - meas.deflection["mast_frame"][sel]) ** 2)
    value = obj.value(sim)
    assert sel.sum() == 361
    assert value.J == pytest.approx(expected, rel=1e-12)
    assert value.rms == pytest.approx(np.sqrt(expected / 361), rel=1e-12)


def test_weighted_markers_add_up():
    meas, sim = _trace(7.0), _trace(7.0, amp=(11.0, 29.0, 63.0))
    single = {m: Criterion.from_options(m, 6.0).bind(meas).value(sim).J
              for m in ("mast_frame", "inner_guide")}
    both = Criterion.from_options("mast_frame=2,inner_guide=0.5", 6.0).bind(meas).value(sim).J
    assert both == pytest.approx(2 * single["mast_frame"] + 0.5 * single["inner_guide"], rel=1e-12)
    assert parse_markers(None) == {"mast_frame": 1.0}


def test_fitted_shift_recovers_a_delayed_release():
    meas = _trace(7.0, shift=0.0123)
    sim = _trace(7.0)
    fixed = Criterion.from_options("mast_frame,inner_guide", 6.0).bind(meas).value(sim)
    free = Criterion.from_options("mast_frame,inner_guide", 6.0, max_shift=0.05).bind(meas).value(sim)
    assert free.shift == pytest.approx(0.0123, abs=2e-4)
    assert free.J < 0.01 * fixed.J


def test_bad_measurements_are_one_line_errors(tmp_path):
    with pytest.raises(MastswayInputError, match="shorter than the 6 s window") as err:
        Criterion.from_options("mast_frame", 6.0).bind(_trace(4.0, source="short.csv"))
    assert "short.csv" in str(err.value)
    only_inner = SwayTrace(np.arange(400) / 60.0, {"inner_guide": np.zeros(400)}, "ig.csv")
    with pytest.raises(MastswayInputError, match="no marker in common"):
        Criterion.from_options("mast_frame", 6.0).bind(only_inner)
    with pytest.raises(MastswayInputError, match="not a model marker"):
        parse_markers("mast_frame,top_of_mast")
    with pytest.raises(MastswayInputError, match="weight must be > 0"):
        parse_markers("mast_frame=-1")


def test_sway_csv_measurement_with_renamed_columns(tmp_path):
    tr = _trace(7.0)
    path = tmp_path / "m.csv"
    tr.deflection = {"MF": tr.deflection["mast_frame"], "IG": tr.deflection["inner_guide"]}
    tr.to_csv(path)
    meas = load_measurement(path, "mast_frame=MF,inner_guide=IG", sway_csv=True)
    assert set(meas.markers) == {"mast_frame", "inner_guide"}
    assert np.allclose(meas.deflection["mast_frame"], tr.deflection["MF"], atol=1e-6)


def test_fit_offset_profiles_a_constant_reference_error_out_of_J():
    """J with a nuisance offset per marker = min over b of sum w (yhat + b - y)^2: a
    measurement shifted by a constant gives the same J, and b is that constant."""
    sim = _trace(6.1)
    rng = np.random.default_rng(2)
    noisy = _trace(8.0)
    for m in noisy.deflection:
        noisy.deflection[m] = noisy.deflection[m] + rng.normal(0, 0.1, noisy.time.size)
    shifted = SwayTrace(noisy.time, {m: v + {"mast_frame": 0.04, "inner_guide": -0.03}.get(m, 0.0)
                                     for m, v in noisy.deflection.items()}, "m")
    crit = Criterion.from_options("mast_frame,inner_guide=0.5", 6.0, fit_offset=True)
    a, b = crit.bind(noisy).value(sim), crit.bind(shifted).value(sim)
    assert b.J == pytest.approx(a.J, rel=1e-9)
    assert b.offsets["mast_frame"] - a.offsets["mast_frame"] == pytest.approx(0.04, abs=1e-9)
    assert b.offsets["inner_guide"] - a.offsets["inner_guide"] == pytest.approx(-0.03, abs=1e-9)
    obj = crit.bind(shifted)
    r = obj.residuals(sim)
    n = len(obj.time)
    assert abs(r[:n].mean()) < 1e-12 and abs(r[n:].mean()) < 1e-12 and obj.n_nuisance == 2
    plain = Criterion.from_options("mast_frame,inner_guide=0.5", 6.0).bind(shifted).value(sim)
    assert plain.J > b.J and plain.offsets == {}
