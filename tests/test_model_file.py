"""The model file: built-in default equals thesis-mast.toml; overrides; validation."""
import tomllib
from pathlib import Path

import pytest

from mastsway.errors import MastswayInputError
from mastsway.model.loader import load_model
from mastsway.model.parameters import resolve_parameters

THESIS = Path(__file__).resolve().parents[1] / ".." / "shared" / "thesis" / "thesis-mast.toml"


def _leaves(tree, prefix=""):
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _leaves(v, f"{prefix}.{k}" if prefix else k)
    else:
        yield prefix, tree


@pytest.mark.skipif(not THESIS.exists(), reason="shared/thesis not beside the checkout")
def test_builtin_mast_keeps_every_thesis_value():
    thesis = tomllib.loads(THESIS.read_text())
    model = load_model()
    for dotted, value in _leaves(thesis):
        assert model.field(dotted) == value, dotted


def test_set_overrides_fields_and_parameters():
    model = load_model(None, ["clearance.alpha=0.3", "kappa1=4e9", "bodies.mast_frame.mass=600"])
    assert model.data["clearance"]["alpha"] == 0.3
    assert model.data["bodies"]["mast_frame"]["mass"] == 600.0
    p = resolve_parameters(model, "table-7.2", 11000, 1000)
    assert p.kappa[0] == 4e9 and p.kappa[1] == 1.8e9 and p.c[2] == 1e9


@pytest.mark.parametrize("sets, fragment", [
    (["kappa1=abc"], "kappa1=abc: not a finite number"),
    (["clearance.alpha=wide"], "clearance.alpha=wide: not a finite number"),
    (["clearance.nothing=1"], "unknown field 'clearance.nothing'"),
    (["bodies.forks.mass=0"], "bodies.forks.mass = 0.0: must be > 0"),
    (["bodies.middle_guide.mass=-3"], "bodies.middle_guide.mass = -3.0: must be > 0"),
    (["kappa2=-1e9"], "kappa2=-1e+09: must be >= 0"),
    (["lift.h_f=20000"], "lift.h_f = 20000.0"),
    (["solver.fit_method=rk45"], "solver.fit_method = 'rk45': must be one of rosenbrock, rodas, bdf, auto"),
    (["solver.fit_max_step=0"], "solver.fit_max_step = 0"),
])
def test_bad_overrides_name_field_and_value(sets, fragment):
    with pytest.raises(MastswayInputError) as err:
        load_model(None, sets)
    assert fragment in str(err.value)
    assert "\n" not in str(err.value)


def test_malformed_and_incomplete_files(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[bodies\nmass = 3")
    with pytest.raises(MastswayInputError, match="bad.toml: malformed TOML"):
        load_model(bad)
    text = (Path(__file__).resolve().parents[1] / "mastsway" / "data" / "masts" / "triplex-hilo-1.6t.toml").read_text()
    missing = tmp_path / "missing.toml"
    missing.write_text(text.replace("L0 = 6122.0269\n", ""))
    with pytest.raises(MastswayInputError, match=r"missing.toml: missing field 'chains.free_lift.L0'"):
        load_model(missing)
    unknown = tmp_path / "unknown.toml"
    unknown.write_text(text + "\n[wheels]\ncount = 4\n")
    with pytest.raises(MastswayInputError, match=r"unknown section \[wheels\]"):
        load_model(unknown)
    negative = tmp_path / "neg.toml"
    negative.write_text(text.replace("kappa = [1.0e9, 1.0e9, 1.0e9, 5.0e8]", "kappa = [1.0e9, -1.0e9, 1.0e9, 5.0e8]"))
    with pytest.raises(MastswayInputError, match=r"parameters.table_6_1.kappa\[1\] = -1000000000.0: must be >= 0"):
        load_model(negative)


def test_params_table_lookup():
    model = load_model()
    with pytest.raises(MastswayInputError, match="no entry for height=9000 mm, load=1000 kg"):
        resolve_parameters(model, "table-7.2", 9000, 1000)
    p = resolve_parameters(model, "table-7.2", 7000, 500)
    assert p.c[2] == 2.06e11 and p.kappa[3] == 5e8 and p.c[3] == 1.0
