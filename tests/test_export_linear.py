"""State-space export: linear vs nonlinear response, eigenvalues vs modes, damping, files, LPV family."""
import json
import subprocess
import sys

import control
import numpy as np
import pytest

from conftest import mast
from mastsway.campaign.maps import FittedPoint, build_map, fixed_values
from mastsway.case import Case
from mastsway.export.driven import DrivenRun, Pull
from mastsway.export.files import read_arrays
from mastsway.export.lpv import linear_family
from mastsway.export.modal import mac
from mastsway.export.response import linear_response
from mastsway.export.statespace import damping_matrix, linear_model, modal_properties
from mastsway.model.loader import load_model
from mastsway.model.parameters import Parameters
from mastsway.model.system import MM
from mastsway.physics import kernel as K
from mastsway.physics.adams import STEP
from mastsway.physics.profiles import Profile
from mastsway.simulation.checkpoint import SwayCheckpoint
from mastsway.simulation.modes import pre_pull_equilibrium
from mastsway.simulation.modes import natural_modes

UNDAMPED = ["c1=0", "c2=0", "c3=0", "c4=0"]
TIGHT = ["solver.atol_angle=1e-12", "solver.atol_slide=1e-9", "solver.atol_rate=1e-11"]




def run(*args):
    return subprocess.run([sys.executable, "-m", "mastsway.cli", *args], capture_output=True, text=True)


@pytest.mark.parametrize("height, load", [(11000.0, 1000.0), (7000.0, 500.0)])
def test_small_pull_response_matches_nonlinear_within_1_percent(height, load):
    """1 % of the test pull (10 N, STEP5 over 1 s): linear model vs the nonlinear mast with
    clearance zero, 6 s, every output (markers mm, angles rad) within 1 % of its peak."""
    system, parameters = mast(TIGHT, height, load)
    lm = linear_model(system, parameters, ["pull"])
    eq = pre_pull_equilibrium(system, parameters)
    pull = Pull(10.0, eq.time + 0.2, eq.time + 1.2)
    nonlinear = DrivenRun(eq.system, parameters, eq.q, eq.time, eq.switches, rtol=1e-7).run(6.0, 1 / 60, pull)
    linear = linear_response(lm.A, lm.B, lm.C, lm.D, [(Profile.step5(pull.t_start, 0.0, pull.t_end, 10.0), 0)],
                             eq.time, nonlinear.time)
    exact = nonlinear.matrix(lm.outputs)
    peak = np.abs(exact).max(axis=0)
    assert peak[lm.outputs.index("inner_guide")] > 0.1           # mm: the pull does move the mast
    assert np.all(np.abs(linear - exact).max(axis=0) < 0.01 * peak)


@pytest.mark.parametrize("c3", [None, 1e6])
def test_small_reach_response_matches_nonlinear_within_1_percent(c3):
    """A 10 mm reach (trapezoid: 50 mm/s, 100 mm/s^2) through the base-acceleration input vs the
    nonlinear mast with that base_x motion (clearance zero), 7 m / 500 kg, 6 s: the markers (mm,
    relative to the carriage) and theta1, theta2 within 1 % of peak.  theta3 is not: with Table
    7.2's c3 = 2.06e11 the joint is nearly locked by damping, and BISTOP's damping ramp makes c
    grow like the penetration squared, so its 8 % swing about theta3_eq changes c3 by ~16 %
    (7 % off).  With a light c3 every output is within 1 %: the input and the stiffness are right."""
    system, parameters = mast(TIGHT + ([f"c3={c3}"] if c3 else []), 7000.0, 500.0)
    lm = linear_model(system, parameters, ["base_x"])
    eq = pre_pull_equilibrium(system, parameters)
    reach = Profile.trapezoid(eq.time + 0.2, 10.0, 50.0, 100.0)
    nonlinear = DrivenRun(eq.system, parameters, eq.q, eq.time, eq.switches, rtol=1e-7).run(
        6.0, 1 / 60, motions={"base_x": reach})
    linear = linear_response(lm.A, lm.B, lm.C, lm.D, [(reach, 2)], eq.time, nonlinear.time)
    exact = nonlinear.matrix(lm.outputs)
    peak = np.abs(exact).max(axis=0)
    error = np.abs(linear - exact).max(axis=0) / peak
    assert peak[lm.outputs.index("inner_guide")] > 1.0           # mm relative to the carriage
    checked = [i for i, o in enumerate(lm.outputs) if c3 or o not in ("theta3", "theta4")]
    assert np.all(error[checked] < 0.01), dict(zip(lm.outputs, error))
    if not c3:
        assert error[lm.outputs.index("theta3")] > 0.02          # the damping nonlinearity, as above


