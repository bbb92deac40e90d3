"""Sway controller: discrete design against the continuous one, the linear closed loop against
python-control's, the nonlinear closed loop (zero gain, limits, noise), the controller file, bad input."""
import dataclasses
import subprocess
import sys
import tomllib

import control
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from conftest import mast
from mastsway.control.closed_loop import closed_loop, limit_correction
from mastsway.control.controller_file import read_controller
from mastsway.control.design import Weights, correction_dynamics, cost, design, linear_loop, sampled
from mastsway.control.plant import Limits, parse_sensor, plant
from mastsway.control.schedule import design_schedule
from mastsway.errors import MastswayInputError
from mastsway.scenarios import load_scenario, run_scenario


def run(*args):
    return subprocess.run([sys.executable, "-m", "mastsway.cli", *args], capture_output=True, text=True)


@pytest.fixture(scope="module")
def thesis():
    system, parameters = mast()
    return system, parameters


@pytest.fixture(scope="module")
def ctrl(thesis, tmp_path_factory):
    system, parameters = thesis
    path = tmp_path_factory.mktemp("ctrl") / "ctrl.toml"
    design_schedule(system.model, [(system.height, system.load, parameters)], "accel:mast_frame").save(path)
    return read_controller(path)


def _match(a, b):
    """Largest |a_i - b_j| over the best pairing of two pole sets."""
    cost_ = np.abs(a[:, None] - b[None, :])
    i, j = linear_sum_assignment(cost_)
    return float(cost_[i, j].max())


def test_sampled_plant_poles_are_the_continuous_ones_mapped_by_exp_sT(thesis):
    system, parameters = thesis
    p = plant(system, parameters, parse_sensor("accel:mast_frame", system))
    for rate, delay in ((100.0, 0), (100.0, 2), (250.0, 1)):
        Phi, _, _, _ = sampled(p, rate, delay)
        z = np.linalg.eigvals(Phi)
        want = np.concatenate([np.exp(np.linalg.eigvals(p.A) / rate), np.zeros(delay)])   # delay: poles at 0
        assert _match(z, want) < 1e-9


def _continuous_feedback_poles(p, limits, weights):
    n = p.A.shape[0]
    Ac = np.zeros((n + 2, n + 2))
    Ac[:n, :n] = p.A
    Ac[n, n + 1] = 1.0
    Bc = np.vstack([p.B[:, :1], [[0.0], [1.0]]])
    Q, R = cost(p, limits, weights, 0)
    K, _, poles = control.lqr(Ac, Bc, Q, R)
    return np.asarray(poles)


def test_discrete_lqr_poles_converge_to_the_continuous_design_mapped_by_exp_sT(thesis):
    """dlqr on the ZOH plant with the continuous cost: its poles tend to exp(s T) of the continuous
    LQR's poles s as T -> 0 (first order in T), and the sampled correction's are exact."""
    system, parameters = thesis
    p = plant(system, parameters, parse_sensor("deflection:inner_guide", system))
    limits, weights = Limits(), Weights(modes=0, filter_hz=0.0)       # the full model, unfiltered
    s = _continuous_feedback_poles(p, limits, weights)
    errors = []
    for rate in (100.0, 1000.0):
        c = design(p, rate, 0.0, limits, weights)
        errors.append(_match(c.feedback_poles, np.exp(s / rate)))
    assert errors[1] < 2e-3
    assert errors[1] < 0.2 * errors[0]
    Pc, Gc = correction_dynamics(0.01)
    assert np.allclose(Pc, control.c2d(control.ss([[0, 1], [0, 0]], [[0], [1]], np.eye(2), 0), 0.01).A)
    assert np.allclose(Gc, control.c2d(control.ss([[0, 1], [0, 0]], [[0], [1]], np.eye(2), 0), 0.01).B)


def _plant_and_controller(thesis, sensor="accel:mast_frame", delay=0.02, weights=Weights()):
    system, parameters = thesis
    p = plant(system, parameters, parse_sensor(sensor, system))
    return p, design(p, 100.0, delay, weights=weights)


