"""Hostile inputs to motions, outputs and settings: motions no truck makes, `--out` without a
release, unstable FMU settings, nonsense solver tolerances, evaluation stores behind links.

Every case is cheap (no integration unless stated) and asserts the field and value named.
"""
import numpy as np
import pytest
from cli_helpers import invoke, one_line_error

from mastsway.errors import MastswayInputError
from mastsway.model.loader import load_model
from mastsway.model.system import build_system
from mastsway.scenarios import load_scenario

POINT = ["--height", "11000", "--load", "1000"]




@pytest.fixture(scope="module")
def system():
    return build_system(load_model(), 11000.0, 1000.0)


# ------------------------------------------------------------------ motions no truck makes --
@pytest.mark.parametrize("name, sets, words", [
    # pieces that vanish: a brake from 1e-6 mm/s stops in 1e-10 s (was "motion 0-1e-15 s" with
    # the fork raise's deflection reported as the peak)
    ("brake", ["speed=1e-6", "decel=1e4", "jerk_time=0", "start=0"],
     "base.x.brake: speed 1e-06 mm/s, decel 10000 mm/s^2: the acceleration phase lasts 1e-10 s, less than 0.001 s"),
    ("reach-out", ["travel=1e-6"], "base.x.trapezoid: distance 1e-06 mm, accel 400 mm/s^2: the acceleration "
     "phase lasts 5e-05 s"),
    ("lift-stop", ["rise=-0.0001", "jerk_time=0"], "lift: distance -0.0001 mm, accel 1000 mm/s^2: the acceleration"),
    ("reach-out", ["jerk_time=1e-5"], "base.x.trapezoid.jerk_time = 'jerk_time' = 1e-05: must be 0 (jumps) "
     "or at least 0.001 s"),
    # rates no truck reaches, as written in a motion form's fields
    ("reach-out", ["speed=1e6"], "base.x.trapezoid.speed = 'speed' = 1e+06: more than any truck reaches "
     "(at most 10000 mm/s)"),
    ("reach-out", ["accel=2.1e4"], "base.x.trapezoid.accel = 'accel' = 21000: more than any truck reaches "
     "(at most 20000 mm/s^2)"),
    ("brake", ["decel=1e9"], "base.x.brake.decel = 'decel' = 1e+09: more than any truck"),
    ("lift-stop", ["rise=-1000", "speed=2001"], "lift.speed = 'speed' = 2001: more than any truck reaches "
     "(at most 2000 mm/s)"),
    ("lift-stop", ["rise=-1000", "accel=3e4"], "lift.accel = 'accel' = 30000: more than any truck"),
    # ... and at the largest rate of an expression
    ("brake", ["dive=0.2"], "base.pitch = 'dive * (STEP5(time, start, 0, start + 0.2, 1) - STEP5(time,...: "
     "moves at 1.875 rad/s at 8.1 s, faster than any truck (at most 0.5 rad/s)"),
    ("floor-step", ["speed=1e5"], "base.z = 'STEP5(time, rear, 0, rear + climb, step)': accelerates at "
     "1.282e+06 mm/s^2 at 8.017 s, more than any truck (at most 20000 mm/s^2)"),
])
def test_motions_no_truck_makes_are_one_line(system, name, sets, words):
    with pytest.raises(MastswayInputError) as info:
        load_scenario(name).with_settings(sets).motions(system)
    assert str(info.value).startswith(f"scenario {name}: ") and words in str(info.value), str(info.value)


@pytest.mark.parametrize("name, sets", [
    ("reach-out", ["speed=1e4", "accel=2e4", "jerk_time=0.001"]),       # at the limits
    ("lift-stop", ["rise=-1000", "speed=2000", "accel=2e4"]),
    ("brake", ["dive=0.05"]),                                             # 0.47 rad/s
    ("reach-out", ["travel=4.1e-4", "jerk_time=0"]),                      # accelerates for 1.01 ms
])
def test_motions_at_the_limits_are_accepted(system, name, sets):
    motions = load_scenario(name).with_settings(sets).motions(system)
    start, end = motions.active
    assert end - start >= 2e-3