def test_eigenvalues_equal_modes_frequencies():
    """Undamped (c = 0): A's eigenvalues are +-i 2 pi f of every `modes` frequency."""
    system, parameters = mast(UNDAMPED)
    lm = linear_model(system, parameters)
    modes = natural_modes(system, parameters)
    lam = np.linalg.eigvals(lm.A)
    assert np.abs(lam.real).max() < 1e-6 * np.abs(lam).max()
    f = np.sort(lam.imag[lam.imag > 0]) / (2 * np.pi)
    assert f == pytest.approx(modes.frequencies, rel=1e-6)
    assert lm.frequencies == pytest.approx(modes.frequencies, rel=1e-6)
    assert np.all(lm.damping_ratios < 1e-6)


def test_duplex_model_has_its_own_coordinates_and_modes():
    """A Duplex (3 revolute joints): states, outputs and eigenvalues follow the model, not the thesis mast."""
    model = load_model(None, UNDAMPED[:3], mast="duplex-tele-1.6t")
    from mastsway.model.parameters import resolve_parameters
    from mastsway.model.system import build_system
    system = build_system(model, 6000.0, 800.0)
    parameters = resolve_parameters(model, None, 6000.0, 800.0)
    lm = linear_model(system, parameters)
    assert lm.states[:4] == ["theta1", "theta2", "theta3", "s_j3"] and lm.A.shape == (8, 8)
    assert lm.outputs == list(system.markers) + ["theta1", "theta2", "theta3"]
    lam = np.linalg.eigvals(lm.A)
    f = np.sort(lam.imag[lam.imag > 0]) / (2 * np.pi)
    assert f == pytest.approx(natural_modes(system, parameters).frequencies, rel=1e-6)


def test_damping_is_bistop_step_at_the_equilibrium_penetration():
    """C = -df/dq_dot is diagonal on the joints with STEP(|theta_eq|, 0, 0, 1 deg, c_j); and the
    damped model's sway mode is damped (zeta > 0) at a lower frequency than the undamped one."""
    system, parameters = mast()
    eq = pre_pull_equilibrium(system, parameters)
    C = damping_matrix(eq, parameters)
    c = parameters.si()[4:]
    assert eq.system.km.tq_chi == pytest.approx(np.radians(1.0))
    want = np.array([STEP(abs(eq.q[j]), 0.0, 0.0, np.radians(1.0), c[j]) for j in range(4)])
    assert np.diag(C)[:4] == pytest.approx(want, rel=1e-4)
    assert want[2] > 0.1 * c[2]                                  # theta3 = 4.8e-3 rad: 18 % of c3
    off = C - np.diag(np.diag(C))
    assert np.abs(off).max() < 1e-6 * np.abs(C).max()
    lm = linear_model(system, parameters)
    assert 0.002 < lm.damping_ratios[0] < 0.2
    assert lm.frequencies[0] == pytest.approx(natural_modes(system, parameters).frequencies[0], rel=0.05)


