"""Scenario files, the library, their motions, metrics and CLI (no base-motion kernel needed)."""
import json
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from mastsway.errors import MastswayInputError
from mastsway.model.loader import load_model
from mastsway.model.system import build_system
from mastsway.physics.profiles import Profile
from mastsway.scenarios import library, load_scenario
from mastsway.scenarios.metrics import sway_metrics
from mastsway.scenarios.motions import Motions
from mastsway.scenarios.spec import read_scenario

LIBRARY = ["brake", "floor-slope", "floor-step", "lift-stop", "lower-stop", "reach-in", "reach-out", "sway-test"]


@pytest.fixture(scope="module")
def system_11m():
    return build_system(load_model(), 11000.0, 1000.0)


def run_cli(*args, check=True):
    """The command as a user runs it (a new process)."""
    proc = subprocess.run([sys.executable, "-m", "mastsway.cli", *args], capture_output=True, text=True)
    if check and proc.returncode != 0:
        raise AssertionError(proc.stderr)
    return proc


def invoke(*args, check=True):
    """The command in this process (click's runner): same parser, error handling and exit codes."""
    from click.testing import CliRunner

    from mastsway.cli import main

    res = CliRunner().invoke(main, list(args))
    if check and res.exit_code != 0:
        raise AssertionError(res.stderr or res.output)
    return res


def dense(profile, t0, t1, n=20001):
    t = np.linspace(t0, t1, n)
    return (t, *profile.evaluate(t))


# ------------------------------------------------------------------ library --
def test_library_has_the_issue_scenarios_and_each_leaves_time_for_residual_sway(system_11m):
    assert sorted(library()) == LIBRARY
    low = build_system(load_model(), 9000.0, 1000.0)
    for name in LIBRARY:
        sc = load_scenario(name)
        assert sc.description and sc.name == name
        motions = sc.motions(low)
        steps = sc.script(low.model)
        assert steps[-1].kind == "dynamic"
        span = motions.active
        if name == "sway-test":
            assert span is None and any(s.element == "pull" for s in steps)
        else:
            assert span[0] >= 7.0 and span[1] < sc.duration(low.model) - 10.0, name


def test_reach_out_respects_its_speed_and_acceleration_limits(system_11m):
    sc = load_scenario("reach-out").with_settings(["scenario.speed=250", "scenario.travel=700"])
    x = sc.motions(system_11m).base_x
    t, v, r, a = dense(x, 0.0, 27.0)
    assert v[-1] == pytest.approx(700.0) and v[0] == 0.0
    assert r.max() == pytest.approx(250.0, rel=1e-5) and r.min() >= -1e-5
    assert np.abs(a).max() == pytest.approx(400.0, rel=1e-5)
    # the acceleration ramps in and out over jerk_time (0.2 s): continuous, yet it reaches the limit
    assert np.abs(np.diff(a)).max() < 400.0 * 5 * (t[1] - t[0]) / 0.2
    sharp = load_scenario("reach-out").with_settings(["jerk_time=0"]).motions(system_11m).base_x
    assert np.abs(np.diff(sharp.evaluate(t)[2])).max() == pytest.approx(400.0)
    back = load_scenario("reach-in").motions(system_11m).base_x
    assert back.evaluate(27.0)[0][0] == pytest.approx(-600.0)


def test_brake_travels_at_speed_then_decelerates_to_rest(system_11m):
    sc = load_scenario("brake")
    c = sc.constants(system_11m)
    x = sc.motions(system_11m).base_x
    t, v, r, a = dense(x, 0.01, 26.9)
    assert np.allclose(r[t < c["start"]], 1500.0) and np.allclose(r[t > c["stop"]], 0.0, atol=1e-5)
    assert np.abs(a).max() == pytest.approx(1000.0, rel=1e-5) and r.min() >= -1e-5
    # distance: the sharp braking distance plus speed * jerk_time / 2 (the ramps delay it by half)
    assert x.evaluate(27.0)[0][0] == pytest.approx(1500.0 * 8.0 + 1500.0 ** 2 / (2 * 1000.0) + 1500.0 * 0.1)
    # the derived stop time follows a --set of its inputs
    assert load_scenario("brake").with_settings(["decel=500"]).constants(system_11m)["stop"] == pytest.approx(11.2)