def test_peak_rates_find_the_largest_rate_and_acceleration():
    from mastsway.physics.profiles import Profile
    from mastsway.scenarios.motions import peak_rates

    (rate, t_rate), (accel, t_accel) = peak_rates(Profile.step5(8.0, 0.0, 9.0, -100.0))
    assert rate == pytest.approx(187.5) and t_rate == pytest.approx(8.5)        # 15/8 dh/w at the middle
    assert accel == pytest.approx(100 * 10 / 3 ** 0.5, rel=2e-3)                  # 5.77 dh/w^2
    assert abs(t_accel - 8.5) == pytest.approx(0.5 / 3 ** 0.5, abs=0.02)
    (rate, t_rate), (accel, t_accel) = peak_rates(Profile.trapezoid(2.0, -600.0, 200.0, 400.0))
    assert (rate, accel, t_accel) == (pytest.approx(200.0), pytest.approx(400.0), 2.0)
    assert peak_rates(Profile.constant(5.0)) == ((0.0, 0.0), (0.0, 0.0))


def test_motion_series_faster_than_a_truck_is_one_line(tmp_path, system):
    (tmp_path / "jolt.csv").write_text("time,x\n0,0\n8,0\n8.01,300\n20,300\n")
    path = tmp_path / "jolt.toml"
    path.write_text('[script]\nsteps = ["SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=20, DTOUT=0.01"]\n'
                    '[base]\nx = { csv = "jolt.csv", column = "x" }\n')
    with pytest.raises(MastswayInputError) as info:
        load_scenario(path).motions(system)
    assert str(info.value).startswith(f"{path}: base.x = {{'csv': 'jolt.csv', 'column': 'x'}}: moves at ")
    assert "faster than any truck (at most 10000 mm/s)" in str(info.value)


def test_a_vanishing_motion_is_refused_on_the_command_line():
    one_line_error(invoke(["simulate", *POINT, "--scenario", "brake", "--set", "scenario.speed=1e-6",
                           "--set", "scenario.decel=1e4", "--set", "scenario.start=0"]),
                   "scenario brake: base.x.brake: speed 1e-06 mm/s", "less than 0.001 s")


# ------------------------------------------------------------------ --out needs a release --
def test_out_of_a_scenario_without_a_release_is_refused_before_it_runs(tmp_path, monkeypatch):
    """reach-out switches the pull off before it acts: its --out was a 'sway after release' from
    7 s holding the reach. Refused, pointing to --trace, before anything is simulated."""
    from mastsway.simulation import simulate

    def no_run(self):
        raise AssertionError("simulated before refusing --out")

    monkeypatch.setattr(simulate.Simulation, "run", no_run)
    out = tmp_path / "sway.csv"
    one_line_error(invoke(["simulate", *POINT, "--scenario", "reach-out", "--out", out]),
                   f"--out {out}: scenario 'reach-out' releases no pull", "use --trace FILE")
    assert not out.exists()


def test_pull_release_is_the_release_of_a_pull_that_acts(system):
    from mastsway.simulation.script import pull_release

    start = float(system.km.pull_prof[0])
    assert start == 7.5
    assert pull_release(load_scenario("sway-test").script(system.model), start) == 11.0
    for name in ("reach-out", "brake", "lift-stop"):           # off at t = 0, before the pull begins
        assert pull_release(load_scenario(name).script(system.model), start) is None
    from mastsway.simulation.script import parse_script

    steps = lambda *s: parse_script(list(s), "t", system.model)
    dyn = "SIMULATE/DYNAMIC, DURATION=4, DTOUT=0.1"
    assert pull_release(steps(dyn, "DEACTIVATE/GFORCE, pull", dyn), start) is None      # at 4 s < 7.5 s
    assert pull_release(steps(dyn, dyn, "DEACTIVATE/GFORCE, pull", dyn), start) == 8.0
    assert pull_release(steps(dyn, "DEACTIVATE/GFORCE, pull", dyn, "ACTIVATE/GFORCE, pull", dyn,
                              "DEACTIVATE/GFORCE, pull", dyn), start) == 12.0        # on again, released again
    assert pull_release(steps(dyn, dyn, "DEACTIVATE/GFORCE, pull", dyn, "DEACTIVATE/GFORCE, pull", dyn),
                        start) == 8.0                                               # released once