@pytest.mark.parametrize("full", [True, False])
def test_linear_closed_loop_equals_python_controls_interconnection(thesis, full):
    """The loop that :func:`linear_loop` steps by hand against control.interconnect +
    forced_response of the same discrete plant and controller; designed on the full model
    (unfiltered), its poles are those of the LQR and the observer (separation)."""
    p, c = _plant_and_controller(thesis, weights=Weights(modes=0, filter_hz=0.0) if full else Weights())
    T = c.sample_time
    Phi, G, Cm, Dm = sampled(p, c.sample_rate, c.delay_samples)
    n = p.A.shape[0]
    ig = np.zeros((1, Phi.shape[0]))
    ig[0, :n] = p.performance[p.markers.index("inner_guide")]
    P = control.ss(Phi, G[:, :1], np.vstack([Cm, ig]), np.zeros((2, 1)), T, inputs=["a"], outputs=["y", "ig"])
    Kd = control.ss(c.A, c.B, c.C, c.D, T, inputs=["y", "a_cmd", "u_applied"], outputs=["u"])
    add = control.summing_junction(["a_cmd", "u"], "a", dt=T)
    copy = control.ss([], [], [], [[1.0]], T, inputs=["u"], outputs=["u_applied"], name="copy")
    loop = control.interconnect([P, Kd, add, copy], inplist=["a_cmd"], outlist=["ig", "u"])
    t = np.arange(400) * T
    a_cmd = np.where((t > 0.2) & (t < 1.2), 400.0, 0.0) - np.where((t > 2.0) & (t < 3.0), 400.0, 0.0)
    resp = control.forced_response(loop, t, a_cmd)
    X, u, _ = linear_loop(p, c, a_cmd)
    mine = X[:-1, :n] @ p.performance[p.markers.index("inner_guide")]
    assert np.abs(resp.outputs[0] - mine).max() < 1e-9 * np.abs(mine).max()
    assert np.abs(resp.outputs[1] - u).max() < 1e-9 * np.abs(u).max()
    assert np.abs(u).max() > 10.0                     # the loop does act
    poles = np.linalg.eigvals(loop.A)
    assert np.abs(poles).max() < 1.0 + 1e-9           # stable (the correction's integrator damped)
    if not full:
        return
    want = np.concatenate([c.feedback_poles, c.observer_poles])
    # the delay register's repeated poles at 0 are ill-conditioned (a Jordan block): matched loosely
    assert _match(poles, want) < 1e-3
    far = lambda z: np.sort_complex(z[np.abs(z) > 0.1])                       # noqa: E731
    assert far(poles).size == far(want).size and _match(far(poles), far(want)) < 1e-7


def test_closed_loop_damps_the_linear_mast_and_a_zero_gain_does_not(thesis):
    p, c = _plant_and_controller(thesis)
    t = np.arange(1500) * 0.01
    a_cmd = np.where((t > 0.2) & (t < 1.2), 400.0, 0.0)
    ig = p.performance[p.markers.index("inner_guide")]
    n = p.A.shape[0]
    closed = np.abs(linear_loop(p, c, a_cmd)[0][:, :n] @ ig)
    opened = np.abs(linear_loop(p, c.zero(), a_cmd)[0][:, :n] @ ig)
    assert opened[-200:].max() > 50.0                 # open: still swinging after 13 s
    assert closed[-200:].max() < 0.02 * opened[-200:].max()