@pytest.mark.parametrize("floor_class, per_m", [("DM1", 1.4), ("DM3", 2.8), ("FM2", 2.1667), ("FM4", 3.3333)])
def test_floor_slope_peaks_at_the_class_elevation_difference_over_the_wheelbase(system_11m, floor_class, per_m):
    sc = load_scenario("floor-slope").with_settings([f"scenario.floor_class={floor_class}"])
    m = sc.motions(system_11m)
    t, pitch, _, _ = dense(m.base_pitch, 0.0, 27.0)
    wheelbase = sc.constants(system_11m)["wheelbase"]
    # front axle up first: the reach carriage tilts back (negative pitch)
    assert -pitch.min() * wheelbase == pytest.approx(per_m * wheelbase / 1000.0, rel=1e-9)
    assert pitch.max() <= 1e-15 and pitch[-1] == pytest.approx(0.0, abs=1e-15)
    assert m.base_z.evaluate(27.0)[0][0] == pytest.approx(per_m * wheelbase / 1000.0)
    assert m.base_pivot == (1300.0 - wheelbase, 0.0)


def test_floor_step_height_comes_from_the_class_and_the_rear_axle_follows(system_11m):
    sc = load_scenario("floor-step")
    assert sc.constants(system_11m)["step"] == 2.0                           # default FM2
    sc = sc.with_settings(["scenario.floor_class=FM4", "scenario.speed=500"])
    m = sc.motions(system_11m)
    t, pitch, _, _ = dense(m.base_pitch, 0.0, 27.0)
    assert -pitch.min() * 1500.0 == pytest.approx(2.4)
    # the rear axle reaches the step wheelbase / speed = 3 s after the front axle
    z_rear_starts = t[np.argmax(m.base_z.evaluate(t)[0] > 1e-9)]
    assert z_rear_starts == pytest.approx(8.0 + 3.0, abs=2e-3)


def test_lift_commands_a_trapezoid_from_the_configuration_height():
    system = build_system(load_model(), 9000.0, 1000.0)
    m = load_scenario("lift-stop").motions(system)
    t, dh, rate, acc = dense(m.lift, 0.0, 27.0)
    assert dh[-1] == pytest.approx(1000.0) and rate.max() == pytest.approx(500.0, rel=1e-6)
    assert np.abs(acc).max() == pytest.approx(1000.0, rel=1e-5)
    assert load_scenario("lower-stop").motions(system).lift.evaluate(27.0)[0][0] == pytest.approx(-1000.0)


@pytest.mark.parametrize("distance", [600.0, 60.0, -250.0])     # trapezoid, triangle, backwards
def test_jerk_limited_moves_keep_distance_speed_and_acceleration_limits(distance):
    from mastsway.scenarios.motions import trapezoid_profile

    sharp = trapezoid_profile(8.0, distance, 200.0, 400.0, 27.0)
    smooth = trapezoid_profile(8.0, distance, 200.0, 400.0, 27.0, jerk_time=0.3)
    t, v, r, a = dense(smooth, 0.0, 27.0, 100001)
    assert v[-1] == pytest.approx(distance, abs=1e-8) and sharp.evaluate(27.0)[0][0] == pytest.approx(distance)
    assert np.abs(r).max() <= 200.0 * (1 + 1e-6) and np.abs(a).max() <= 400.0 * (1 + 1e-5)
    assert t[np.flatnonzero(np.abs(r) > 1e-9)[0]] == pytest.approx(8.0, abs=1e-3)   # starts when commanded
    jerk = np.abs(np.diff(a)).max() / (t[1] - t[0])
    jumps = 2 if abs(distance) < 200.0 ** 2 / 400.0 else 1  # a triangle's apex ramps 2 a at once
    assert 1.8 * jumps * 400.0 / 0.3 < jerk < 1.9 * jumps * 400.0 / 0.3    # STEP5 ramp: peak jerk 1.875 da / tj


# ------------------------------------------------------------- bad input --
@pytest.mark.parametrize("scenario, sets, fragment", [
    ("lift-stop", [], "lift.target = 'height + rise' = 12000: outside the mast's range [0, 11000] mm"),
    ("lower-stop", ["drop=11500"], "lift.target = 'height - drop' = -500: outside the mast's range"),
    ("lift-stop", ["rise=-500", "speed=0"], "lift.speed = 'speed' = 0: must be > 0 mm/s"),
    ("lift-stop", ["rise=-500", "accel=-1"], "lift.accel = 'accel' = -1: must be > 0 mm/s^2"),
    ("reach-out", ["speed=0"], "base.x.trapezoid.speed = 'speed' = 0: must be > 0 mm/s"),
    ("brake", ["decel=-2"], "base.x.brake.decel = 'decel' = -2: must be > 0 mm/s^2"),
    ("reach-out", ["jerk_time=-1"], "base.x.trapezoid.jerk_time = 'jerk_time' = -1: must be >= 0 s"),
])
def test_bad_motion_values_give_one_line_naming_the_field(system_11m, scenario, sets, fragment):
    with pytest.raises(MastswayInputError) as err:
        load_scenario(scenario).with_settings(sets).motions(system_11m)
    assert fragment in str(err.value) and str(err.value).startswith(f"scenario {scenario}: ")


