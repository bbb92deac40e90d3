"""Issue 9, items 3-4, for the model loader (mastsway/model/loader.py, parameters.py,
simulation/script.py): every number that enters the model is finite and in its range, and a
model that cannot mean anything is refused by ``load_model`` with one MastswayInputError that
names the file (or ``--set``), the field and the value.

The script is the experiment, not the model: its steps are checked where a simulation parses
them (:func:`mastsway.simulation.script.parse_script`), so the loader does not depend on the
simulation layer.  (The commands also refuse some of these one level up, in
mastsway/cli/options.py ``check_model`` -- the loader does not rely on that.)
"""
from __future__ import annotations

from pathlib import Path

import pytest

from mastsway.errors import MastswayInputError
from mastsway.model.loader import load_model

BUILT_IN = Path(__file__).resolve().parents[1] / "mastsway" / "data" / "masts" / "triplex-hilo-1.6t.toml"


def refused(sets=(), path=None, script=False) -> str:
    """The one-line message of the MastswayInputError ``load_model`` (or, with ``script``,
    parsing the model's script) must raise."""
    try:
        model = load_model(path, list(sets))
        if script:
            from mastsway.simulation.script import parse_script

            parse_script(model.data["script"]["steps"], model.source, model)
    except MastswayInputError as exc:
        return str(exc)
    except Exception as exc:  # noqa: BLE001 - a traceback is what the issue reports
        pytest.fail(f"{type(exc).__name__} instead of MastswayInputError: {exc}")
    pytest.fail(f"load_model accepted {sets or path}")


@pytest.mark.parametrize("setting", ["c1=nan", "kappa1=nan", "kappa1=inf", "kappa1=1e400", "c3=inf"])
def test_set_parameter_must_be_finite(setting):
    name, value = setting.split("=")
    msg = refused([setting])
    assert name in msg and value in msg


@pytest.mark.parametrize("setting, field", [
    ("gravity.vector=[0, 0, nan]", "gravity.vector"),
    ("gravity.vector=[0, 0, inf]", "gravity.vector"),
    ("bodies.mast_frame.cm=[nan, 0, 1000]", "bodies.mast_frame.cm"),
    ("joints.j2.location=[nan, 0, 0]", "joints.j2"),
    ("parameters.table_6_1.kappa=[nan, 1e9, 1e9, 5e8]", "parameters.table_6_1.kappa"),
])
def test_set_model_numbers_must_be_finite(setting, field):
    assert field in refused([setting])


@pytest.mark.parametrize("original, hostile, field", [
    ("vector = [0.0, 0.0, -9800.0]", "vector = [0.0, 0.0, nan]", "gravity.vector"),
    ("cm = [873.0, 0.0, 2384.0]", "cm = [873.0, 0.0, inf]", "bodies.mast_frame.cm"),
    ("kappa = [1.0e9, 1.0e9, 1.0e9, 5.0e8]", "kappa = [nan, 1.0e9, 1.0e9, 5.0e8]", "parameters.table_6_1.kappa"),
])
def test_model_file_numbers_must_be_finite(tmp_path, original, hostile, field):
    text = BUILT_IN.read_text()
    assert original in text
    path = tmp_path / "mast.toml"
    path.write_text(text.replace(original, hostile, 1))
    msg = refused(path=path)
    assert str(path) in msg or path.name in msg
    assert field in msg


@pytest.mark.parametrize("setting, fragment", [
    ("bodies=1", "bodies"),                                   # TypeError traceback today
    ("rollers=1", "rollers"),
    ('script.steps=["SIMULATE/STATIC"]', "script.steps"),     # no SIMULATE/DYNAMIC: nothing sways
    ('script.steps=["SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=nan, DTOUT=0.01"]', "DURATION"),
    ('script.steps=["SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=inf, DTOUT=0.01"]', "DURATION"),
    # 1e10 output samples (74.5 GiB for the time axis alone): refused from the inputs, up front
    ('script.steps=["SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=10, DTOUT=1e-9"]', "DTOUT"),
])
def test_structure_and_script_that_cannot_run_are_refused(setting, fragment):
    assert fragment in refused([setting], script=setting.startswith("script."))


@pytest.mark.parametrize("setting, fragment", [
    ("pull.body=reach_carriage", "grounded"),                 # a pull that deflects nothing
    ("criterion.window_s=0", "criterion.window_s"),
    ("criterion.window_s=nan", "criterion.window_s"),
    # looser than the accuracy the README states (static_tol=1 gives 108 mm instead of 62.7 mm):
    # refuse (or, if the lead prefers a warning, replace these two cases by a warning test)
    ("solver.static_tol=1", "solver.static_tol"),
    ("solver.rtol=0.5", "solver.rtol"),
])
def test_settings_without_meaning_are_refused(setting, fragment):
    assert fragment in refused([setting])


def test_the_built_in_model_still_loads():
    """Guard for the checks above: the thesis mast itself passes them."""
    model = load_model(None, [])
    assert model.data["solver"]["static_tol"] <= 1e-6 and model.data["criterion"]["window_s"] > 0