def test_controller_file_round_trip_and_plain_toml(ctrl, tmp_path):
    path = tmp_path / "c.toml"
    ctrl.save(path)
    again = read_controller(path)
    data = tomllib.loads(path.read_text())             # no mastsway needed to read it
    assert data["format"] == "mastsway-controller" and data["sample_rate_hz"] == 100.0
    assert np.array(data["points"][0]["A"]).shape == ctrl.points[0].A.shape
    for name in "ABCD":
        assert np.array_equal(getattr(again.points[0], name), getattr(ctrl.points[0], name))
    assert again.sensor == ctrl.sensor and again.limits == ctrl.limits and again.fingerprint == ctrl.fingerprint
    text = path.read_text()
    for old, new, field in (("travel_mm = 50.0", "travel_mm = 0.0", "limits.travel_mm"),
                            ("sample_rate_hz = 100.0", "sample_rate_hz = -1.0", "sample_rate_hz"),
                            ('format = "mastsway-controller"', 'format = "x"', "format")):
        bad = tmp_path / "bad.toml"
        bad.write_text(text.replace(old, new))
        with pytest.raises(MastswayInputError, match=field):
            read_controller(bad)


def test_limit_correction_holds_every_limit():
    lim = Limits(accel=100.0, jerk=1000.0, travel=5.0)
    T = 0.01
    assert limit_correction(50.0, 0.0, 0.0, 0.0, T, lim) == pytest.approx(10.0)      # jerk: 1000 * 0.01
    assert limit_correction(-500.0, -95.0, 0.0, 0.0, T, lim) == -100.0               # accel
    assert limit_correction(3.0, 2.0, 0.0, 0.0, T, lim) == 3.0                       # inside: untouched
    # heading for +travel fast: must brake (u below its jerk box's upper end), both signs
    u_up = limit_correction(100.0, 0.0, 4.0, 40.0, T, lim)
    u_down = limit_correction(-100.0, 0.0, -4.0, -40.0, T, lim)
    assert u_up < 0 and u_down > 0 and u_up == pytest.approx(-u_down)


@pytest.fixture(scope="module")
def early():
    """reach-out starting 0.2 s after the closed loop's step begins (short runs)."""
    return load_scenario("reach-out").with_settings(["start=7.2"])


def test_zero_gain_closed_loop_is_the_open_loop_to_the_last_digit(thesis, ctrl, early):
    system, parameters = thesis
    zero = dataclasses.replace(ctrl.points[0], C=np.zeros_like(ctrl.points[0].C))
    zero_run = closed_loop(early, system, parameters, ctrl, point=zero, duration=1.5)
    open_run = closed_loop(early, system, parameters, None, duration=1.5)
    assert np.abs(zero_run.actuator.y).max() > 50.0   # the observer did see the sway
    for m in open_run.result.deflection:
        assert np.array_equal(zero_run.result.deflection[m], open_run.result.deflection[m])
    assert np.abs(open_run.result.deflection["inner_guide"]).max() > 5.0
    summary = zero_run.summary()                       # the --json shape of one loop
    assert set(summary) == {"markers", "actuator"} and set(summary["markers"]) >= {"inner_guide", "load"}
    assert set(summary["markers"]["load"]) == {"peak", "residual", "settling_time"}
    assert summary["markers"]["load"]["settling_time"] is None      # the run ends before the motion does
    assert summary["actuator"] == {"peak_acceleration": 0.0, "peak_jerk": 0.0, "travel": 0.0,
                                   "final_position_error": 0.0}
    # the sampled open loop is the scenario as `simulate` runs it, to the integrator's tolerance
    plain = run_scenario(early, system, parameters)
    t = open_run.result.time
    common = t[(t > 7.0) & (t < 8.5)][::5]
    for m in ("inner_guide", "load"):
        a = np.interp(common, t, open_run.result.deflection[m])
        b = np.interp(common, plain.time, plain.deflection[m])
        assert np.abs(a - b).max() < 0.05


