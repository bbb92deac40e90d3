"""The core CLI as a user runs it: simulate, static, modes, and bad input."""
import json
import subprocess
import sys

import numpy as np
import pytest

from sway_fit import sway_frequency_and_damping


def run(*args, check=True):
    proc = subprocess.run([sys.executable, "-m", "mastsway.cli", *args], capture_output=True, text=True)
    if check and proc.returncode != 0:
        raise AssertionError(proc.stderr)
    return proc


def model_data():
    from mastsway.model.loader import load_model

    return load_model(None, []).data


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
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    window = data[:, 0] <= summary["window_s"] + 1e-9
    for i, m in enumerate(("mast_frame", "middle_guide", "inner_guide"), start=1):
        s = summary["markers"][m]
        assert s["deflection"] == pytest.approx(data[0, i], abs=1e-3)
        f, zeta = sway_frequency_and_damping(data[window, 0], data[window, i])
        assert s["frequency"] == pytest.approx(f, rel=1e-4), m
        assert s["damping_ratio"] == pytest.approx(zeta, rel=1e-3), m
    # the lowest natural frequency (eigenvalues, clearance zero) is the sway's within 1 %
    md = json.loads(run("modes", "--height", "11000", "--load", "1000", "--params", "table-7.2", "--json").stdout)
    assert md["frequencies"][0] == pytest.approx(summary["markers"]["mast_frame"]["frequency"], rel=0.01)
    # the inner guide, highest up, swings furthest
    assert np.abs(data[:, 3]).max() > np.abs(data[:, 2]).max() > np.abs(data[:, 1]).max()


def test_static_and_modes_json():
    """Units: marker heights in mm follow the strokes (the middle guide rises x_m, the inner
    guide 2 x_m), the fork slide is 2 x_f mm, angles are rad and the mast-frame marker's
    deflection (mm) is the j1 rotation (rad) times its height above j1 (mm)."""
    d = model_data()
    lift, j1 = d["lift"], d["joints"]["j1"]["location"]
    height = 11000.0
    x_f = (min(height, lift["h_f"]) - lift["h_min"]) / 2
    x_m = max(0.0, height - lift["h_f"]) / 2
    st = json.loads(run("static", "--height", "11000", "--load", "1000", "--params", "table-7.2", "--json").stdout)
    assert set(st["markers"]) == {"mast_frame", "middle_guide", "inner_guide"}
    assert all(v["deflection"] > 0 for v in st["markers"].values())      # pulled forward
    rise = {"mast_frame": 0.0, "middle_guide": x_m, "inner_guide": 2 * x_m}
    for m, v in st["markers"].items():
        x0, z0 = d["markers"][m][1], d["markers"][m][3]
        assert v["z_pre_pull"] == pytest.approx(z0 + rise[m], abs=2.0), m
        assert abs(v["x_pre_pull"] - x0) < 0.02 * (z0 + rise[m])          # tilted by < 0.02 rad
    assert st["fork_slide"]["pre_pull"] == pytest.approx(2 * x_f, abs=10.0)   # minus the chain's stretch
    pre, full = st["joint_angles"]["pre_pull"], st["joint_angles"]["full_pull"]
    assert len(pre) == 4 and all(b >= a for a, b in zip(pre, full))
    arm = d["markers"]["mast_frame"][3] - j1[2]
    assert st["markers"]["mast_frame"]["deflection"] == pytest.approx((full[0] - pre[0]) * arm, rel=0.01)
    assert st["markers"]["mast_frame"]["x_pre_pull"] - d["markers"]["mast_frame"][1] == \
        pytest.approx(pre[0] * arm, rel=0.01)
    md = json.loads(run("modes", "--height", "11000", "--load", "1000", "--params", "table-7.2", "--json").stdout)
    f = md["frequencies"]
    assert len(f) == len(md["coordinates"]) == len(md["mode_shapes"]) and f == sorted(f) and f[0] > 0
    first = md["mode_shapes"][0]
    assert first["markers"]["inner_guide"] == pytest.approx(1.0)
    # coordinates in rad (and mm) per mm of inner-guide motion: the mast frame moves with j1 alone
    assert first["markers"]["mast_frame"] == pytest.approx(first["coordinates"][0] * arm, rel=0.01)