def test_linearize_cli_and_files_carry_matrices_names_and_units(tmp_path):
    """The CLI writes .mat; the same model saved as .npz and .json reads back identically."""
    out = tmp_path / "mast.mat"
    proc = run("linearize", "--height", "11000", "--load", "1000", "--params", "table-7.2",
               "--inputs", "pull", "--outputs", "markers", "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    system, parameters = mast()
    lm = linear_model(system, parameters, ["pull"], ["markers"])
    lm.save(tmp_path / "mast.npz")
    lm.save(tmp_path / "mast.json")
    for suffix in (".mat", ".npz", ".json"):
        arrays, meta = read_arrays(tmp_path / f"mast{suffix}")
        for name in "ABCD":
            assert arrays[name] == pytest.approx(getattr(lm, name), rel=1e-9, abs=1e-12), (suffix, name)
        assert meta["inputs"] == ["pull"] and meta["input_units"] == ["N"]
        assert meta["outputs"] == ["mast_frame", "middle_guide", "inner_guide"]
        assert set(meta["output_units"]) == {"mm"}
        assert meta["states"][4] == "s_j4" and meta["state_units"][4] == "mm" and meta["height_mm"] == 11000.0
    assert json.loads(proc.stdout)["frequencies_hz"][0] == pytest.approx(lm.frequencies[0])
    # the state-space object: its DC gain is the static deflection per N of a small pull (clearance zero)
    ss = lm.state_space
    assert ss.input_labels == ["pull"] and ss.output_labels[2] == "inner_guide"
    gain = np.ravel(control.dcgain(ss))
    zero = ["clearance.alpha=0", "clearance.theta_c_j1=0", "clearance.theta_c_j4=0", "pull.magnitude=10"]
    small, _ = mast(zero)
    test = SwayCheckpoint(small)
    pre, pulled = test.equilibria(parameters)
    slides = K.motion_values(test.t_release, small.km, test.switches)
    rows = list(small.markers.values())
    n = small.ndof
    static = (K.point_positions(pulled[:n], slides, small.km)[rows, 0]
              - K.point_positions(pre[:n], slides, small.km)[rows, 0]) / MM / 10.0
    assert gain == pytest.approx(static, rel=2e-3)


@pytest.mark.parametrize("args, words", [
    (["--inputs", "pull,lift"], "--inputs pull,lift: unknown name 'lift'"),
    (["--outputs", "markers,torques"], "--outputs markers,torques: unknown name 'torques'"),
    (["--set", "kappa1=1e7", "--set", "kappa2=1e7"], "unstable"),
    (["--out", "x.csv"], "unknown file type '.csv'"),
])
def test_linearize_bad_input_is_one_line_exit_2(tmp_path, args, words):
    from click.testing import CliRunner

    from mastsway.cli import main
    base = ["linearize", "--height", "11000", "--load", "1000", "--out", str(tmp_path / "m.npz")]
    result = CliRunner().invoke(main, base + args)
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 2 and len(lines) == 1, result.output
    assert lines[0].startswith("mastsway: error:") and words in lines[0]


@pytest.fixture(scope="module")
def table_map(tmp_path_factory):
    """A degree-1 polynomial map through the six Table 7.2 fits."""
    model = load_model()
    points = [FittedPoint(r["height"], r["load"], Parameters(tuple(r["kappa"]), tuple(r["c"])).as_dict())
              for r in model.data["parameters"]["table_7_2"]]
    names = ("kappa1", "kappa2", "kappa3", "c3")
    path = tmp_path_factory.mktemp("map") / "map.json"
    pmap = build_map(points, "polynomial", names, 1, fixed_values(points, names))
    pmap.save(path)
    return pmap, path


def test_lpv_family_modal_form_interpolates_and_tracks_modes(table_map):
    """Grid points are the models linearised there; the modal form is the same system; its
    bilinear interpolation between grid points is within 2 % of the true sway frequency
    (entrywise interpolation of the physical A is not); modes keep order, sign and shape."""
    from mastsway.model.system import build_system
    pmap, _ = table_map
    model = load_model()
    case = Case.from_files(height=9000.0, load=500.0)
    fam = linear_family(case, pmap, [9000.0, 10000.0, 11000.0], [500.0, 750.0, 1000.0])
    A = fam.stacked("A")
    assert A.shape == (3, 3, 10, 10) and not fam.extrapolated.any()
    base = Parameters((1.0,) * 4, (1.0,) * 4)
    direct = linear_model(build_system(model, 10000.0, 1000.0),
                          Parameters.from_dict(pmap.predict(10000.0, 1000.0), base))
    assert A[1, 2] == pytest.approx(direct.A, rel=1e-9, abs=1e-12)
    form = fam.modal[1][2]
    assert np.sort_complex(np.linalg.eigvals(form.A)) == pytest.approx(np.sort_complex(np.linalg.eigvals(direct.A)))
    step = Profile.step5(0.0, 0.0, 0.5, 1.0)
    t = np.linspace(0.0, 3.0, 61)
    assert linear_response(form.A, form.B, form.C, form.D, [(step, 0), (step, 0)], 0.0, t) == pytest.approx(
        linear_response(direct.A, direct.B, direct.C, direct.D, [(step, 0), (step, 0)], 0.0, t), rel=1e-6, abs=1e-9)
    # between grid points
    true = linear_model(build_system(model, 10500.0, 875.0), Parameters.from_dict(pmap.predict(10500.0, 875.0), base))
    assert fam.interpolate(10500.0, 875.0).frequencies[0] == pytest.approx(true.frequencies[0], rel=0.02)
    entrywise = (A[1, 1] + A[2, 1] + A[1, 2] + A[2, 2]) / 4
    assert abs(modal_properties(entrywise)[0][0] / true.frequencies[0] - 1) > 0.05
    # the first mode keeps its reference (top marker, scaled to 1) and its shape from point to point
    assert fam.modal[0][0].reference[0] == 2
    for i, row in enumerate(fam.modal):
        for k, f in enumerate(row):
            assert f.C[2, 0] == pytest.approx(1.0) and f.reference == fam.modal[0][0].reference
            neighbour = row[k - 1] if k else (fam.modal[i - 1][0] if i else f)
            assert mac(neighbour.vectors[:, 0], f.vectors[:, 0]) > 0.95
    freq, zeta = fam.modal_quantities()
    assert np.all(np.diff(freq[:, 0, 0]) < 0) and np.all(zeta[:, :, 0] > 0)
    # a coarse grid (2 m apart): the modes still match one to one, the sway mode stays first
    coarse = linear_family(case, pmap, [9000.0, 11000.0], [750.0])
    true = linear_model(build_system(model, 10000.0, 750.0), Parameters.from_dict(pmap.predict(10000.0, 750.0), base))
    lowest = [row[0].frequencies[0] for row in coarse.models]
    assert coarse.modal_quantities()[0][:, 0, 0] == pytest.approx(lowest, rel=1e-9)
    assert coarse.interpolate(10000.0, 750.0).frequencies[0] == pytest.approx(true.frequencies[0], rel=0.05)


def test_linearize_map_outside_its_range_warns_and_flags(tmp_path, table_map):
    _, path = table_map
    out = tmp_path / "lpv.npz"
    proc = run("linearize", "--map", str(path), "--heights", "11000", "--loads", "0,1000", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "mastsway: warning: extrapolating the map at 1 of 2 grid points" in proc.stderr
    assert "load 0 kg is outside the measured 500-1000 kg" in proc.stderr
    arrays, meta = read_arrays(out)
    assert arrays["extrapolated"].tolist() == [[1.0, 0.0]]
    assert arrays["A"].shape == (1, 2, 10, 10) and arrays["frequencies"][0, 1, 0] > 0
    assert meta["extrapolated_reason"][0][1] is None
