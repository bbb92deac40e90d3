"""Default parameter spaces: Table 7.1's shape around the base parameters, for every mast and
configuration; the space template (`mastsway space`); fits where Table 7.1 has no entry."""
import json
import tomllib

import pytest
from click.testing import CliRunner

from mastsway.cli import main
from mastsway.errors import MastswayInputError
from mastsway.identification.spaces import (TABLE_7_1_SHAPE, derived_space, joint_roles, load_space,
                                            parse_space)
from mastsway.model.library import mast_names
from mastsway.model.loader import load_model
from mastsway.model.parameters import resolve_parameters


def _candidates(space, base):
    return list(space.resolve(base).candidates())


def test_derived_around_table_7_2_at_11m_1000kg_is_table_7_1_itself():
    model = load_model()
    base = resolve_parameters(model, "table-7.2", 11000.0, 1000.0)
    derived = parse_space(derived_space(model, base, 11000.0, 1000.0), "d")
    table = load_space("table-7.1", model, 11000.0, 1000.0)
    assert _candidates(derived, base) == _candidates(table, base)
    assert len(_candidates(derived, base)) == 6820
    assert derived.fixed == table.fixed == {"c1": 1.0, "c2": 1.0}


def test_default_keeps_table_7_1_where_it_exists_and_derives_elsewhere():
    model = load_model()
    base = resolve_parameters(model, None, 11000.0, 1000.0)
    default = load_space("default", model, 11000.0, 1000.0, base, "table-6.1")
    assert default.source.startswith("table-7.1")
    assert _candidates(default, base) == _candidates(load_space("table-7.1", model, 11000.0, 1000.0), base)
    with pytest.raises(MastswayInputError, match="no parameter space for height=9500.*--space default"):
        load_space("table-7.1", model, 9500.0, 1000.0)
    base95 = resolve_parameters(model, "table-7.2", 9500.0, 1000.0)
    at95 = load_space("default", model, 9500.0, 1000.0, base95, "table-7.2")
    assert at95.source.startswith("derived from table-7.2")
    bounds = at95.resolve(base95).bounds()
    # Table 7.1's kappa1 starts at the Table 7.2 value; kappa3's Theta2 at 5 % of it (2.4e9 at 9.5 m)
    assert bounds["kappa1"][0] == 4.4e9 and bounds["kappa3"] == (0.05 * 2.4e9, 2 * 2.4e9)
    assert bounds["c3"] == (0.002 * 8e8, 2 * 8e8)
    # 11 m / 500 kg: Table 7.1's entry is empty as printed; the default says so and derives
    base500 = resolve_parameters(model, None, 11000.0, 500.0)
    at500 = load_space("default", model, 11000.0, 500.0, base500, "table-6.1")
    assert "derived" in at500.source and "empty" in at500.source
    assert at500.resolve(base500).count() == 6820


@pytest.mark.parametrize("mast", mast_names())
def test_every_mast_gets_table_7_1_shaped_default(mast):
    model = load_model(f"mast:{mast}")
    h_max = float(model.data["lift"]["h_max"])
    height, load = round(0.8 * h_max, -2), 500.0
    base = resolve_parameters(model, None, height, load)
    roles = joint_roles(model)
    space = load_space("default", model, height, load, base, "default").resolve(base)
    inner = next(i for i, r in roles.items() if r == "inner")
    kappas = [f"kappa{i}" for i, r in roles.items() if r in ("frame", "stage", "inner")]
    assert space.free == [*kappas, f"c{inner}"]
    assert roles["1"] == "frame" and list(roles.values())[-1] == "held"   # the fork carriage
    cands = list(space.candidates())
    n = len(roles)
    for c in cands[:50]:
        assert c[f"kappa{n}"] == base.kappa[-1] and c[f"c{n}"] == base.c[-1]
        assert all(c[f"c{i}"] == 1.0 for i, r in roles.items() if r in ("frame", "stage"))
    lo, hi = space.bounds()["kappa1"]
    f1, f2 = TABLE_7_1_SHAPE["frame"]
    assert lo == pytest.approx(f1[0] * float(f"{base.kappa[0]:.3g}"))
    assert hi == pytest.approx(f2[0] * float(f"{base.kappa[0]:.3g}") + 4 * f2[1] * float(f"{base.kappa[0]:.3g}"))
    assert space.count() == len(cands) == (6820 if len(kappas) == 3 else 6 * 8 * 10 + 5 * 10 * 10)


def test_derived_refuses_a_zero_base_value_naming_it():
    model = load_model()
    base = resolve_parameters(model, None, 9500.0, 1000.0)
    from mastsway.model.parameters import Parameters
    zero = Parameters.from_dict({"c3": 0.0}, base)
    with pytest.raises(MastswayInputError, match="c3 = 0.0"):
        derived_space(model, zero, 9500.0, 1000.0, "mine.toml")


def test_space_template_prints_and_reads_back(tmp_path):
    runner = CliRunner()
    printed = runner.invoke(main, ["space", "--mast", "duplex-tele-1.6t", "--height", "6000", "--load", "800"])
    assert printed.exit_code == 0, printed.output
    data = tomllib.loads(printed.stdout)
    assert set(data["theta1"]) == {"kappa1", "kappa2", "c2"} and data["fixed"] == {"c1": 1.0}
    out = tmp_path / "space.toml"
    wrote = runner.invoke(main, ["space", "--height", "9500", "--load", "500", "--params", "table-7.2",
                                 "--out", str(out)])
    assert wrote.exit_code == 0, wrote.output
    model = load_model()
    base = resolve_parameters(model, "table-7.2", 9500.0, 500.0)
    assert (_candidates(load_space(out, model, 9500.0, 500.0), base)
            == _candidates(load_space("default", model, 9500.0, 500.0, base, "table-7.2"), base))
    table = runner.invoke(main, ["space", "--height", "11000", "--load", "1000"])
    assert tomllib.loads(table.stdout)["theta2"]["c3"] == "2e6:2e6:2e7"


@pytest.mark.parametrize("mast_args, height, load, truth, name, value", [
    ([], 9500, 1000, ["--params", "table-7.2", "--set", "kappa3=3e9"], "kappa3", 3e9),
    (["--mast", "duplex-tele-1.6t"], 6000, 800, ["--set", "kappa2=6e8", "--set", "c1=1"], "kappa2", 6e8),
])
def test_fit_works_where_table_7_1_has_no_entry(tmp_path, mast_args, height, load, truth, name, value):
    """A refine with the default space recovers a parameter moved away from its start."""
    runner = CliRunner()
    where = ["--height", str(height), "--load", str(load), *mast_args]
    sim = runner.invoke(main, ["simulate", *where, *truth, "--out", str(tmp_path / "s.csv")])
    assert sim.exit_code == 0, sim.output
    params = ["--params", "table-7.2"] if "table-7.2" in truth else []
    fit = runner.invoke(main, ["fit", str(tmp_path / "s.csv"), "--sway-csv", *where, *params,
                               "--method", "refine", "--window", "2", "--workers", "1", "--no-progress",
                               "--out", str(tmp_path / "fit")])
    assert fit.exit_code == 0, fit.output
    assert "space derived from" in fit.stderr
    result = json.loads((tmp_path / "fit" / "result.json").read_text())
    assert result["parameters"][name] == pytest.approx(value, rel=0.02)
    assert result["space"]["source"].startswith("derived from")
