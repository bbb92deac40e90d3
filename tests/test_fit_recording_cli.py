"""`mastsway fit` on a QTM recording from the command line: default reference offset, marker map,
axis, release time, --method grid, --max-shift and --method global (CMA-ES).

The recording is the whole script simulated tightly at known parameters on a grid point, written
in a capture frame turned 90 degrees (the sway runs along capture +Y) with markers named MF, MG
and IG, 0.1 mm noise and gaps.  Every fit runs in this process (--workers 1) on a 3 x 3 grid.
"""
import json

import numpy as np
import pytest
from click.testing import CliRunner

from mastsway.cli import main
from mastsway.measurements.synth import write_synthetic_recording
from mastsway.simulation import run_sway_test

H, M = 11000.0, 1000.0
TRUTH = {"kappa2": 1.9e9, "c3": 1.2e9}                 # over table-7.2 at 11 m / 1000 kg
SPACE = '[theta1]\nkappa2 = [1.7e9, 1.9e9, 2.1e9]\nc3 = [6e8, 1.2e9, 2.4e9]\n'
NAMES = {"mast_frame": "MF", "middle_guide": "MG", "inner_guide": "IG"}
MAP = ",".join(f"{m}={n}" for m, n in NAMES.items())
NOISE = 0.1   # mm

pytestmark = pytest.mark.xdist_group("fit_recording")     # one worker builds the fixtures


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fitrec")
    result = run_sway_test(H, M, params="table-7.2", overrides=["solver.rtol=1e-8"]
                           + [f"{n}={v!r}" for n, v in TRUTH.items()])
    info = write_synthetic_recording(result, folder / "rec.tsv", noise=NOISE, seed=2,
                                     rotation_deg=(90.0, 0.4, -0.3), marker_names=NAMES)
    (folder / "space.toml").write_text(SPACE)
    return folder, info


def fit(folder, out, *extra, expect=0):
    args = ["fit", str(folder / "rec.tsv"), "--height", str(H), "--load", str(M), "--params", "table-7.2",
            "--set", "solver.rtol=1e-4", "--set", "solver.fit_rtol=1e-5", "--space", str(folder / "space.toml"),
            "--markers", "mast_frame,middle_guide,inner_guide", "--window", "4", "--workers", "1",
            "--no-progress", "--out", str(folder / out), *extra]
    res = CliRunner().invoke(main, args)
    if expect is not None:
        assert res.exit_code == expect, res.output + (res.stderr or "")
    return json.loads((folder / out / "result.json").read_text()) if expect == 0 else res


@pytest.fixture(scope="module")
def grid_fit(recording):
    folder, _ = recording
    return fit(folder, "grid", "--marker-map", MAP, "--axis", "y", "--method", "grid")


def test_grid_fit_of_a_recording_finds_the_truth_with_the_offset_profiled_by_default(grid_fit):
    r = grid_fit
    assert r["method"] == "grid" and r["grid"]["candidates"] == 9
    assert {n: r["parameters"][n] for n in TRUTH} == TRUTH
    assert r["rms"] == pytest.approx(NOISE, rel=0.15)           # down to the noise
    assert r["fit_offset"] is True                             # on for a recording, not asked for
    assert set(r["offsets"]) == set(NAMES) and all(abs(b) < 0.05 for b in r["offsets"].values())
    assert r["shift"] == 0.0 and r["max_shift"] == 0.0
    for n, (lo, hi) in r["confidence_intervals"].items():
        assert lo <= TRUTH[n] <= hi, n


def test_no_fit_offset_cannot_lower_J(recording, grid_fit):
    """Profiling the offsets minimises J over them: switching it off can only raise J."""
    folder, _ = recording
    r = fit(folder, "plain", "--marker-map", MAP, "--axis", "y", "--method", "grid", "--no-fit-offset")
    assert r["fit_offset"] is False and not r["offsets"]
    assert r["criterion"] > grid_fit["criterion"]


def test_marker_map_and_axis_are_applied(recording, grid_fit):
    """Markers swapped by the map, or the sway read along the wrong axis (capture X, where the
    mast does not move), leave far more than the noise; --axis 90 (degrees from X towards Y) is Y."""
    folder, _ = recording
    swapped = "mast_frame=IG,middle_guide=MG,inner_guide=MF"
    assert fit(folder, "swapped", "--marker-map", swapped, "--axis", "y", "--method", "grid")["rms"] > 5 * NOISE
    along_x = fit(folder, "x", "--marker-map", MAP, "--axis", "x", "--method", "grid", expect=None)
    if along_x.exit_code == 0:
        assert json.loads((folder / "x" / "result.json").read_text())["rms"] > 5 * NOISE
    else:
        assert along_x.exit_code == 2 and "Traceback" not in along_x.output
    angle = fit(folder, "angle", "--marker-map", MAP, "--axis", "90", "--method", "grid")
    assert angle["parameters"] == grid_fit["parameters"]
    assert angle["criterion"] == pytest.approx(grid_fit["criterion"], rel=1e-6)
    missing = fit(folder, "missing", "--axis", "y", "--marker-map", "mast_frame=Mast frame", expect=2)
    assert "'Mast frame'" in missing.stderr and len(missing.stderr.strip().splitlines()) == 1


def test_release_time_and_max_shift(recording, grid_fit):
    """--release-time at the true release gives the detected fit; two frames late, J grows many
    times, and --max-shift 0.1 s finds the two frames back as the time shift."""
    folder, info = recording
    exact = fit(folder, "exact", "--marker-map", MAP, "--axis", "y", "--method", "grid",
                "--release-time", repr(info.release_time))
    assert exact["parameters"] == grid_fit["parameters"]
    assert exact["criterion"] == pytest.approx(grid_fit["criterion"], rel=0.05)
    late = info.release_time + 2 / info.rate
    off = fit(folder, "late", "--marker-map", MAP, "--axis", "y", "--method", "grid", "--release-time", repr(late))
    assert off["criterion"] > 3 * grid_fit["criterion"]
    shifted = fit(folder, "shifted", "--marker-map", MAP, "--axis", "y", "--method", "grid",
                  "--release-time", repr(late), "--max-shift", "0.1")
    assert shifted["max_shift"] == 0.1
    assert abs(shifted["shift"]) == pytest.approx(2 / info.rate, abs=0.25 / info.rate)
    assert {n: shifted["parameters"][n] for n in TRUTH} == TRUTH
    assert shifted["criterion"] == pytest.approx(grid_fit["criterion"], rel=0.1)


def test_global_search_cma_es(recording, grid_fit):
    """--method global: CMA-ES over the box of the space, then least squares: it reaches the truth
    (off the grid's resolution) and a J no worse than the best grid point, within its budget."""
    folder, _ = recording
    r = fit(folder, "global", "--marker-map", MAP, "--axis", "y", "--method", "global", "--max-evals", "60",
            "--seed", "3")
    assert r["method"] == "global" and r["global"]["nfev"] <= 60 + 10
    assert r["parameters"]["kappa2"] == pytest.approx(TRUTH["kappa2"], rel=1e-3)
    assert r["parameters"]["c3"] == pytest.approx(TRUTH["c3"], rel=0.02)
    assert r["criterion"] <= grid_fit["criterion"] * (1 + 1e-6)
    assert r["global"]["criterion"] >= r["criterion"] * (1 - 1e-9)   # the least squares only improves
    for n, (lo, hi) in r["confidence_intervals"].items():      # the same data: intervals as wide
        glo, ghi = grid_fit["confidence_intervals"][n]
        assert np.log(hi / lo) == pytest.approx(np.log(ghi / glo), rel=0.25), n
