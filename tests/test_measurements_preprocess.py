"""From recording to sway trace: synthesise -> write QTM TSV -> read -> extract,
compared with the simulation that was written (thesis section 5.3)."""
from __future__ import annotations

import numpy as np
import pytest

from mastsway.errors import MastswayInputError
from mastsway.measurements.characteristics import characterize
from mastsway.measurements.io import read_recording
from mastsway.measurements.preprocess import (extract_sway, is_sway_trace, parse_marker_map,
                                              resolve_marker_map, sway_axis,
                                              trace_from_recording)
from mastsway.measurements.synth import (analytic_sway_result, capture_rotation, free_decay,
                                         write_synthetic_recording)
from mastsway.trace import MODEL_MARKERS, SwayTrace

from paths import QTM_DATA, needs_qtm_data

NOISE = 0.1  # mm


def compare(trace: SwayTrace, truth: SwayTrace) -> dict[str, np.ndarray]:
    """Extracted minus simulated deflection (mm) on the common samples."""
    n = min(len(trace.time), len(truth.time))
    np.testing.assert_allclose(trace.time[:n], truth.time[:n], atol=1e-9)
    return {m: trace.deflection[m][:n] - truth.deflection[m][:n] for m in trace.deflection}


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """The default synthetic recording of the analytic result, written and read back."""
    path = tmp_path_factory.mktemp("synth") / "sway.tsv"
    info = write_synthetic_recording(analytic_sway_result(), path, noise=NOISE)
    return info, read_recording(path)


def test_synthetic_file_looks_like_qtm(synthetic):
    info, rec = synthetic
    raw = info.path.read_bytes()
    lines = raw.split(b"\r\n")
    assert b"\n" not in raw.replace(b"\r\n", b"")  # CRLF only
    keys = [ln.split(b"\t")[0].decode() for ln in lines[:11]]
    assert keys == ["NO_OF_FRAMES", "NO_OF_CAMERAS", "NO_OF_MARKERS", "FREQUENCY",
                    "NO_OF_ANALOG", "ANALOG_FREQUENCY", "DESCRIPTION", "TIME_STAMP",
                    "DATA_INCLUDED", "MARKER_NAMES", "TRAJECTORY_TYPES"]
    assert lines[11].startswith(b"Frame\tTime\tMast frame X\t") and lines[11].endswith(b"\t")
    assert lines[12].startswith(b"1\t0.00000\t")
    assert rec.n_frames == info.n_frames and rec.rate == 60.0
    assert rec.markers == ["Mast frame", "Middle guide", "Inner guide"]
    # a few gaps as empty cells, in the places reported
    assert rec.meta["gap_convention"] == "empty"
    for name, start, length in info.gaps:
        assert rec.missing(name)[start:start + length].all()
    assert sum(int(rec.missing(m).sum()) for m in rec.markers) == \
        len({(n, k) for n, s, ln in info.gaps for k in range(s, s + ln)})


@pytest.mark.parametrize("axis", ["auto", "x"])
def test_round_trip_trace_equals_simulation(synthetic, axis):
    info, rec = synthetic
    ex = extract_sway(rec, axis=axis, window=None)
    # detected release within one sample, trace starting at the release sample
    assert abs(ex.events.release_time - info.release_time) <= 1 / info.rate
    assert ex.trace.meta["release_time"] == pytest.approx(info.release_time, abs=1e-9)
    assert ex.trace.meta["release_frame"] == info.release_frame
    assert ex.events.pull_time < info.pull_time + 0.5
    assert ex.trace.rate == pytest.approx(60.0)
    errors = compare(ex.trace, info.truth)
    assert set(errors) == set(MODEL_MARKERS)
    for m, e in errors.items():
        assert np.std(e) < 1.3 * NOISE, m
        assert np.max(np.abs(e)) < 6 * NOISE, m
        assert abs(np.mean(e)) < 0.05, m
    # the deflection before release is the held deflection
    res = analytic_sway_result()
    for m, d in ex.trace.meta["deflection_before_release"].items():
        assert d == pytest.approx(res.amplitudes[m], abs=0.1)


def test_round_trip_characteristics(synthetic):
    info, rec = synthetic
    trace = extract_sway(rec, axis="auto").trace
    assert trace.time[-1] == pytest.approx(6.0)
    res = analytic_sway_result()
    for m, r in characterize(trace).items():
        assert r.frequency == pytest.approx(res.frequency, rel=0.005)
        assert r.damping_ratio == pytest.approx(res.damping_ratio, rel=0.05)
        assert r.deflection == pytest.approx(res.amplitudes[m], abs=0.1)