def test_out_of_the_sway_test_scenario_is_the_sway_after_its_release(tmp_path):
    out = tmp_path / "sway.csv"
    result = invoke(["simulate", *POINT, "--scenario", "sway-test", "--out", out])
    assert result.exit_code == 0, result.output
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert out.read_text().startswith("time,mast_frame,middle_guide,inner_guide\n")
    assert data[0, 0] == 0.0 and data[-1, 0] == pytest.approx(10.0, abs=1e-6)   # 10 s from the release
    assert 50.0 < data[0, 1] < 80.0                                             # released from the full pull


# ------------------------------------------------------------------ FMU of an unstable mast --
def test_fmu_of_a_mast_without_a_stable_equilibrium_is_one_line(tmp_path):
    pytest.importorskip("pythonfmu")
    out = tmp_path / "mast.fmu"
    one_line_error(invoke(["fmu", *POINT, "--set", "kappa1=1e3", "--out", out]),
                   "built-in mast triplex-hilo-1.6t with --set kappa1=1e3: no FMU: the equilibrium is unstable")
    assert list(tmp_path.iterdir()) == []


def test_fmu_config_checks_the_equilibrium_both_ways():
    from mastsway.errors import NoEquilibriumError
    from mastsway.export.fmu import fmu_config

    config = fmu_config(None, ["kappa1=2e9"], 11000.0, 1000.0, None, None)
    assert config["parameters"]["kappa1"] == 2e9 and config["sets"] == ["kappa1=2e9"]
    with pytest.raises(NoEquilibriumError, match=r"with --set kappa2=1e3: no FMU: the equilibrium is unstable"):
        fmu_config(None, ["kappa2=1e3"], 11000.0, 1000.0, None, None)


# ------------------------------------------------------------------ solver tolerances --
@pytest.mark.parametrize("item, shown", [
    ("solver.atol_angle=0", "built-in mast triplex-hilo-1.6t: solver.atol_angle = 0.0: must be > 0"),
    ("solver.atol_rate=-1e-5", "solver.atol_rate = -1e-05: must be > 0"),
    ("solver.atol_slide=nan", "solver.atol_slide=nan: not a finite number"),
    ("solver.atol_rate=1e9", "solver.atol_rate = 1000000000.0: must be <= 10 rad/s (mm/s for a slide)"),
    ("solver.atol_angle=0.02", "solver.atol_angle = 0.02: must be <= 0.01 rad"),
    ("solver.atol_slide=101", "solver.atol_slide = 101.0: must be <= 100 mm"),
])
def test_nonsense_absolute_tolerances_are_one_line(item, shown):
    with pytest.raises(MastswayInputError) as info:
        load_model(None, [item])
    assert shown in str(info.value), str(info.value)


@pytest.mark.parametrize("item, warned", [
    ("solver.atol_angle=2e-6", "solver.atol_angle = 2e-06 is looser than 1e-06 rad"),
    ("solver.atol_slide=0.5", "solver.atol_slide = 0.5 is looser than 0.1 mm"),
    ("solver.atol_rate=0.01", "solver.atol_rate = 0.01 is looser than 0.001 rad/s"),
])
def test_loose_absolute_tolerances_warn(item, warned):
    with pytest.warns(UserWarning, match=warned.replace("(", r"\(").replace(".", r"\.")):
        model = load_model(None, [item])
    key, value = item.split("=")
    assert model.field(key) == float(value)                   # warned, still used


def test_tolerances_within_the_stated_accuracy_do_not_warn():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_model(None, ["solver.atol_angle=1e-6", "solver.atol_slide=0.1", "solver.atol_rate=1e-3"])
        load_model(None, ["solver.atol_angle=1e-13", "solver.atol_slide=1e-10", "solver.atol_rate=1e-12"])


def test_a_loose_tolerance_is_one_warning_line_on_the_command_line():
    result = invoke(["static", *POINT, "--set", "solver.atol_rate=0.01"])
    assert result.exit_code == 0, result.output
    assert [line for line in result.stderr.splitlines() if "warning" in line] == [
        "mastsway: warning: built-in mast triplex-hilo-1.6t: solver.atol_rate = 0.01 is looser than 0.001 rad/s "
        "(mm/s for a slide): results may miss the accuracy the README states"]