def test_saturation_no_sample_beyond_the_limits(thesis, ctrl, early):
    system, parameters = thesis
    tight = dataclasses.replace(ctrl, limits=Limits(accel=60.0, jerk=600.0, travel=2.0))
    act = closed_loop(early, system, parameters, tight, duration=2.0).actuator
    assert np.abs(act.u_raw).max() > 2 * 60.0          # the controller asked for more
    assert np.abs(act.u).max() <= 60.0 and np.abs(act.u).max() > 0.99 * 60.0
    assert np.abs(act.jerk).max() <= 600.0 * (1 + 1e-9)
    assert act.travel() <= 2.0 and np.abs(act.position).max() > 1.0
    # anti-windup: replaying the file's controller on the recorded samples, fed the *applied*
    # correction, gives the loop's own outputs (fed its unlimited output, it would not)
    pt, d = tight.points[0], tight.delay_samples
    a_cmd = early.motions(system).base_x.evaluate(act.time[:-1])[2]
    y_delayed = np.concatenate([np.zeros(d), act.y])[:act.y.size]
    for fed in (act.u, act.u_raw):
        x, replay = np.zeros(pt.A.shape[0]), []
        for k in range(act.u.size):
            replay.append(float(pt.C[0] @ x))
            x = pt.A @ x + pt.B @ np.array([y_delayed[k], a_cmd[k], fed[k]])
        err = np.abs(np.array(replay) - act.u_raw).max()
        assert (err < 1e-9 * np.abs(act.u_raw).max()) == (fed is act.u), err


def test_same_seed_same_noise_and_its_size(thesis, ctrl):
    """At rest (before the motion) the accelerometer reads only its noise: density sqrt(f_s/2)."""
    system, parameters = thesis
    sc = load_scenario("reach-out")
    zero = dataclasses.replace(ctrl.points[0], C=np.zeros_like(ctrl.points[0].C))
    a = closed_loop(sc, system, parameters, ctrl, point=zero, seed=7, duration=0.8).actuator.y
    b = closed_loop(sc, system, parameters, ctrl, point=zero, seed=7, duration=0.8).actuator.y
    c = closed_loop(sc, system, parameters, ctrl, point=zero, seed=8, duration=0.8).actuator.y
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.std(a) == pytest.approx(ctrl.sensor.noise_std(100.0), rel=0.25)
    quiet = closed_loop(sc, system, parameters, ctrl, point=zero, seed=7, duration=0.8, noise=False).actuator.y
    assert np.abs(quiet).max() < 1e-3


@pytest.mark.parametrize("sensor", ["accel:mast_frame", "deflection:inner_guide", "angle:j3"])
def test_nonlinear_sensor_matches_the_linear_models_sensor(thesis, ctrl, early, sensor):
    """Zero gain, no noise: the sensor samples in the nonlinear loop against the linear plant's
    (sampled) measurement for the same command (held at its samples there): within 10 % of the
    peak over 1.5 s (clearance and the command between samples make the rest)."""
    system, parameters = thesis
    cfile = design_schedule(system.model, [(system.height, system.load, parameters)], sensor)
    zero = dataclasses.replace(cfile.points[0], C=np.zeros_like(cfile.points[0].C))
    run_ = closed_loop(early, system, parameters, cfile, point=zero, duration=1.5, noise=False)
    p = plant(system, parameters, cfile.sensor)
    c = design(p, 100.0, 0.0)
    a_cmd = early.motions(system).base_x.evaluate(run_.actuator.time[:-1])[2]
    _, _, y = linear_loop(p, c.zero(), a_cmd)
    peak = np.abs(y).max()
    assert peak > 0
    assert np.abs(run_.actuator.y - y).max() < 0.10 * peak


def cli(*args):
    """The CLI in this process (click's runner): (exit code, stderr)."""
    from click.testing import CliRunner

    from mastsway.cli import main

    res = CliRunner().invoke(main, list(args))
    return res.exit_code, res.stderr


