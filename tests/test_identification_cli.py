"""``mastsway fit``: killed and resumed runs, and one-line errors for bad input."""
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner

from mastsway.cli import main
from mastsway.identification.batch import SimConfig, evaluate_one
from mastsway.model.parameters import resolve_parameters
from mastsway.trace import SwayTrace

H, M = 11000.0, 1000.0
SETS = ["--set", "solver.rtol=1e-4"]
SPACE = """fixed = { c1 = 1.0, c2 = 1.0 }
[theta1]
kappa1 = [3.8e9, 4.2e9, 4.6e9]
kappa2 = "1.5e9:2e8:1.9e9"
kappa3 = [1.8e9, 2.4e9]
c3 = [5e8, 2e9]
"""


@pytest.fixture(scope="module")
def measurement(tmp_path_factory):
    """A noisy simulated sway trace as a sway CSV (time s since release, mm)."""
    folder = tmp_path_factory.mktemp("fitcli")
    config = SimConfig(H, M, 3.2, None, ("solver.rtol=1e-4",))
    base = resolve_parameters(config.model(), None, H, M).as_dict()
    truth = {**base, "c1": 1.0, "c2": 1.0, "kappa1": 4.2e9, "kappa2": 1.75e9,
             "kappa3": 2.1e9, "c3": 1e9}
    sim = evaluate_one(config, truth).trace
    rng = np.random.default_rng(11)
    SwayTrace(sim.time, {m: v + rng.normal(0, 0.1, v.size) for m, v in sim.deflection.items()}
              ).to_csv(folder / "meas.csv")
    (folder / "space.toml").write_text(SPACE)
    return folder


def _fit_args(folder, out):
    return ["fit", str(folder / "meas.csv"), "--sway-csv", "--height", str(H), "--load", str(M),
            *SETS, "--space", str(folder / "space.toml"), "--window", "3",
            "--markers", "mast_frame,middle_guide,inner_guide", "--workers", "2",
            "--no-progress", "--out", str(out)]


def _command(args):
    return [sys.executable, "-c", "from mastsway.cli import main; main()", *args]


def _rows(db) -> int:
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as con:
            return con.execute("SELECT COUNT(*) FROM evaluations").fetchone()[0]
    except sqlite3.OperationalError:   # created but no table yet
        return 0


