"""The FMU round trip: built by `mastsway fmu`, driven by FMPy, against mastsway's own simulation."""
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest

from mastsway.export.driven import relative_marker_x
from mastsway.model.loader import load_model
from mastsway.model.parameters import resolve_parameters
from mastsway.model.system import MM, build_system
from mastsway.physics.profiles import Profile
from mastsway.simulation.script import parse_script
from mastsway.simulation.simulate import Simulation

TIGHT = ["solver.atol_angle=1e-12", "solver.atol_slide=1e-9", "solver.atol_rate=1e-11"]
RTOL = 1e-9
DT = 0.01
PULSE = (0.5, 2.5, 1000.0)          # s, s, N: the pull input, a rectangular pulse on the communication grid
STOP = 5.0


def run_fmu(tmp_path, fmu, rows, start_values=None):
    """FMPy in a child process (see fmu_driver.py); rows: (time, pull, base_x_accel)."""
    signals = np.array(rows, dtype=[("time", float), ("pull", float), ("base_x_accel", float)])
    np.save(tmp_path / "in.npy", signals)
    args = [sys.executable, str(Path(__file__).with_name("fmu_driver.py")), str(fmu), str(tmp_path / "in.npy"),
            str(tmp_path / "out.npy"), str(STOP), str(DT), *(f"{k}={v}" for k, v in (start_values or {}).items())]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return np.load(tmp_path / "out.npy")


def reference(height, load, sets, steps, table_load=1000.0, base_x=None):
    """The same scenario as a mastsway script: the raise, the pre-pull STATIC, then the pull switched;
    parameters: Table 7.2 at (height, table_load) with the ``sets``."""
    model = load_model(None, TIGHT + sets + ["pull.profile=STEP5(time, 0, 0, 0.001, F)"])
    system = build_system(model, height, load)
    if base_x is not None:
        system = system.with_motions(base_x=base_x)
    head = ["DEACTIVATE/GFORCE, pull", "SIMULATE/STATIC", f"SIMULATE/DYNAMIC, DURATION=7, DTOUT={DT}",
            "DEACTIVATE/MOTION, locks", "SIMULATE/STATIC"]
    result = Simulation(system, resolve_parameters(model, "table-7.2", height, table_load),
                        parse_script(head + steps, "test", model), rtol=RTOL).run()
    keep = result.time >= 7.0 - 1e-9
    t = result.time[keep] - 7.0
    last = np.r_[np.diff(t) > 1e-9, True]             # block boundaries repeat a time: keep the last
    # markers relative to the reach carriage, from the run's coordinates (positions need no rates)
    states = np.column_stack([result.joint_angles, result.fork_slide * MM, np.zeros((result.time.size, system.ndof))])
    sw = system.initial_switches()
    sw[:system.n_rot] = 0.0                                 # locks released
    rel = relative_marker_x(system, result.time, states, sw, result.parameters.si())
    ref = {m: x[keep][last] - x[keep][last][0] for m, x in rel.items()}
    return t[last], ref, result.joint_angles[keep][last]