# ------------------------------------------------------------------ evaluation store files --
def _a_store(path):
    from mastsway.identification.store import EvaluationStore

    with EvaluationStore(path) as st:
        st.add_config("cfg", {"height": 11000})
    return path.read_bytes()


def test_a_store_behind_a_link_is_refused_and_its_target_left_alone(tmp_path):
    from mastsway.identification.store import EvaluationStore

    target = tmp_path / "elsewhere" / "ev.sqlite"
    target.parent.mkdir()
    before = _a_store(target)
    link = tmp_path / "ev.sqlite"
    link.symlink_to(target)
    with pytest.raises(MastswayInputError, match=r"^--store .*ev\.sqlite: a symbolic link; an evaluation store "
                                                 r"is opened at its own path only"):
        EvaluationStore(link)
    assert target.read_bytes() == before and sorted(p.name for p in target.parent.iterdir()) == ["ev.sqlite"]
    dangling = tmp_path / "new.sqlite"
    dangling.symlink_to(tmp_path / "nowhere.sqlite")
    with pytest.raises(MastswayInputError, match="a symbolic link"):
        EvaluationStore(dangling)
    assert not (tmp_path / "nowhere.sqlite").exists()
    with EvaluationStore(target) as st:                        # at its own path it opens
        assert st.format == 3


@pytest.mark.parametrize("content, words", [
    (b"time,mast_frame\n0,1\n", "not an evaluation store (not an SQLite file)"),
    ("sqlite", "an SQLite file that is not an evaluation store (no evaluations table)"),
])
def test_an_existing_file_that_is_not_a_store_is_refused_and_left_alone(tmp_path, content, words):
    import sqlite3

    from mastsway.identification.store import EvaluationStore

    path = tmp_path / "results.db"
    if content == "sqlite":
        with sqlite3.connect(path) as con:
            con.execute("CREATE TABLE customers (name TEXT)")
            con.execute("INSERT INTO customers VALUES ('x')")
        con.close()
    else:
        path.write_bytes(content)
    before = path.read_bytes()
    with pytest.raises(MastswayInputError) as info:
        EvaluationStore(path)
    assert str(info.value).startswith(f"--store {path}: ") and words in str(info.value)
    assert path.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["results.db"]


def test_a_store_that_is_no_regular_file_is_refused_and_an_empty_file_is_a_new_store(tmp_path):
    import os

    from mastsway.identification.store import EvaluationStore

    fifo = tmp_path / "ev.fifo"
    os.mkfifo(fifo)
    with pytest.raises(MastswayInputError, match="not a regular file"):
        EvaluationStore(fifo)
    empty = tmp_path / "empty.sqlite"
    empty.write_bytes(b"")
    with EvaluationStore(empty) as st:
        assert st.format == 3 and st.get_many(["k"]) == {}



@pytest.mark.parametrize("command", [
    ["fit", "rec.csv", "--method", "grid"],
    ["sweep", "--parameter", "kappa1"],
    ["sensitivity"],
])
def test_fit_sweep_and_sensitivity_refuse_a_linked_store_before_any_work(tmp_path, monkeypatch, command):
    from mastsway.cli import fit_cmds

    target = tmp_path / "ev.sqlite"
    before = _a_store(target)
    link = tmp_path / "link.sqlite"
    link.symlink_to(target)
    (tmp_path / "rec.csv").write_text("time,mast_frame\n0,1\n0.01,2\n")     # not even read
    monkeypatch.setattr(fit_cmds, "_setup", lambda *a, **k: pytest.fail("worked before refusing the store"))
    monkeypatch.setattr(fit_cmds, "fit_problem", lambda *a, **k: pytest.fail("worked before refusing the store"))
    args = [tmp_path / a if a == "rec.csv" else a for a in command]
    one_line_error(invoke([*args, *POINT, "--store", link, "--out", tmp_path / "out"]),
                   f"--store {link}: a symbolic link")
    assert target.read_bytes() == before