def test_cli_bad_input_one_line_exit_2(tmp_path):
    out = str(tmp_path / "c.toml")
    base = ["control", "design", "--height", "11000", "--load", "1000", "--params", "table-7.2", "--out", out]
    cases = [(["--sensor", "accel:roof"], "unknown marker (sensor point) 'roof'"),
             (["--sensor", "angle:j9"], "unknown joint 'j9'"),
             (["--rate", "0.9"], "Nyquist rate 2 x 0.468 Hz"),
             (["--travel-limit", "0"], "limits.travel = 0.0"),
             (["--accel-limit", "-1"], "limits.accel = -1.0"),
             (["--modes", "9"], "design.modes = 9: the mast has 4 oscillating modes"),
             (["--filter-hz", "60"], "design.filter_hz = 60: must lie below half the sample rate"),
             (["--washout-hz", "-1"], "--washout-hz = -1.0: must be a number >= 0 Hz"),
             (["--washout-hz", "2"], "--washout-hz = 2: must lie below --filter-hz = 1")]
    for extra, text in cases:
        code, err = cli(*base, *extra)
        assert code == 2, err
        errors = [line for line in err.strip().splitlines() if not line.startswith("mastsway: warning: ")]
        assert len(errors) == 1 and errors[0].startswith("mastsway: error: ") and text in errors[0], err
    assert not (tmp_path / "c.toml").exists()
    proc = run(*base, "--jerk-limit", "0")          # and as a process: one line, no traceback
    errors = [line for line in proc.stderr.strip().splitlines() if not line.startswith("mastsway: warning: ")]
    assert proc.returncode == 2 and errors == ["mastsway: error: limits.jerk = 0.0: must be a number > 0 mm/s^3"]


def test_controller_for_another_mast_is_refused(tmp_path):
    out = tmp_path / "duplex.toml"
    code, err = cli("control", "design", "--mast", "duplex-tele-1.6t", "--height", "5000", "--load", "500",
                    "--out", str(out))
    assert code == 0, err
    code, err = cli("simulate", "--height", "11000", "--load", "1000", "--params", "table-7.2", "--scenario",
                    "reach-out", "--controller", str(out))
    assert code == 2
    assert "designed for mast 'duplex-tele-1.6t', not for 'triplex-hilo-1.6t'" in err
    assert len(err.strip().splitlines()) == 1


DOC = __import__("pathlib").Path(__file__).resolve().parents[1] / "docs" / "control.md"


def _doc_commands():
    import re
    import shlex

    block = re.search(r"```bash\n(.*?)```", DOC.read_text(), re.S).group(1)
    return [shlex.split(line)[1:] for line in block.replace("\\\n", " ").splitlines()
            if line.startswith("mastsway ")]


def test_the_docs_commands_run_and_show_the_targets(tmp_path, monkeypatch):
    """Every command of docs/control.md, as written: the reach-out's inner guide and load settle
    at least 5x sooner closed loop, within the limits, the carriage within 5 mm of its command."""
    import re

    commands = _doc_commands()
    assert [c[:2] for c in commands] == [["control", "design"], ["simulate", "--height"], ["control", "check"],
                                         ["control", "design"], ["control", "design"], ["control", "check"]]
    monkeypatch.chdir(tmp_path)
    from click.testing import CliRunner

    from mastsway.cli import main

    outputs = []
    for args in commands:
        res = CliRunner().invoke(main, args)
        assert res.exit_code == 0, (args, res.stderr, res.exception)
        outputs.append(res.stdout)
    assert (tmp_path / "loops.png").stat().st_size > 10_000
    assert len(read_controller(tmp_path / "scheduled.toml").points) == 2
    rows = {line.split()[0]: line.split() for line in outputs[1].splitlines()[2:6]}
    for channel in ("inner_guide", "load"):
        open_s, closed_s = float(rows[channel][5]), float(rows[channel][6])
        assert closed_s * 5 <= open_s, rows[channel]
    act = re.search(r"peak (\S+) mm/s\^2, jerk (\S+) mm/s\^3, travel (\S+) mm, final position error (\S+) mm",
                    outputs[1]).groups()
    assert float(act[0]) <= 1000 and float(act[1]) <= 20000 and float(act[2]) <= 50 and float(act[3]) <= 5
    assert "worst: h = 11000 mm, load = 1000 kg" in outputs[2] and "UNSTABLE" not in outputs[2]
    assert "63 cases" in outputs[5] and "UNSTABLE" not in outputs[5]                  # the robust design
    ratio = float(re.search(r"nonlinear: .*?, ([\d.]+)x sooner", outputs[5]).group(1))
    assert ratio >= 3.0