def test_simulate_full_tensions_and_torques_carry_the_weight(tmp_path):
    """`simulate --full`: at the pre-pull equilibrium (first sample after the second STATIC)
    the free-lift chain carries the forks and the load, (m_forks + m_load) g, and the j1 torque
    balances the gravity moment of every moving body about j1; under the full pull the pull's
    moment is added.  Weights from the model file's masses and gravity (kg, mm/s^2)."""
    d = model_data()
    load = 1000.0
    g = -d["gravity"]["vector"][2] * 1e-3                      # m/s^2
    mass = {b: (load if b == "load" else v["mass"]) for b, v in d["bodies"].items() if not v.get("grounded")}
    full = tmp_path / "full.csv"
    run("simulate", "--height", "11000", "--load", str(load), "--params", "table-7.2",
        "--out", str(tmp_path / "s.csv"), "--full", str(full))
    data = np.genfromtxt(full, delimiter=",", names=True)
    x_j1, z_j1 = d["joints"]["j1"]["location"][0], d["joints"]["j1"]["location"][2]
    statics = [i for i in range(1, data.size) if data["step"][i] != data["step"][i - 1]]
    pre, pulled = data[statics[0]], data[statics[1]]           # 7 s and 11 s
    assert pre["time"] == pytest.approx(7.0) and pulled["time"] == pytest.approx(11.0)
    lifted = (mass["forks"] + mass["load"]) * g
    assert pre["tension_free_lift"] == pytest.approx(lifted, rel=1e-4)
    assert data["tension_free_lift"][0] == pytest.approx(lifted, rel=1e-4)     # forks lowest, mast upright

    def gravity_moment(row):
        """N mm about j1, positive tilting forward; the 1 kg piston from its initial centre."""
        total = 0.0
        for b, m in mass.items():
            x = row[f"{b}_cm_x"] if f"{b}_cm_x" in data.dtype.names else d["bodies"][b]["cm"][0]
            total += m * g * (x - x_j1)
        return total

    assert pre["torque_j1"] == pytest.approx(-gravity_moment(pre), rel=2e-4)
    pull_z = pulled["load_cm_z"] + d["pull"]["point"][2] - d["bodies"]["load"]["cm"][2]
    pull_moment = d["pull"]["magnitude"] * (pull_z - z_j1)
    assert pulled["torque_j1"] == pytest.approx(-(gravity_moment(pulled) + pull_moment), rel=2e-4)


@pytest.mark.parametrize("args, fragment", [
    (["--height", "12000", "--load", "1000"], "--height 12000: outside this mast's [h_min, h_max]"),
    (["--height", "11000", "--load", "1000", "--set", "kappa1=abc"], "kappa1=abc: not a finite number"),
    (["--height", "9000", "--load", "1000", "--params", "table-7.2"], "no entry for height=9000 mm"),
    (["--height", "11000", "--load", "1000", "--set", "bodies.forks.mass=-1"], "bodies.forks.mass = -1.0"),
    (["--height", "11000", "--load", "1000", "--model", "/nonexistent.toml"], "/nonexistent.toml: cannot read"),
    (["--height", "11000", "--load", "20000", "--set", "kappa1=1e7", "--set", "kappa2=1e7"],
     "no static equilibrium"),
    (["--height", "11000", "--load", "inf"], "--load inf: not a finite number"),
    (["--height", "11000", "--load", "1e30"], "no static equilibrium"),
])
def test_bad_input_one_line_exit_2(args, fragment):
    proc = run("static", *args, check=False)
    assert proc.returncode == 2
    # a load above the capacity chart is also a warning line; the error itself is one line
    errors = [line for line in proc.stderr.strip().splitlines() if not line.startswith("mastsway: warning: ")]
    assert len(errors) == 1 and errors[0].startswith("mastsway: error: ") and fragment in errors[0], proc.stderr
    assert "Traceback" not in proc.stderr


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