@pytest.mark.parametrize("frequency,zeta", [(0.6, 0.02), (1.5, 0.05), (3.0, 0.1)])
def test_release_detected_within_one_sample(tmp_path, frequency, zeta):
    res = analytic_sway_result(frequency=frequency, damping_ratio=zeta)
    for seed in range(3):
        info = write_synthetic_recording(res, tmp_path / "s.tsv", noise=0.2, seed=seed)
        ev = extract_sway(read_recording(info.path), axis="auto").events
        assert ev.method == "kink"
        assert abs(ev.release_time - info.release_time) <= 1 / info.rate


def test_gaps_are_filled_close_to_the_truth(synthetic):
    info, rec = synthetic
    ex = extract_sway(rec, window=None)
    filled = ex.trace.meta["filled_samples"]
    by_model = {v: k for k, v in info.marker_names.items()}
    expected = {}
    for name, start, length in info.gaps:
        expected.setdefault(by_model[name], set()).update(range(start, start + length))
    assert {m: n for m, n in filled.items() if n} == {m: len(v) for m, v in expected.items()}
    res = analytic_sway_result()
    t_script = ex.time - 2.0 + res.pre_pull_time  # the file starts 2 s before pre-pull
    for m, rows in expected.items():
        rows = np.array(sorted(rows))
        truth = np.interp(t_script[rows], res.time, res.marker_positions[m][:, 0]) \
            - res.reference[m][0]
        assert np.max(np.abs(ex.deflection[m][rows] - truth)) < 6 * NOISE


def test_gaps_written_as_zeros(tmp_path):
    info = write_synthetic_recording(analytic_sway_result(), tmp_path / "z.tsv",
                                     gap_style="zeros")
    rec = read_recording(info.path)
    assert rec.meta["gap_convention"] == "zeros"
    e = compare(extract_sway(rec).trace, info.truth)
    assert max(np.max(np.abs(v)) for v in e.values()) < 6 * info.noise


def test_resampled_from_100_hz(tmp_path):
    res = analytic_sway_result(rate=100.0, frequency=1.3, damping_ratio=0.05)
    info = write_synthetic_recording(res, tmp_path / "r.tsv", noise=NOISE)
    rec = read_recording(info.path)
    assert rec.rate == 100.0
    ex = extract_sway(rec, axis="auto")
    trace = ex.trace
    assert trace.meta["resampled"] and trace.rate == pytest.approx(60.0)
    assert abs(ex.events.release_time - info.release_time) <= 1 / 100.0
    np.testing.assert_allclose(trace.time, np.arange(361) / 60.0, atol=1e-12)
    for m, amp in res.amplitudes.items():
        truth = amp * free_decay(trace.time, 1.3, 0.05)
        err = trace.deflection[m] - truth
        assert np.max(np.abs(err)) < 5 * NOISE and abs(np.mean(err)) < 0.05


def test_rotated_capture_frame(tmp_path):
    """A capture frame yawed 30 deg from the truck: the named axis x sees cos 30 of the
    sway, the rotation (an angle) and the automatic axis see all of it."""
    info = write_synthetic_recording(analytic_sway_result(), tmp_path / "rot.tsv",
                                     rotation_deg=(30.0, 0.0, 0.0), noise=NOISE)
    rec = read_recording(info.path)
    held = {}
    for axis in ("x", 30.0, "30deg", "auto"):
        ex = extract_sway(rec, axis=axis)
        held[str(axis)] = ex.trace.meta["deflection_before_release"]["inner_guide"]
        if axis != "x":
            np.testing.assert_allclose(ex.axis, capture_rotation(30, 0, 0)[:, 0], atol=2e-3)
            e = compare(ex.trace, info.truth)
            assert max(np.max(np.abs(v)) for v in e.values()) < 6 * NOISE
    assert held["x"] == pytest.approx(np.cos(np.radians(30)) * 40.0, abs=0.15)
    assert held["auto"] == pytest.approx(40.0, abs=0.1)


def test_sway_axis_specs():
    np.testing.assert_array_equal(sway_axis("-y"), [0, -1, 0])
    np.testing.assert_allclose(sway_axis(90.0), [0, 1, 0], atol=1e-15)
    d = np.outer(np.sin(np.linspace(0, 20, 500)), [-0.6, 0.8, 0.0])
    np.testing.assert_allclose(sway_axis("auto", d), [0.6, -0.8, 0.0], atol=1e-12)
    with pytest.raises(MastswayInputError, match="--axis"):
        sway_axis("w")