def test_check_finds_where_the_nominal_controller_goes_unstable(thesis, ctrl):
    """The 11 m / 1000 kg controller: the sampled linear loop is stable at its point and under
    kappa3 -30 %, unstable on the empty mast (first mode 0.85 Hz instead of 0.47 Hz); the check
    says which case is worst."""
    from mastsway.control.robustness import check_case, parameter_sets, worst
    from mastsway.model.parameters import Parameters

    system, parameters = thesis
    sc = load_scenario("reach-out")
    t = 7.5 + np.arange(0, 40, 0.01)
    a_cmd = sc.motions(system).base_x.evaluate(t)[2]
    sets = dict(parameter_sets(parameters, 0.3))
    assert len(sets) == 21 and sets["kappa3 -30%"].kappa[2] == pytest.approx(0.7 * parameters.kappa[2])
    here = check_case(system, parameters, ctrl, a_cmd, t, 11.7, 10.0, "nominal")
    soft = check_case(system, sets["kappa3 -30%"], ctrl, a_cmd, t, 11.7, 10.0, "kappa3 -30%")
    empty_system, _ = mast(load=0.0, params="table-6.1")
    empty = check_case(empty_system, Parameters.from_dict(parameters.as_dict(), parameters), ctrl, a_cmd, t, 11.7,
                       10.0, "nominal")
    assert here.stable and soft.stable and not empty.stable
    assert here.settling_open is None and here.settling_closed < 3.0       # open: not within 40 s
    assert worst([here, soft, empty]) is empty and worst([here, soft]) in (here, soft)


def test_shaped_command_with_the_controller_in_the_loop(thesis, ctrl, early):
    """A ZVD-shaped reach: the base x command is the shaper's exact sum of shifted commands, the
    rest of the scenario unchanged, and it runs open and closed loop like any scenario."""
    from mastsway.control.feedforward import shaped

    system, parameters = thesis
    sc = shaped(early, system, parameters, "zvd")
    plain, shaped_m = early.motions(system), sc.motions(system)
    t = np.linspace(7.0, 15.0, 801)
    want = sum(a * plain.base_x.evaluate(t - ti)[0] for a, ti in zip(sc.shaper.amplitudes, sc.shaper.times))
    assert np.abs(shaped_m.base_x.evaluate(t)[0] - want).max() < 1e-9 * 600
    assert shaped_m.active[1] == pytest.approx(plain.active[1] + sc.shaper.duration)
    assert sc.shaper.times[-1] == pytest.approx(1 / (0.468 * np.sqrt(1 - 0.0123 ** 2)), rel=0.01)
    run_ = closed_loop(sc, system, parameters, ctrl, duration=1.0)
    assert run_.result.motions.base_x is not None and np.abs(run_.actuator.u).max() > 0


