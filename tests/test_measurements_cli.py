"""``mastsway inspect``, ``characterize`` and ``synth``."""
from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

import mastsway.simulation
from mastsway.cli import main
from mastsway.measurements.io import read_recording
from mastsway.measurements.synth import analytic_sway_result, write_synthetic_recording
from mastsway.trace import MODEL_MARKERS

from paths import QTM_DATA, missing_testdata, needs_qtm_data
from sway_fit import sway_frequency_and_damping

DATA = QTM_DATA
EXPECTED = json.loads((DATA / "expected.json").read_text()) if missing_testdata() is None else {}
FILES = sorted(k for k in EXPECTED if not k.startswith("_"))


def run_cli(*args: str):
    result = CliRunner().invoke(main, [str(a) for a in args])
    assert result.exit_code == 0, result.output
    return result


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "sway.tsv"
    return write_synthetic_recording(analytic_sway_result(), path)


@needs_qtm_data
@pytest.mark.parametrize("name", FILES)
def test_inspect_json_matches_expected(name):
    info = json.loads(run_cli("inspect", DATA / name, "--json").stdout)
    exp = EXPECTED[name]
    assert info["frames"] == exp.get("NO_OF_FRAMES", exp.get("frames"))
    assert info["frequency"] == exp.get("FREQUENCY", exp.get("frequency_hz"))
    assert info["first_frame"] == exp["first_frame_number"]
    if "body_names" in exp:
        assert info["bodies"] == exp["body_names"] == info["markers"]
        assert info["kind"] == "6dof"
    else:
        assert info["markers"] == exp["marker_names"]
        assert "bodies" not in info
    missing = sum(g["missing"] for g in info["gaps"].values())
    assert missing == exp.get("missing_marker_samples_total", exp.get("missing_body_samples_total"))
    assert info["duration"] == pytest.approx((info["frames"] - 1) / info["frequency"])


def test_inspect_text(synthetic):
    out = run_cli("inspect", synthetic.path).stdout
    assert f"{synthetic.n_frames} frames at 60 Hz" in out
    for name in synthetic.marker_names.values():
        assert name in out
    assert "gaps, longest" in out


def test_characterize_json(synthetic, tmp_path):
    png = tmp_path / "c.png"
    out = json.loads(run_cli("characterize", synthetic.path, "--json", "--plot", png,
                             "--axis", "auto").stdout)
    res = analytic_sway_result()
    assert out["release_time"] == pytest.approx(synthetic.release_time, abs=1 / 60)
    assert out["release_frame"] == synthetic.release_frame
    assert list(out["markers"]) == list(MODEL_MARKERS)
    for m, r in out["markers"].items():
        assert r["frequency"] == pytest.approx(res.frequency, rel=0.005)
        assert r["damping_ratio"] == pytest.approx(res.damping_ratio, rel=0.05)
        assert r["deflection"] == pytest.approx(res.amplitudes[m], abs=0.1)
        assert r["release_time"] == out["release_time"]
        assert r["frequency_std"] > 0 and r["damping_ratio_std"] > 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_characterize_marker_map_and_window(synthetic):
    out = json.loads(run_cli("characterize", synthetic.path, "--json", "--window", "3",
                             "--marker-map", "inner_guide=Inner guide").stdout)
    assert list(out["markers"]) == ["inner_guide"]
    assert out["window"] == pytest.approx(3.0)
    assert out["marker_map"] == {"inner_guide": "Inner guide"}


def test_characterize_simulation_csv(synthetic, tmp_path):
    path = tmp_path / "simulate.csv"
    synthetic.truth.to_csv(path)
    out = json.loads(run_cli("characterize", path, "--json").stdout)
    res = analytic_sway_result()
    assert out["release_time"] == 0.0
    for m, r in out["markers"].items():
        assert r["frequency"] == pytest.approx(res.frequency, rel=1e-3)
        assert r["damping_ratio"] == pytest.approx(res.damping_ratio, rel=1e-2)
        assert r["deflection"] == pytest.approx(res.amplitudes[m], abs=1e-3)


def test_characterize_table(synthetic):
    out = run_cli("characterize", synthetic.path).stdout
    assert f"release at {synthetic.release_time:.3f} s" in out
    assert all(m in out for m in MODEL_MARKERS)
    # the settling time names its band, the one the JSON gives
    js = json.loads(run_cli("characterize", synthetic.path, "--json").stdout)
    first = next(iter(js["markers"]))
    band = js["markers"][first]["settling_band"]
    row = next(line for line in out.splitlines() if line.startswith(first))
    assert f"±{band:.3g} mm" in row and "2% of the deflection before release" in out


def test_synth_command_passes_mast_options(tmp_path, monkeypatch):
    calls = []

    def fake_run(height_mm, load_kg, **kwargs):
        calls.append((height_mm, load_kg, kwargs))
        return analytic_sway_result(frequency=1.7)

    monkeypatch.setattr(mastsway.simulation, "run_sway_test", fake_run)
    out = tmp_path / "s.tsv"
    truth = tmp_path / "truth.csv"
    text = run_cli("synth", "--height", "9500", "--load", "500", "--set", "kappa1=4e9",
                   "--out", out, "--truth", truth, "--seed", "4").stdout
    assert calls == [(9500.0, 500.0, {"model_file": None, "overrides": ("kappa1=4e9",),
                                      "params": None})]
    assert "release at" in text
    rec = read_recording(out)
    assert rec.markers == ["Mast frame", "Middle guide", "Inner guide"]
    assert "H=9500 mm M=500 kg" in rec.meta["header"]["DESCRIPTION"][0]
    js = json.loads(run_cli("characterize", out, "--json").stdout)
    assert js["markers"]["inner_guide"]["frequency"] == pytest.approx(1.7, rel=0.005)
    assert read_recording(truth).markers == list(MODEL_MARKERS)


def test_synth_with_the_real_simulator(tmp_path):
    """synth's truth is `mastsway simulate`'s sway for the same options, and characterize finds
    in the noisy recording the frequency and deflection of that sway (fitted here)."""
    out, truth, sim = tmp_path / "real.tsv", tmp_path / "truth.csv", tmp_path / "sim.csv"
    options = ["--height", "11000", "--load", "1000", "--params", "table-7.2"]
    run_cli("synth", *options, "--out", out, "--truth", truth)
    run_cli("simulate", *options, "--out", sim)
    rec = read_recording(out)
    assert rec.rate == 60.0 and len(rec.markers) == 3
    expected = np.loadtxt(sim, delimiter=",", skiprows=1)
    got = np.loadtxt(truth, delimiter=",", skiprows=1)
    n = min(len(expected), len(got))
    assert n >= 360
    np.testing.assert_allclose(got[:n], expected[:n], atol=1e-5)
    js = json.loads(run_cli("characterize", out, "--json").stdout)
    assert set(js["markers"]) == set(MODEL_MARKERS)
    window = expected[:, 0] <= js["window"] + 1e-9
    for i, m in enumerate(MODEL_MARKERS, start=1):
        f, zeta = sway_frequency_and_damping(expected[window, 0], expected[window, i])
        assert js["markers"][m]["frequency"] == pytest.approx(f, rel=0.005), m
        assert js["markers"][m]["damping_ratio"] == pytest.approx(zeta, rel=0.1), m
        assert js["markers"][m]["deflection"] == pytest.approx(expected[0, i], abs=0.3), m


