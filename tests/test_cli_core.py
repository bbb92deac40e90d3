"""The core CLI as a user runs it: simulate, static, modes, and bad input."""
import json
import subprocess
import sys

import numpy as np
import pytest


def run(*args, check=True):
    proc = subprocess.run([sys.executable, "-m", "mastsway.cli", *args], capture_output=True, text=True)
    if check and proc.returncode != 0:
        raise AssertionError(proc.stderr)
    return proc


def test_simulate_writes_60hz_csv_and_plot(tmp_path):
    out, png = tmp_path / "sway.csv", tmp_path / "sway.png"
    proc = run("simulate", "--height", "11000", "--load", "1000", "--params", "table-7.2",
               "--out", str(out), "--plot", str(png), "--json")
    summary = json.loads(proc.stdout)
    header = out.read_text().splitlines()[0]
    assert header == "time,mast_frame,middle_guide,inner_guide"
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (601, 4)
    assert np.allclose(np.diff(data[:, 0]), 1 / 60, atol=2e-6) and data[0, 0] == 0.0
    assert png.stat().st_size > 10_000
    mf = summary["markers"]["mast_frame"]
    assert mf["deflection"] == pytest.approx(data[0, 1], abs=1e-3)
    assert 0.1 < mf["frequency"] < 5 and 0 < mf["damping_ratio"] < 0.5
    # the inner guide, highest up, swings furthest
    assert np.abs(data[:, 3]).max() > np.abs(data[:, 2]).max() > np.abs(data[:, 1]).max()


def test_static_and_modes_json():
    st = json.loads(run("static", "--height", "11000", "--load", "1000", "--params", "table-7.2", "--json").stdout)
    assert set(st["markers"]) == {"mast_frame", "middle_guide", "inner_guide"}
    assert all(v["deflection"] > 0 for v in st["markers"].values())      # pulled forward
    assert len(st["joint_angles"]["pre_pull"]) == 4
    assert all(b >= a for a, b in zip(st["joint_angles"]["pre_pull"], st["joint_angles"]["full_pull"]))
    md = json.loads(run("modes", "--height", "11000", "--load", "1000", "--params", "table-7.2", "--json").stdout)
    f = md["frequencies"]
    assert len(f) == 5 and f == sorted(f) and f[0] > 0
    assert len(md["mode_shapes"]) == 5


@pytest.mark.parametrize("args, fragment", [
    (["--height", "12000", "--load", "1000"], "--height 12000: outside this mast's [h_min, h_max]"),
    (["--height", "11000", "--load", "1000", "--set", "kappa1=abc"], "kappa1=abc: not a finite number"),
    (["--height", "9000", "--load", "1000", "--params", "table-7.2"], "no entry for height=9000 mm"),
    (["--height", "11000", "--load", "1000", "--set", "bodies.forks.mass=-1"], "bodies.forks.mass = -1.0"),
    (["--height", "11000", "--load", "1000", "--model", "/nonexistent.toml"], "/nonexistent.toml: cannot read"),
    (["--height", "11000", "--load", "20000", "--set", "kappa1=1e7", "--set", "kappa2=1e7"],
     "no static equilibrium"),
])
def test_bad_input_one_line_exit_2(args, fragment):
    proc = run("static", *args, check=False)
    assert proc.returncode == 2
    assert fragment in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr


def test_scenario_file_sets_the_script(tmp_path):
    scenario = tmp_path / "short.toml"
    steps = ["SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=7, DTOUT=0.016666667", "DEACTIVATE/MOTION, locks",
             "SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=4, DTOUT=0.016666667", "SIMULATE/STATIC",
             "DEACTIVATE/GFORCE, pull", "SIMULATE/DYNAMIC, DURATION=3, DTOUT=0.05"]
    scenario.write_text("[script]\nsteps = [\n" + "".join(f'  "{s}",\n' for s in steps) + "]\n")
    out = tmp_path / "s.csv"
    run("simulate", "--height", "9500", "--load", "500", "--params", "table-7.2", "--out", str(out),
        "--scenario", str(scenario))
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape[0] == 61 and data[-1, 0] == pytest.approx(3.0)
    scenario.write_text('[script]\nsteps = ["SIMULATE/STATIC", "DEACTIVATE/MOTION, wheels"]\n')
    proc = run("simulate", "--height", "9500", "--load", "500", "--out", str(out), "--scenario", str(scenario),
               check=False)
    assert proc.returncode == 2 and "script.steps[1]" in proc.stderr and "unknown MOTION 'wheels'" in proc.stderr