def test_schedule_over_load_from_a_map_and_the_nearest_point(tmp_path):
    """control design --map --heights --loads: one point per grid point with the map's
    parameters; the closed loop takes the point nearest the configuration."""
    from mastsway.campaign.maps import FittedPoint, build_map, fixed_values
    from mastsway.model.loader import load_model
    from mastsway.model.parameters import Parameters

    model = load_model()
    points = [FittedPoint(r["height"], r["load"], Parameters(tuple(r["kappa"]), tuple(r["c"])).as_dict())
              for r in model.data["parameters"]["table_7_2"]]
    names = ("kappa1", "kappa2", "kappa3", "c3")
    pmap = build_map(points, "polynomial", names, 1, fixed_values(points, names))
    pmap.save(tmp_path / "map.json")
    out = tmp_path / "s.toml"
    code, err = cli("control", "design", "--map", str(tmp_path / "map.json"), "--heights", "11000", "--loads", "0,1000",
                    "--out", str(out))
    assert code == 0, err
    ctrl = read_controller(out)
    assert [(p.height, p.load) for p in ctrl.points] == [(11000.0, 0.0), (11000.0, 1000.0)]
    assert ctrl.points[0].parameters["kappa1"] == pytest.approx(pmap.predict(11000.0, 0.0)["kappa1"])
    assert ctrl.points[0].first_mode > 1.5 * ctrl.points[1].first_mode        # the empty mast is stiffer
    assert ctrl.at(11000.0, 300.0) is ctrl.points[0] and ctrl.at(11000.0, 700.0) is ctrl.points[1]
    code, err = cli("control", "design", "--map", str(tmp_path / "map.json"), "--height", "11000", "--load", "0",
                    "--out", str(out))
    assert code == 2 and "--heights and --loads" in err


def test_washout_filter_removes_a_steady_reading():
    """The measurement filter with a washout has zero gain at DC (a static lean fades), the
    low-pass alone passes DC, and both attenuate far above their corners."""
    from mastsway.control.design import measurement_filter

    def gain(F, f, rate=100.0):
        A, B, C, D = F
        z = np.exp(2j * np.pi * f / rate)
        return abs((C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D)[0, 0])

    lp, both = measurement_filter(1.0, 100.0), measurement_filter(1.0, 100.0, 0.05)
    hp = measurement_filter(0.0, 100.0, 0.05)
    assert gain(lp, 0.0) == pytest.approx(1.0) and gain(both, 0.0) < 1e-9 and gain(hp, 0.0) < 1e-9
    assert gain(hp, 5.0) == pytest.approx(1.0, abs=0.01) and gain(both, 0.5) > 0.9
    assert gain(both, 10.0) < 0.02 and measurement_filter(0.0, 100.0) is None


def _fit_result(path, **extra):
    import json

    data = {"parameters": {"kappa1": 4e9, "kappa3": 2e9, "c3": 1e9, "shift": 0.01},
            "confidence_intervals": {"kappa1": [3.6e9, 4.2e9], "kappa3": [1e9, 4e9], "c3": [0.5e9, 1.5e9],
                                     "shift": [0.0, 0.02]},
            "undetermined": ["kappa3"], "height": 11000.0, "load": 1000.0}
    data.update(extra)
    path.write_text(json.dumps(data))
    return path


def test_check_sets_from_a_fits_95_percent_intervals(thesis, tmp_path):
    """A fit's result.json: its determined intervals, as factors of the fitted values, set the
    parameters' ends (kappa1 x0.9..x1.05, c3 x0.5..x1.5); an undetermined one (kappa3) and those
    it did not fit keep +-vary; a broken file is one line naming the field."""
    from mastsway.control.robustness import fit_intervals, parameter_sets

    _, parameters = thesis
    names = list(parameters.as_dict())
    factors = fit_intervals(_fit_result(tmp_path / "result.json"), names)
    assert set(factors) == {"kappa1", "c3"}
    assert factors["kappa1"] == pytest.approx((0.9, 1.05)) and factors["c3"] == pytest.approx((0.5, 1.5))
    sets = dict(parameter_sets(parameters, 0.3, factors))
    assert len(sets) == 21
    assert sets["kappa1 low (95 %)"].kappa[0] == pytest.approx(0.9 * parameters.kappa[0])
    assert sets["kappa1 high (95 %)"].kappa[0] == pytest.approx(1.05 * parameters.kappa[0])
    assert sets["kappa3 -30%"].kappa[2] == pytest.approx(0.7 * parameters.kappa[2])
    both = sets["kappa +, c - (95 % ends)"].as_dict()
    assert both["kappa1"] == pytest.approx(4.2e9) and both["c3"] == pytest.approx(0.5e9)
    assert both["kappa2"] == pytest.approx(1.3 * 1.8e9)
    bad = _fit_result(tmp_path / "bad.json", confidence_intervals={"kappa1": [4.2e9, "x"]})
    with pytest.raises(MastswayInputError, match=r"bad.json: confidence_intervals.kappa1 = \[4200000000.0, 'x'\]"):
        fit_intervals(bad, names)
    with pytest.raises(MastswayInputError, match="no determined interval"):
        fit_intervals(_fit_result(tmp_path / "none.json", confidence_intervals={}), names)