@pytest.mark.slow
def test_killed_fit_resumes_to_the_uninterrupted_result(measurement):
    killed_out, full_out = measurement / "killed", measurement / "full"
    db = killed_out / "evaluations.sqlite"
    proc = subprocess.Popen(_command(_fit_args(measurement, killed_out)), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while _rows(db) < 5 and proc.poll() is None and time.time() < deadline:
        time.sleep(0.005)
    os.killpg(proc.pid, signal.SIGKILL)        # the fit and its worker processes
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the fit ended before it could be killed"
    stored = _rows(db)
    assert stored >= 5 and not (killed_out / "result.json").exists()

    resumed = subprocess.run(_command(_fit_args(measurement, killed_out)), capture_output=True,
                             text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    full = subprocess.run(_command(_fit_args(measurement, full_out)), capture_output=True,
                          text=True, timeout=300)
    assert full.returncode == 0, full.stderr
    a = json.loads((killed_out / "result.json").read_text())
    b = json.loads((full_out / "result.json").read_text())
    assert a["parameters"] == b["parameters"] and a["criterion"] == b["criterion"]
    assert a["confidence_intervals"] == b["confidence_intervals"]
    # the result's sway is checked against an rtol 1e-8 integration: as accurate as calibrated,
    # and with 0.1 mm of noise it moves no estimate by a fifth of its interval's half-width
    assert a["integration"]["holds"] and 0.0 < a["integration"]["error_mm"] <= 0.02
    assert 0 < len(a["integration"]["bias_share_of_interval"]) and \
        max(a["integration"]["bias_share_of_interval"].values()) < 0.2
    assert a["evaluations"] == b["evaluations"] == b["computed"] > stored
    # nothing computed twice: what the first run stored was read back, the rest computed once
    assert a["stored_before"] == stored and a["cached"] == stored
    assert a["computed"] == a["evaluations"] - stored
    assert _rows(db) == a["evaluations"] == _rows(full_out / "evaluations.sqlite")
    assert (killed_out / "fit.png").stat().st_size > 10_000

    # a bad rerun into the same folder fails in one line and loses nothing
    bad = CliRunner().invoke(main, _fit_args(measurement, killed_out)[:-2] + [
        "--window", "30", "--out", str(killed_out)])
    assert bad.exit_code == 2 and "shorter than the 30 s window" in bad.stderr
    assert _rows(db) == a["evaluations"]


def _error(args) -> str:
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr
    return lines[0]


def test_bad_input_gives_one_line_errors(measurement, tmp_path):
    meas = str(measurement / "meas.csv")
    args = ["fit", meas, "--sway-csv", "--height", str(H), "--load", str(M), *SETS,
            "--window", "3", "--out", str(tmp_path / "o")]
    (tmp_path / "unknown.toml").write_text('[theta1]\nkappa1 = [1e9, 2e9]\nkapa2 = [1e9]\n')
    assert "unknown parameter 'kapa2'" in _error(args + ["--space", str(tmp_path / "unknown.toml")])
    (tmp_path / "rev.toml").write_text('[theta1]\nkappa1 = "5e9:1e8:4e9"\n')
    assert "empty" in _error(args + ["--space", str(tmp_path / "rev.toml")])
    err = _error(["fit", meas, "--sway-csv", "--height", str(H), "--load", "500", *SETS,
                  "--window", "3", "--out", str(tmp_path / "o"), "--space", "table-7.1"])
    assert "theta1.kappa1" in err and "empty" in err
    (tmp_path / "big.toml").write_text('[theta1]\n' + "".join(
        f'{n} = "1:1:1000"\n' for n in ("kappa1", "kappa2", "kappa3", "c3")))
    assert "1,000,000,000,000 candidates" in _error(args + ["--space", str(tmp_path / "big.toml")])
    assert "shorter than the 6 s window" in _error(args + ["--space", str(measurement / "space.toml"),
                                                           "--window", "6"])
    only = tmp_path / "ig.csv"
    only.write_text("time,inner_guide\n" + "".join(f"{k / 60:.6f},{np.sin(k / 9):.4f}\n"
                                                   for k in range(400)))
    err = _error(["fit", str(only), "--sway-csv", "--height", str(H), "--load", str(M), *SETS,
                  "--space", str(measurement / "space.toml"), "--out", str(tmp_path / "o")])
    assert "no marker in common" in err
    err = _error(args + ["--space", str(measurement / "space.toml"), "--markers", "top"])
    assert "not a model marker" in err
    assert not (tmp_path / "o" / "evaluations.sqlite").exists()


@pytest.fixture(scope="module")
def ringing(tmp_path_factory):
    """An exact (rtol 1e-8, noise-free) sway CSV where the fit tolerance calibrated at the middle
    of Table 7.1's space does not hold: next to no damping in a stiff joint 3 (kappa3 3.5e9,
    c3 3e6 N mm s/rad, near a corner), a lightly damped fast mode rings through the whole
    window and the calibrated Rosenbrock (rtol 3.16e-2) is ~0.04 mm off."""
    folder = tmp_path_factory.mktemp("ringing")
    tight = SimConfig(H, M, 6.0, None, ("solver.fit_rtol=1e-8", "solver.fit_method=rosenbrock"))
    truth = {**resolve_parameters(tight.model(), "table-7.2", H, M).as_dict(), "kappa3": 3.5e9, "c3": 3e6}
    evaluate_one(tight, truth).trace.to_csv(folder / "sway.csv")
    (folder / "space.toml").write_text("[theta1]\nkappa3 = [1.5e9, 3.5e9]\nc3 = [3e6, 1e9, 2e9]\n")
    return folder


def _ringing_fit(folder, out, *extra):
    result = CliRunner().invoke(main, ["fit", str(folder / "sway.csv"), "--sway-csv", "--height", str(H),
                                       "--load", str(M), "--params", "table-7.2", "--workers", "1",
                                       "--no-progress", "--out", str(out), *extra])
    assert result.exit_code == 0, result.output
    return result, json.loads((out / "result.json").read_text())


def test_a_refined_fit_whose_integration_does_not_hold_is_refined_again_at_a_recalibrated_tolerance(
        ringing, tmp_path):
    """The fit checks the sway at its result against an rtol 1e-8 integration; beyond
    fit_accuracy it calibrates the tolerance again there and refines once more from that
    result: the check then holds, and J (which carried the integration error) falls."""
    result, data = _ringing_fit(ringing, tmp_path / "a", "--method", "refine")
    check = data["integration"]
    first = check["recalibrated"]
    assert first["error_mm"] > check["fit_accuracy_mm"] == 0.02
    assert first["refit_rtol"] < first["fit_rtol"] == pytest.approx(10 ** -1.5)
    assert check["holds"] and check["error_mm"] <= 0.02 and check["suggested_sets"] is None
    assert data["criterion"] < 0.5 * first["criterion"]
    assert f"fit_rtol={first['refit_rtol']!r}" in data["config"]["sets"][-1]   # what it simulated with
    assert "recalibrated there" in result.stdout and "beyond fit_accuracy" not in result.stderr
    # exact data have next to no noise, so the intervals are tiny and even 0.017 mm of integration
    # error moves c3 by more than its interval: said, with the share
    shares = check["bias_share_of_interval"]
    assert shares["c3"] > 1.0 and f"c3 by {shares['c3']:.2g} times" in result.stderr
    # the recorded error is the distance of the result's sway from a tight integration
    sim = evaluate_one(SimConfig(H, M, 6.0, None, tuple(data["config"]["sets"])), data["parameters"]).trace
    tight = evaluate_one(SimConfig(H, M, 6.0, None, ("solver.fit_rtol=1e-8", "solver.fit_method=rosenbrock")),
                         data["parameters"]).trace
    assert check["error_mm"] == pytest.approx(sim.distance(tight), rel=1e-3)


def test_a_grid_whose_integration_does_not_hold_is_run_again_at_a_tolerance_calibrated_at_its_best(
        ringing, tmp_path):
    """A grid alone whose best candidate's sway is beyond fit_accuracy is run again at the
    tolerance calibrated there: the check then holds, and the result is the one a grid run with
    those settings from the start gives."""
    grid = ("--method", "grid", "--space", str(ringing / "space.toml"))
    result, data = _ringing_fit(ringing, tmp_path / "a", *grid)
    check = data["integration"]
    first = check["recalibrated"]
    assert first["redone"] == "grid" and first["error_mm"] > 0.02 and first["refit_rtol"] < first["fit_rtol"]
    assert check["holds"] and check["error_mm"] <= 0.02 and check["suggested_sets"] is None
    assert "and the grid run again" in result.stdout and "beyond fit_accuracy" not in result.stderr
    sets = data["config"]["sets"][-2:]          # the integrator and tolerance it ran again with
    assert sets == [f"solver.fit_method={first['sets'][-2].split('=')[1]}", f"solver.fit_rtol={first['refit_rtol']!r}"]
    _, direct = _ringing_fit(ringing, tmp_path / "b", *grid, *[a for s in sets for a in ("--set", s)])
    assert direct["integration"]["recalibrated"] is None and direct["integration"]["holds"]
    assert direct["parameters"] == data["parameters"] and direct["criterion"] == data["criterion"]


def test_a_result_that_does_not_hold_warns_with_the_settings_calibrated_at_it(ringing):
    """What a fit says when even its redone result does not hold: one line naming the error and
    the --set strings calibrated at the result, which bound it there."""
    import re

    from mastsway.identification.criterion import Criterion
    from mastsway.identification.measurement import load_measurement
    from mastsway.identification.problem import FitSetup

    setup = FitSetup.create(H, M, criterion=Criterion.from_options(None, 6.0), params="table-7.2",
                            space=ringing / "space.toml")
    problem = setup.bind(load_measurement(ringing / "sway.csv", sway_csv=True)).calibrate()
    with problem.evaluator(workers=1) as ev:
        first = problem.fit(ev, "grid")            # the fit alone: no redo
    assert not first.integration_holds and first.integration_error > 0.02
    warned = problem.with_suggestion(first)
    line = warned.accuracy_warning()
    assert f"{first.integration_error:.3g} mm" in line and "at the middle of the space" in line
    suggested = re.findall(r"--set (solver\.fit_\w+=\S+)", line)
    assert suggested == warned.suggested_sets and len(suggested) == 2
    _, rtol = (s.split("=")[1] for s in suggested)
    again = problem.recalibrated_at(first.parameters)
    assert again.fit_rtol == pytest.approx(float(rtol), rel=1e-2) and again.fit_rtol < problem.fit_rtol
    with again.evaluator(workers=1) as ev:
        assert again.fit(ev, "grid").integration_holds      # a grid run with them holds
