"""Script steps beyond the default sway test: per-joint locks, ACTIVATE, SFORCE; and an integration
that fails (one line naming the configuration and the reason, a fit that reports it)."""

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import mast
from mastsway.cli import main
from mastsway.identification.batch import SimConfig, evaluate_one
from mastsway.simulation.script import parse_script
from mastsway.simulation.simulate import Simulation

RAISE = ["SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=7.2, DTOUT=0.05"]   # the main motion ends at 7 s
#: tolerances no step can meet: the Rosenbrock step shrinks below its floor at once
IMPOSSIBLE = ["solver.rtol=1e-20", "solver.fit_rtol=1e-20", "solver.atol_angle=1e-300",
              "solver.atol_slide=1e-300", "solver.atol_rate=1e-300"]


def run_steps(steps):
    system, parameters = mast()
    return system, Simulation(system, parameters, parse_script(steps, "test script", system.model)).run()


def block(result, k):
    """Samples of the k-th dynamic block (0-based)."""
    return result.step == np.unique(result.step)[k]


def test_free_lift_sforce_off_and_on_again():
    """DEACTIVATE/SFORCE, free_lift with every rotation locked and the lift at rest: nothing holds
    the forks on their slide, so they fall freely, s4 = s0 + v0 t - g t^2 / 2 with g from the
    model file; ACTIVATE/SFORCE brings the chain's tension back."""
    system, r = run_steps(RAISE + ["DEACTIVATE/SFORCE, free_lift", "SIMULATE/DYNAMIC, DURATION=0.3, DTOUT=0.01",
                                   "ACTIVATE/SFORCE, free_lift", "SIMULATE/DYNAMIC, DURATION=0.5, DTOUT=0.01"])
    g = -system.model.data["gravity"]["vector"][2]               # mm/s^2
    tension = r.chain_tensions["free_lift"]
    assert tension[block(r, 0)].min() > 0
    off, on = block(r, 1), block(r, 2)
    assert np.all(tension[off] == 0.0)
    t = r.time[off] - r.time[off][0]
    a2, _, s0 = np.polyfit(t, r.fork_slide[off], 2)
    assert a2 == pytest.approx(-g / 2, rel=1e-6) and s0 == pytest.approx(r.fork_slide[off][0], abs=1e-6)
    assert np.all(r.joint_angles == 0.0)                         # the locks hold throughout
    assert tension[on][1:].max() > 0                             # caught by the chain again
    assert r.fork_slide[on][-1] > r.fork_slide[off][-1]


def test_one_joint_unlocked_then_locked_again():
    """DEACTIVATE/MOTION, j1 frees j1 alone: the STATIC that follows tilts the mast frame (with
    everything on it, a rigid body now) until the j1 torque balances gravity's moment about j1;
    ACTIVATE/MOTION, j1 holds theta1 where it is while DEACTIVATE/MOTION, j3 frees j3."""
    system, r = run_steps(RAISE[:1] + ["SIMULATE/DYNAMIC, DURATION=7, DTOUT=0.05", "DEACTIVATE/MOTION, j1",
                                       "SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=1, DTOUT=0.05",
                                       "ACTIVATE/MOTION, j1", "DEACTIVATE/MOTION, j3",
                                       "SIMULATE/DYNAMIC, DURATION=1, DTOUT=0.05"])
    theta = r.joint_angles
    assert np.all(theta[block(r, 0)] == 0.0)
    one = block(r, 1)
    assert np.all(theta[one][:, 1:] == 0.0) and np.all(np.abs(theta[one][:, 0]) > 1e-4)
    d = system.model.data
    g = -d["gravity"]["vector"][2] * 1e-3                        # m/s^2
    x_j1 = d["joints"]["j1"]["location"][0]
    first = np.flatnonzero(one)[0]
    moment = 0.0                                                 # N mm about j1, forward positive
    for b, v in d["bodies"].items():
        if v.get("grounded"):
            continue
        mass = system.load if b == "load" else v["mass"]
        x = r.body_positions[b][first, 0] if b in r.body_positions else v["cm"][0]   # piston (1 kg): initial
        moment += mass * g * (x - x_j1)
    assert r.joint_torques[first, 0] == pytest.approx(-moment, rel=2e-4)
    three = block(r, 2)
    assert np.ptp(theta[three][:, 0]) == 0.0 and theta[three][0, 0] == theta[one][-1, 0]
    assert np.all(theta[three][:, [1, 3]] == 0.0) and np.ptp(theta[three][:, 2]) > 1e-4


def test_unknown_chain_in_a_script_is_one_line():
    system, _ = mast()
    with pytest.raises(Exception, match=r"test script: script.steps\[1\] = .*unknown SFORCE 'chain9'"):
        parse_script(["SIMULATE/STATIC", "DEACTIVATE/SFORCE, chain9"], "test script", system.model)


def test_integration_failure_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "s.csv"
    args = ["simulate", "--height", "11000", "--load", "1000", "--out", str(out)]
    res = CliRunner().invoke(main, [*args, *[a for s in IMPOSSIBLE for a in ("--set", s)]])
    assert res.exit_code == 2 and "Traceback" not in res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mastsway: error: integration failed at t=")
    assert lines[0].endswith("height=11000 mm, load=1000 kg: step size too small")
    assert not out.exists()


def test_integration_failure_in_a_fit(tmp_path):
    """A failed simulation is a stored, reported failure of that candidate, not a crash; a fit whose
    every candidate fails stops with one line naming the space and the first reason."""
    config = SimConfig(11000.0, 1000.0, 2.0, None, tuple(IMPOSSIBLE))
    ev = evaluate_one(config, {"kappa1": 4e9, "kappa2": 1.8e9, "kappa3": 2e9, "kappa4": 5e8,
                               "c1": 1.0, "c2": 1.0, "c3": 1e9, "c4": 1.0})
    assert not ev.ok and not ev.transient and ev.trace is None
    assert ev.message.startswith("integration failed at t=") and "height=11000 mm, load=1000 kg" in ev.message
    meas = tmp_path / "m.csv"
    res = CliRunner().invoke(main, ["simulate", "--height", "11000", "--load", "1000", "--out", str(meas)])
    assert res.exit_code == 0, res.output
    space = tmp_path / "space.toml"
    space.write_text("[theta1]\nkappa2 = [1.7e9, 1.9e9]\n")
    res = CliRunner().invoke(main, ["fit", str(meas), "--sway-csv", "--height", "11000", "--load", "1000",
                                    "--space", str(space), "--method", "grid", "--workers", "1", "--no-progress",
                                    "--out", str(tmp_path / "fit"), *[a for s in IMPOSSIBLE for a in ("--set", s)]])
    assert res.exit_code == 2 and "Traceback" not in res.output
    line = res.stderr.strip().splitlines()[-1]
    assert line.startswith(f"mastsway: error: {space}: every one of the 2 candidates failed")
    assert "integration failed" in line and "step size too small" in line
    assert not (tmp_path / "fit" / "result.json").exists()
