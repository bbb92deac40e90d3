"""The typed Case: built and validated once, frozen and hashable; errors and warnings."""
import dataclasses
import pickle
import warnings

import pytest
from click.testing import CliRunner

from mastsway.case import Case, Experiment, Mast, ParameterValues, SolverSettings
from mastsway.cli import main
from mastsway.cli.errors import message
from mastsway.errors import (IntegrationError, MastswayError, MastswayInputError, MastswaySolverError,
                             MastswayWarning, NoEquilibriumError)
from mastsway.model.loader import load_model
from mastsway.model.parameters import resolve_parameters
from mastsway.model.system import build_system

H, M = 11000.0, 1000.0


def test_case_is_frozen_hashable_and_equal_by_content():
    a = Case.from_files(height=H, load=M, params="table-7.2", sets=["kappa3=2e9"])
    b = Case.from_files(height=H, load=M, params="table-7.2", sets=["kappa3=2e9"])
    c = Case.from_files(height=H, load=M, params="table-7.2", sets=["kappa3=2.1e9"])
    assert a == b and hash(a) == hash(b) and a != c and len({a, b, c}) == 2
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.height = 9000.0
    assert pickle.loads(pickle.dumps(a)) == a
    assert Mast.load(sets=["clearance.alpha=0.3"]) != Mast.load()


def test_case_gives_what_the_old_set_up_sequence_gave():
    """load -> build_system -> resolve_parameters, once, in one object: the same system and values."""
    sets = ["kappa3=2e9", "solver.rtol=1e-5", "clearance.alpha=0.3"]
    case = Case.from_files(height=H, load=M, params="table-7.2", sets=sets)
    model = load_model(None, sets)
    assert case.parameters == ParameterValues("table-7.2", (("kappa3", 2e9),))
    assert case.resolved_parameters() == resolve_parameters(model, "table-7.2", H, M)
    assert case.resolved_parameters().kappa[2] == 2e9
    assert case.solver.rtol == 1e-5 and case.solver.as_dict() == model.data["solver"]
    assert case.model().data == model.data and case.model().parameter_overrides == model.parameter_overrides
    old, new = build_system(model, H, M), case.system()
    assert (old.km.p_xyz == new.km.p_xyz).all() and old.solver == new.solver


def test_solver_settings_replace_the_solver_set_strings():
    case = Case.from_files(height=H, load=M)
    tight = case.solver.calibrated("bdf", 1e-5)
    assert tight.changes(case.solver) == ("solver.fit_method=bdf", "solver.fit_rtol=1e-05")
    assert case.solver.changes(case.solver) == ()
    same_rtol = case.solver.calibrated("bdf", case.solver.fit_rtol)      # both recorded, as a calibration sets both
    assert same_rtol.changes(case.solver) == ("solver.fit_method=bdf", f"solver.fit_rtol={case.solver.fit_rtol!r}")
    assert case.with_solver(tight).model().data["solver"]["fit_rtol"] == 1e-5
    assert SolverSettings.from_table(tight.as_dict()) == tight


@pytest.mark.parametrize("kwargs, field, fragment", [
    ({"load": -1.0}, "load", "must be >= 0 kg"),
    ({"load": float("nan")}, "load", "not a finite number"),
    ({"height": 30000.0}, "height", "outside this mast's"),
    ({"params": "table-9"}, "params", "unknown parameter set"),
])
def test_bad_case_values_name_the_field_and_the_cli_names_the_option(kwargs, field, fragment):
    with pytest.raises(MastswayInputError) as err:
        Case.from_files(**{"height": H, "load": M, **kwargs})
    assert err.value.field == field and str(err.value).startswith(f"{field} = ") and fragment in str(err.value)
    assert message(err.value).startswith({"load": "--load ", "height": "--height ", "params": "--params "}[field])