@pytest.mark.parametrize("item, fragment", [
    ("scenario.nonsense=1", "has no parameter or preset 'nonsense' (known: speed, step"),
    ("scenario.speed=fast", "scenario.speed=fast: not a number"),
    ("scenario.floor_class=XX", "unknown floor_class 'XX' (known: DM1, DM2, DM3, FM1, FM2, FM3, FM4)"),
    ("scenario.speed", "expected scenario.NAME=VALUE"),
])
def test_bad_settings(item, fragment):
    with pytest.raises(MastswayInputError) as err:
        load_scenario("floor-step").with_settings([item])
    assert fragment in str(err.value)


def write(path, text):
    path.write_text(text)
    return path


STEPS = '[script]\nsteps = ["DEACTIVATE/GFORCE, pull", "SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=10, DTOUT=0.05"]\n'


@pytest.mark.parametrize("body, fragment", [
    ('[base]\nx = "SQRT(time)"\n', "base.x = 'SQRT(time)': unknown function 'SQRT'"),
    ('[base]\nz = "lift * time"\n', "base.z = 'lift * time': unknown name 'lift'"),
    ('[base]\nx = { csv = "nofile.csv", column = "x" }\n', "nofile.csv: cannot read the CSV file"),
    ('[base]\nx = { spline = {} }\n', "base.x = {'spline': {}}: expected one of"),
    ('[base]\nroll = "0"\n', "unknown field 'base.roll'"),
    ('[base]\nx = { trapezoid = { start = 1, distance = 2, speed = 3 } }\n', "missing field 'base.x.trapezoid.accel'"),
    ('[parameters]\nv = "time * 2"\n[base]\nx = "v"\n', "parameters.v = 'time * 2': must not depend on time"),
    ('[parameters]\ntime = 2\n', "parameters.time: not a usable name"),
    ('[wheels]\nn = 4\n', "unknown section [wheels]"),
    ('[lift]\ntarget = 9000\nspeed = 500\n', "missing field 'lift.accel'"),
])
def test_bad_scenario_files(tmp_path, system_11m, body, fragment):
    path = write(tmp_path / "bad.toml", STEPS + body)
    with pytest.raises(MastswayInputError) as err:
        read_scenario(path).motions(system_11m)
    assert fragment in str(err.value) and "\n" not in str(err.value)


# ------------------------------------------------------------------- CSV --
def test_csv_series_becomes_a_c2_spline_through_the_samples(tmp_path, system_11m):
    t = np.linspace(0.0, 10.0, 41)
    x = 300.0 * np.sin(0.3 * t) ** 2
    np.savetxt(tmp_path / "reach.csv", np.column_stack([t, x, -x]), delimiter=",", header="time,x,other",
               comments="")
    path = write(tmp_path / "s.toml", STEPS + '[base]\nx = { csv = "reach.csv", column = "x" }\n')
    prof = read_scenario(path).motions(system_11m).base_x
    assert np.allclose(prof.evaluate(t[1:-1])[0], x[1:-1], atol=1e-9)
    knots, eps = t[1:-1], 1e-7                      # C2: the acceleration is continuous at the knots
    jump = prof.evaluate(knots + eps)[2] - prof.evaluate(knots - eps)[2]
    assert np.abs(jump).max() < 1e-3 < np.abs(prof.evaluate(knots)[2]).max()


@pytest.mark.parametrize("csv, fragment", [
    ("t,x\n0,1\n1,2\n", "no column 'time' (columns: t, x)"),
    ("time,y\n0,1\n1,2\n", "no column 'x'"),
    ("time,x\n0,1\n2,2\n1,3\n", "column time: not strictly increasing at row 4 (1 s after 2 s)"),
    ("time,x\n0,1\n1,abc\n", "row 3: column x = 'abc': not a number"),
])
def test_bad_csv_series_name_file_and_column(tmp_path, system_11m, csv, fragment):
    write(tmp_path / "m.csv", csv)
    path = write(tmp_path / "s.toml", STEPS + '[base]\nx = { csv = "m.csv", column = "x" }\n')
    with pytest.raises(MastswayInputError) as err:
        read_scenario(path).motions(system_11m)
    msg = str(err.value)
    assert msg.startswith(str(tmp_path / "m.csv")) and fragment in msg and "base.x" in msg