def test_marker_map_by_name_height_and_explicit(tmp_path):
    res = analytic_sway_result()
    names = {"mast_frame": "T3", "middle_guide": "T1", "inner_guide": "T2"}
    info = write_synthetic_recording(res, tmp_path / "m.tsv", marker_names=names)
    rec = read_recording(info.path)
    assert resolve_marker_map(rec) == names  # by height: mast frame lowest
    explicit = parse_marker_map("inner_guide=T2, mast_frame=T3")
    assert resolve_marker_map(rec, explicit) == {"mast_frame": "T3", "inner_guide": "T2"}
    ex = extract_sway(rec, explicit)
    assert ex.trace.markers == ["mast_frame", "inner_guide"]
    upper = {"mast_frame": "MAST_FRAME", "middle_guide": "middle-guide top",
             "inner_guide": "InnerGuide"}
    rec2 = read_recording(write_synthetic_recording(res, tmp_path / "u.tsv",
                                                    marker_names=upper).path)
    assert resolve_marker_map(rec2) == upper
    with pytest.raises(MastswayInputError, match="'T9'"):
        resolve_marker_map(rec, {"inner_guide": "T9"})
    with pytest.raises(MastswayInputError, match="MODEL=NAME"):
        parse_marker_map("inner_guide")


def test_release_time_override(synthetic):
    info, rec = synthetic
    given = extract_sway(rec, release_time=info.release_time + 0.2)
    assert given.events.detected is False
    assert given.trace.meta["release_time"] == pytest.approx(info.release_time + 0.2)
    detected = extract_sway(rec)
    k = 12  # 0.2 s at 60 Hz
    np.testing.assert_allclose(given.trace.deflection["inner_guide"][:-k],
                               detected.trace.deflection["inner_guide"][k:], atol=1e-9)


def test_reference_at_the_end(tmp_path):
    res = analytic_sway_result(damping_ratio=0.12)  # fully decayed after 10 s
    info = write_synthetic_recording(res, tmp_path / "e.tsv", noise=NOISE)
    ex = extract_sway(read_recording(info.path), reference="end", window=None)
    assert ex.reference_window[1] == pytest.approx(ex.time[-1])
    e = compare(ex.trace, info.truth)
    assert max(abs(np.mean(v)) for v in e.values()) < 0.05


@needs_qtm_data
def test_sixdof_body_serves_as_marker():
    path = QTM_DATA / "isabella_rec2022_truv_6dof_two_bodies.tsv"
    rec = read_recording(path)
    assert resolve_marker_map(rec, {"inner_guide": "DroneElCapitan"}) == \
        {"inner_guide": "DroneElCapitan"}
    with pytest.raises(MastswayInputError, match="'DroneElCapitan' .*gap of"):
        extract_sway(rec, {"inner_guide": "DroneElCapitan"})


def test_simulation_csv_is_a_trace(synthetic, tmp_path):
    info, _ = synthetic
    path = tmp_path / "sim.csv"
    info.truth.to_csv(path)
    rec = read_recording(path)
    assert rec.kind == "1d" and is_sway_trace(rec)
    trace = trace_from_recording(rec, window=None)
    for m in MODEL_MARKERS:
        np.testing.assert_allclose(trace.deflection[m], info.truth.deflection[m], atol=1e-6)
    assert trace_from_recording(rec).time[-1] == pytest.approx(6.0, abs=1e-6)


def test_plain_csv_recording(tmp_path, synthetic):
    """time + one column per marker (already the sway coordinate), pull and release in it."""
    info, rec = synthetic
    ex = extract_sway(rec, window=None)
    path = tmp_path / "plain.csv"
    cols = {"A": "mast_frame", "B": "middle_guide", "C": "inner_guide"}
    data = np.column_stack([ex.time] + [ex.deflection[m] + 100.0 for m in cols.values()])
    np.savetxt(path, data, delimiter=",", header="time,A,B,C", comments="", fmt="%.4f")
    rec1 = read_recording(path)
    assert not is_sway_trace(rec1)
    out = extract_sway(rec1, {m: k for k, m in cols.items()}, window=None)
    assert out.trace.meta["release_time"] == pytest.approx(info.release_time)
    e = compare(out.trace, info.truth)
    assert max(np.max(np.abs(v)) for v in e.values()) < 6 * NOISE


def test_with_the_real_simulator(tmp_path):
    """One end-to-end check through mastsway.simulation.run_sway_test."""
    from mastsway.simulation import run_sway_test

    result = run_sway_test(11000.0, 1000.0)
    info = write_synthetic_recording(result, tmp_path / "sim.tsv", noise=NOISE)
    ex = extract_sway(read_recording(info.path), axis="auto", window=None)
    assert abs(ex.events.release_time - info.release_time) <= 1 / info.rate
    e = compare(ex.trace, info.truth)
    for m, v in e.items():
        assert np.std(v) < 1.5 * NOISE and np.max(np.abs(v)) < 8 * NOISE, m