def test_a_fit_is_warned_about_fit_accuracy_and_a_run_about_rtol():
    with pytest.warns(MastswayWarning, match="solver.fit_accuracy = 0.5"):
        Case.from_files(height=H, load=M, sets=["solver.fit_accuracy=0.5"], sway_seconds=3.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", MastswayWarning)
        Case.from_files(height=H, load=M, sets=["solver.fit_accuracy=0.5"])       # a run: not its business
        Case.from_files(height=H, load=M, sets=["solver.rtol=5e-3"], sway_seconds=3.0)
    with pytest.warns(MastswayWarning, match="solver.rtol = 0.005"):
        Case.from_files(height=H, load=M, sets=["solver.rtol=5e-3"])
    assert Experiment(sway_seconds=3.0).kind == "fit" and Experiment("brake").kind == "scenario"


def test_fit_command_prints_the_fit_accuracy_warning_as_one_line(tmp_path):
    res = CliRunner().invoke(main, ["fit", str(tmp_path / "none.csv"), "--sway-csv", "--height", "11000",
                                    "--load", "1000", "--set", "solver.fit_accuracy=0.5", "--out",
                                    str(tmp_path / "fit")])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert lines[0].startswith("mastsway: warning: solver.fit_accuracy = 0.5 is looser than 0.1")
    assert lines[-1].startswith("mastsway: error: ")


def test_solver_errors_are_not_input_errors():
    assert issubclass(NoEquilibriumError, MastswaySolverError) and issubclass(IntegrationError, MastswaySolverError)
    assert not issubclass(MastswaySolverError, MastswayInputError)
    assert issubclass(MastswayInputError, MastswayError) and issubclass(MastswaySolverError, MastswayError)


def test_a_batch_stores_solver_failures_but_raises_input_errors(monkeypatch):
    from mastsway.identification import batch

    config = batch.SimConfig(H, M, 1.0)
    values = resolve_parameters(config.model(), None, H, M).as_dict()

    class Failing:
        def __init__(self, exc):
            self.exc = exc

        def run(self, parameters, duration):
            raise self.exc

    monkeypatch.setitem(batch._CHECKPOINTS, config.simulator_key, Failing(NoEquilibriumError("no static equilibrium")))
    ev = batch.evaluate_one(config, values)
    assert not ev.ok and not ev.transient and ev.message == "no static equilibrium"
    monkeypatch.setitem(batch._CHECKPOINTS, config.simulator_key, Failing(MastswayInputError("bad script")))
    with pytest.raises(MastswayInputError, match="bad script"):
        batch.evaluate_one(config, values)


def test_a_calibrated_config_carries_solver_settings_and_records_them_as_sets():
    from mastsway.identification import batch

    config = batch.SimConfig(H, M, 1.0, None, ("solver.rtol=1e-4",))
    tight = dataclasses.replace(config, solver=config.case().solver.calibrated("rosenbrock", 1e-4))
    assert tight.sets == config.sets and tight.model().data["solver"]["fit_rtol"] == 1e-4
    assert tight.as_sets() == ("solver.rtol=1e-4", "solver.fit_method=rosenbrock", "solver.fit_rtol=0.0001")
    # the old form of the same configuration: the same model, the same fingerprint
    old = batch.SimConfig(H, M, 1.0, None, tight.as_sets())
    assert old.fingerprint == tight.fingerprint and old.describe()["sets"] == list(tight.as_sets())


def test_the_architecture_docs_example_runs():
    """docs/architecture.md's Python block, run as written."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "architecture.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks
    for block in blocks:
        exec(compile(block, "docs/architecture.md", "exec"), {})


def test_a_case_at_another_point_is_that_point_checked_there():
    """Case.at moves the operating point only, equals the case built there, and checks it."""
    case = Case.from_files(height=9500.0, load=500.0, params="table-7.2", sets=["kappa3=2e9"])
    moved = case.at(11000.0, 1000.0)
    assert moved == Case.from_files(height=11000.0, load=1000.0, params="table-7.2", sets=["kappa3=2e9"])
    assert moved != case and moved.resolved_parameters().kappa[2] == 2e9
    assert moved.resolved_parameters().kappa[0] != case.resolved_parameters().kappa[0]   # table 7.2 there
    with pytest.raises(MastswayInputError, match="load = -1"):
        case.at(11000.0, -1.0)