# --------------------------------------------------------- frames, metrics --
def test_to_carriage_undoes_the_base_pose():
    """A point fixed to the reach carriage keeps its model coordinates whatever the base does."""
    m = Motions(Profile.step5(0, 0, 1, 600.0), Profile.step5(0, 0, 1, 40.0), Profile.step5(0, 0, 1, 0.05),
                base_pivot=(-200.0, 0.0))
    p = np.array([[926.0, 440.0], [891.0, 4450.0]])
    t = np.array([0.5, 2.0])
    bx, bz, phi = m.base_pose(t)
    c, s = np.cos(phi), np.sin(phi)
    d = p - np.array([-200.0, 0.0])
    glob = np.column_stack([-200.0 + bx + c * d[:, 0] + s * d[:, 1], bz - s * d[:, 0] + c * d[:, 1]])
    assert np.allclose(m.to_carriage(t, glob), p, atol=1e-9)
    # a positive pitch tilts the top forward (+x), like the joint angles
    assert glob[1, 0] - bx[1] > p[1, 0]


def test_metrics_of_a_damped_residual_sway():
    t = np.arange(0.0, 30.0, 1 / 60)
    t_end = 10.0
    tau = np.clip(t - t_end, 0.0, None)
    f, zeta = 0.8, 0.03
    wn = 2 * np.pi * f / np.sqrt(1 - zeta ** 2)
    x = np.where(t < t_end, 60.0 * t / t_end, 20.0 + 40.0 * np.exp(-zeta * wn * tau) * np.cos(2 * np.pi * f * tau))
    m = sway_metrics("inner_guide", t, x, 5.0, t_end, band=10.0)
    assert m.oscillation and m.frequency == pytest.approx(f, rel=1e-3) and m.damping_ratio == pytest.approx(zeta, rel=1e-2)
    assert m.peak_deflection == pytest.approx(60.0, abs=0.1) and m.rest_value == pytest.approx(20.0, abs=0.01)
    assert m.residual_amplitude == pytest.approx(40.0, abs=0.05)
    settle = np.log(40.0 / 10.0) / (zeta * wn)          # envelope reaches the band
    assert settle - 1 / f < m.settling_time <= settle + 1e-9


def test_metrics_say_no_oscillation_for_a_creeping_trace():
    t = np.arange(0.0, 20.0, 1 / 60)
    x = 5.0 * (1 - np.exp(-np.clip(t - 10, 0, None) / 2.0))
    m = sway_metrics("mast_frame", t, x, 8.0, 10.0)
    assert not m.oscillation and m.frequency is None and m.damping_ratio is None
    assert m.describe() == "no oscillation" and m.settling_time == 0.0
    late = sway_metrics("mast_frame", t, x, 8.0, 19.9)
    assert late.residual_amplitude is None and "ends before the motion" in late.note


# -------------------------------------------------------------------- CLI --
def test_scenarios_command_lists_the_library_and_shows_a_copyable_file():
    items = json.loads(invoke("scenarios", "--json").stdout)
    assert [i["name"] for i in items] == LIBRARY
    floor = next(i for i in items if i["name"] == "floor-slope")
    assert set(floor["presets"]["floor_class"]["options"]) == {"DM1", "DM2", "DM3", "FM1", "FM2", "FM3", "FM4"}
    text = invoke("scenarios", "--show", "reach-out").stdout
    assert tomllib.loads(text) == tomllib.loads(library()["reach-out"].read_text())
    plain = invoke("scenarios").stdout
    assert all(name in plain for name in LIBRARY)