@pytest.fixture(scope="module")
def fmu_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmu") / "mast.fmu"
    proc = subprocess.run([sys.executable, "-m", "mastsway.cli", "fmu", "--height", "7000", "--load", "1000",
                           "--params", "table-7.2", *sum((["--set", s] for s in TIGHT), []),
                           "--rtol", str(RTOL), "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return out


def test_fmu_is_fmi2_cosimulation_with_the_promised_variables(fmu_file):
    with zipfile.ZipFile(fmu_file) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
        names = z.namelist()
    assert root.get("fmiVersion") == "2.0" and root.find("CoSimulation") is not None
    var = {v.get("name"): v.get("causality") for v in root.iter("ScalarVariable")}
    assert var["pull"] == var["base_x_accel"] == "input"
    assert all(var[p] == "parameter" for p in ("kappa1", "kappa3", "c3", "c4", "load"))
    assert all(var[o] == "output" for o in ("mast_frame", "middle_guide", "inner_guide", "theta1", "theta4"))
    assert "binaries/linux64/MastswayMast.so" in names and "resources/model.toml" in names


def test_fmu_declares_units_and_initial_unknowns_and_fmpy_validates_it(fmu_file):
    import fmpy.validation

    with zipfile.ZipFile(fmu_file) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    units = {v.get("name"): v.find("Real").get("unit") for v in root.iter("ScalarVariable")}
    assert units["pull"] == "N" and units["base_x_accel"] == "mm/s2" and units["load"] == "kg"
    assert units["kappa1"] == "N.mm/rad" and units["c3"] == "N.mm.s/rad"
    assert units["mast_frame"] == units["base_x"] == "mm" and units["theta1"] == "rad"
    defined = {u.get("name"): u.find("BaseUnit").attrib for u in root.find("UnitDefinitions")}
    assert set(defined) == {u for u in units.values() if u}
    assert defined["mm"] == {"m": "1", "factor": "0.001"} and defined["N.mm.s/rad"]["s"] == "-1"
    variables = list(root.find("ModelVariables"))
    unknown = [variables[int(u.get("index")) - 1].get("name")
               for u in root.find("ModelStructure").find("InitialUnknowns")]
    assert unknown == [v.get("name") for v in variables if v.get("causality") == "output"]
    assert fmpy.validation.validate_fmu(str(fmu_file)) == []


def test_fmu_pull_pulse_agrees_with_mastsway_within_1e_6_of_peak(tmp_path, fmu_file):
    """FMPy drives the FMU (built at 1000 kg) with load = 500 kg and c3 = 5e10 set as FMU parameters
    and a 1000 N pull pulse; mastsway runs the same scenario as a script (pull switched on and off)."""
    t_on, t_off, force = PULSE
    rows = [(0.0, 0.0, 0.0), (t_on, 0.0, 0.0), (t_on, force, 0.0), (t_off, force, 0.0), (t_off, 0.0, 0.0),
            (STOP, 0.0, 0.0)]
    res = run_fmu(tmp_path, fmu_file, rows, {"load": 500.0, "c3": 5e10})
    t, ref, angles = reference(7000.0, 500.0, ["c3=5e10"],
                               [f"SIMULATE/DYNAMIC, DURATION={t_on}, DTOUT={DT}", "ACTIVATE/GFORCE, pull",
                                f"SIMULATE/DYNAMIC, DURATION={t_off - t_on}, DTOUT={DT}", "DEACTIVATE/GFORCE, pull",
                                f"SIMULATE/DYNAMIC, DURATION={STOP - t_off}, DTOUT={DT}"])
    compare(res, t, ref, angles)


def compare(res, t, ref, angles):
    """Every output within 1e-6 of its peak at every communication point."""
    assert res["time"] == pytest.approx(t, abs=1e-9)
    worst = []
    for m in ref:
        peak = np.abs(ref[m]).max()
        assert peak > 5.0                                   # mm: the input swings the mast
        assert np.abs(res[m] - ref[m]).max() < 1e-6 * peak, m
        worst.append(np.abs(res[m] - ref[m]).max() / peak)
    for j in range(4):
        swing = angles[:, j] - angles[0, j]
        assert np.abs(res[f"theta{j + 1}"] - angles[:, j]).max() < 1e-6 * np.abs(swing).max()
        worst.append(np.abs(res[f"theta{j + 1}"] - angles[:, j]).max() / np.abs(swing).max())
    print(f"FMU vs mastsway: worst error {max(worst):.2e} of peak")


def test_fmu_base_acceleration_agrees_with_mastsway_within_1e_6_of_peak(tmp_path, fmu_file):
    """A reach: +-400 mm/s^2 for 0.6 s each (144 mm), held on the communication grid in the FMU; in
    mastsway the base_x motion is the exact double integral (a piecewise quadratic Profile)."""
    from scipy.interpolate import PPoly
    a, t1, t2, t3 = 400.0, 0.5, 1.1, 1.7
    rows = [(0.0, 0.0, 0.0), (t1, 0.0, 0.0), (t1, 0.0, a), (t2, 0.0, a), (t2, 0.0, -a), (t3, 0.0, -a),
            (t3, 0.0, 0.0), (STOP, 0.0, 0.0)]
    res = run_fmu(tmp_path, fmu_file, rows)
    accel = PPoly(np.array([[a, -a]]), 7.0 + np.array([t1, t2, t3]))
    base = Profile.from_ppoly(accel.antiderivative(2))
    assert base.evaluate([20.0])[0][0] == pytest.approx(a * (t2 - t1) ** 2)
    t, ref, angles = reference(7000.0, 1000.0, [], [f"SIMULATE/DYNAMIC, DURATION={STOP}, DTOUT={DT}"], base_x=base)
    assert res["base_x"][-1] == pytest.approx(a * (t2 - t1) ** 2)
    compare(res, t, ref, angles)


@pytest.mark.slow
def test_fmpy_simulate_of_the_fmu_exits_cleanly(tmp_path):
    """The issue's run (`mastsway fmu --height 11000 --load 1000`, `fmpy simulate --stop-time 12`)
    exits 0: the slave resets pythonfmu's Python state before exit (release_runtime_at_exit), so
    pythonfmu's exit-time double reset no longer corrupts the heap (before: exit 134, "corrupted
    double-linked list", in 9 of 20 runs measured; 0 of 20 after).  The handler is checked to be
    registered in the FMPy process, and eight runs of the command line must all exit 0 (with the
    handler not registered, all eight pass by chance about once in 20).  About 12 s."""
    fmu = tmp_path / "mast.fmu"
    built = subprocess.run([sys.executable, "-m", "mastsway.cli", "fmu", "--height", "11000", "--load", "1000",
                            "--params", "table-7.2", "--out", str(fmu)], capture_output=True, text=True)
    assert built.returncode == 0, built.stderr
    probe = ("import fmpy, mastsway.export.fmu as f; fmpy.simulate_fmu(%r, stop_time=1.0); "
             "print('released', len(f._RELEASED))" % str(fmu))
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and "released 1" in proc.stdout, proc.stderr[-2000:]
    for _ in range(8):
        proc = subprocess.run([sys.executable, "-m", "fmpy", "simulate", str(fmu), "--stop-time", "12",
                               "--output-file", str(tmp_path / "out.csv")], capture_output=True, text=True,
                              timeout=300)
        assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])
    assert (tmp_path / "out.csv").read_text().count("\n") > 100