def test_check_runs_the_worst_linear_case_in_the_nonlinear_mast(ctrl, tmp_path):
    """control check --fit --nonlinear 1: the worst linear case runs again in the nonlinear mast
    (limits, noise), and there the controller still settles the reach-out much sooner."""
    import json

    from click.testing import CliRunner

    from mastsway.cli import main

    res = CliRunner().invoke(main, ["control", "check", ctrl.source, "--fit", str(_fit_result(tmp_path / "r.json")),
                                    "--nonlinear", "1", "--json"])
    assert res.exit_code == 0, (res.stderr, res.exception)
    out = json.loads(res.stdout)
    assert out["intervals"]["kappa1"] == pytest.approx([0.9, 1.05])
    assert "kappa1 low (95 %)" in [c["parameters"] for c in out["cases"]]
    [nl] = out["nonlinear"]
    assert nl["parameters"] == out["worst"]["parameters"] and nl["load"] == out["worst"]["load"]
    assert nl["nonlinear"]["ratio"] >= 5 and nl["nonlinear"]["actuator"]["travel"] <= 50
    res = CliRunner().invoke(main, ["control", "check", ctrl.source, "--nonlinear", "-1"])
    assert res.exit_code == 2 and "--nonlinear -1: must be a whole number >= 0" in res.stderr


def test_deflection_sensor_design_is_robust_over_the_load_and_comes_back(thesis):
    """The deflection sensor's defaults (unfiltered, 20 N observer, 0.2 Hz washout), designed at
    11 m / 1000 kg: the sampled linear loop is stable on the empty mast (nominal and kappa +30 %
    with c -30 %), where the accelerometer's is not; after a lift stop from 10 m to 11 m the
    carriage ends within 5 mm of its command (without the washout it leans 10.7 mm off)."""
    from mastsway.control.design import default_weights
    from mastsway.control.robustness import check_case, parameter_sets
    from mastsway.model.parameters import Parameters

    system, parameters = thesis
    w = default_weights("deflection")
    assert (w.filter_hz, w.washout_hz, w.disturbance) == (0.0, 0.2, 20.0)
    assert default_weights("deflection", washout_hz=0.0).washout_hz == 0.0 and default_weights("accel") == Weights()
    ctrl = design_schedule(system.model, [(system.height, system.load, parameters)], "deflection:inner_guide",
                           weights=w)
    sc = load_scenario("reach-out")
    t = 7.5 + np.arange(0, 40, 0.01)
    a_cmd = sc.motions(system).base_x.evaluate(t)[2]
    empty_system, _ = mast(load=0.0, params="table-6.1")
    nominal = Parameters.from_dict(parameters.as_dict(), parameters)
    crossed = dict(parameter_sets(nominal, 0.3))["kappa +, c -30%"]
    for label, par in [("nominal", nominal), ("kappa +, c -30%", crossed)]:
        case = check_case(empty_system, par, ctrl, a_cmd, t, 11.7, 10.0, label)
        assert case.stable and case.settling_closed is not None, case    # open: None = not within the 40 s
        assert case.settling_open is None or case.ratio >= 3.0, case
    from mastsway.model.system import build_system

    lower = build_system(system.model, 10000.0, 1000.0)
    run_ = closed_loop(load_scenario("lift-stop"), lower, parameters, ctrl, seed=0)
    assert run_.actuator.summary()["final_position_error"] <= 5.0