def test_simulate_sway_test_scenario_writes_a_trace_and_metrics(tmp_path):
    trace = tmp_path / "trace.csv"
    proc = run_cli("simulate", "--height", "11000", "--load", "1000", "--params", "table-7.2",
                   "--scenario", "sway-test", "--trace", str(trace), "--json")
    summary = json.loads(proc.stdout)
    header = trace.read_text().splitlines()[0]
    assert header == "time,mast_frame,middle_guide,inner_guide"
    data = np.loadtxt(trace, delimiter=",", skiprows=1)
    assert data[0, 0] == 0.0 and data[-1, 0] == pytest.approx(21.0) and np.all(np.diff(data[:, 0]) > 0)
    assert data.shape[0] == 21 * 60 + 1
    # absolute x relative to the (grounded) reach carriage: the model x of the markers before the raise
    assert data[0, 1:].tolist() == pytest.approx([891.0, 917.0, 891.0])
    mf = summary["metrics"]["mast_frame"]
    assert summary["motion_start"] == pytest.approx(7.0) and summary["motion_end"] == pytest.approx(11.0)
    assert mf["oscillation"] and 0.3 < mf["frequency"] < 0.7 and 0 < mf["damping_ratio"] < 0.2
    # the peak (pull) deflection is the largest at the top, as in the classic sway CSV
    peaks = [summary["metrics"][m]["peak_deflection"] for m in ("mast_frame", "middle_guide", "inner_guide")]
    assert 0 < peaks[0] < peaks[1] < peaks[2]


def test_simulate_scenario_bad_input_is_one_line_exit_2(tmp_path):
    bad = write(tmp_path / "bad.toml", STEPS + '[base]\nx = "COS(time)"\n')
    for args, fragment in ((["--scenario", str(bad)], "base.x = 'COS(time)': unknown function 'COS'"),
                           (["--scenario", "no-such"], "--scenario no-such: neither a library scenario"),
                           (["--scenario", "lift-stop", "--set", "scenario.speed=-5"], "lift.target"),
                           (["--scenario", "reach-out", "--set", "scenario.accel=0"],
                            "base.x.trapezoid.accel = 'accel' = 0: must be > 0"),
                           (["--scenario", "brake", "--animate", str(tmp_path / "a.mp4")], "expected a .gif"),
                           (["--scenario", "brake", "--band", "0"], "--band 0: must be > 0 mm"),
                           (["--trace", str(tmp_path / "t.csv")], "need --scenario")):
        res = invoke("simulate", "--height", "11000", "--load", "1000", *args, check=False)
        assert res.exit_code == 2, res.output
        assert fragment in res.stderr and len(res.stderr.strip().splitlines()) == 1
        assert res.stderr.startswith("mastsway: error: ")


# ---------------------------------------------------------------- figures --
@pytest.fixture(scope="module")
def sway_test_result():
    from mastsway.model.parameters import resolve_parameters
    from mastsway.scenarios import run_scenario

    model = load_model()
    return run_scenario(load_scenario("sway-test"), build_system(model, 11000.0, 1000.0),
                        resolve_parameters(model, "table-7.2", 11000.0, 1000.0))


def test_side_view_draws_the_markers_where_they_are_and_exaggerates_only_deflection(sway_test_result):
    from mastsway.scenarios.plots import side_view_lines

    res = sway_test_result
    k = int(np.searchsorted(res.time, 10.5))
    true = side_view_lines(res, k, 1.0)
    for body in ("mast_frame", "middle_guide", "inner_guide"):
        assert np.allclose(true[body][-1], res.absolute[body][k], atol=1e-6)     # the line ends at the marker
    big = side_view_lines(res, k, 10.0)
    x0 = res.relative["inner_guide"][res.reference_index, 0]       # at the start of the motion
    assert res.time[res.reference_index] == pytest.approx(7.0)
    assert big["inner_guide"][-1, 0] - x0 == pytest.approx(10 * (res.absolute["inner_guide"][k, 0] - x0))
    assert big["inner_guide"][-1, 1] == pytest.approx(res.absolute["inner_guide"][k, 1])


def test_plot_and_animation_are_written(tmp_path, sway_test_result):
    from PIL import Image

    from mastsway.scenarios.plots import animate_scenario, plot_scenario

    plot_scenario(sway_test_result, tmp_path / "p.png")
    assert Image.open(tmp_path / "p.png").size[0] > 800
    factor = animate_scenario(sway_test_result, tmp_path / "a.gif", max_frames=6)
    gif = Image.open(tmp_path / "a.gif")
    # the 107 mm peak drawn as 2.1 m beside a 12 m mast: between 12 % and 30 % of the height
    assert 4 <= gif.n_frames <= 7 and factor == 20.0
    peak = max(abs(m.peak_deflection) for m in sway_test_result.metrics.values())
    top = max(float(v[:, 1].max()) for v in sway_test_result.absolute.values())
    assert 0.12 * top < factor * peak <= 0.3 * top
    assert gif.size[0] >= 500 and gif.size[1] >= 600
