"""Parameter spaces (thesis section 7.2, Table 7.1): values, unions, counts, errors."""
import itertools

import pytest

from mastsway.errors import MastswayInputError
from mastsway.identification.spaces import check_size, load_space, parse_space, parse_values
from mastsway.model.loader import PARAMETER_NAMES, load_model
from mastsway.model.parameters import resolve_parameters


@pytest.fixture(scope="module")
def model():
    return load_model()


@pytest.fixture(scope="module")
def base(model):
    return resolve_parameters(model, None, 11000.0, 1000.0)


def test_matlab_range_includes_stop_despite_float_steps():
    vs = parse_values("6.6e9:2e8:7.5e9", "t")
    assert vs.values == (6.6e9, 6.8e9, 7.0e9, 7.2e9, 7.4e9)
    assert parse_values("1e8:1e8:1e9", "t").values[-1] == 1e9
    assert len(parse_values("1e8:1e8:1e9", "t").values) == 10


def test_downward_range_list_geometric_and_numpy_style():
    assert parse_values("3:-1:1", "t").values == (3.0, 2.0, 1.0)
    assert parse_values([4e8, 6e8, 4e8], "t").values == (4e8, 6e8)
    assert parse_values("1:*10:1e10", "t").values == tuple(10.0 ** k for k in range(11))
    g = parse_values("geomspace(1e6, 1e9, 4)", "t").values
    assert g == pytest.approx((1e6, 1e7, 1e8, 1e9))
    assert parse_values("linspace(1, 2, 3)", "t").values == (1.0, 1.5, 2.0)
    iv = parse_values("1e9..5e9", "t")
    assert iv.size is None and (iv.lower, iv.upper) == (1e9, 5e9)


@pytest.mark.parametrize("spec, words", [
    ("4.9e9:1e8:4.4e9", "empty"),          # the 500 kg kappa1 range of Table 7.1
    ("1:-1:3", "empty"),
    ("1:0:3", "step is zero"),
    ("0:1:3", "positive"),
    ("5e9..1e9", "0 < a < b"),
    ("four", "not a value"),
])
def test_bad_values_name_the_field(spec, words):
    with pytest.raises(MastswayInputError, match=words) as err:
        parse_values(spec, "space.toml: theta1.kappa1")
    assert "theta1.kappa1" in str(err.value) and "\n" not in str(err.value)


def test_table_7_1_has_6820_candidates_and_matches_enumeration(model, base):
    space = load_space("table-7.1", model, 11000.0, 1000.0).resolve(base)
    assert space.free == ["kappa1", "kappa2", "kappa3", "c3"]
    cands = list(space.candidates())
    assert space.count() == len(cands) == 6 * 9 * 8 * 10 + 5 * 5 * 10 * 10 == 6820
    assert all(c["c1"] == 1.0 and c["c2"] == 1.0 for c in cands)
    assert all(c["kappa4"] == base.kappa[3] for c in cands)
    assert len({tuple(c.values()) for c in cands}) == len(cands)
    assert space.bounds()["kappa1"] == (4e9, 7.4e9)


def test_table_7_1_500kg_is_an_error_naming_the_empty_range(model):
    with pytest.raises(MastswayInputError, match=r"theta1\.kappa1.*4\.9e9:1e8:4\.4e9.*empty"):
        load_space("table-7.1", model, 11000.0, 500.0)


def test_union_counts_overlap_once(base):
    entry = {"fixed": {"c1": 1.0},
             "theta1": {"kappa1": [1e9, 2e9, 3e9], "kappa2": [1e9, 2e9]},
             "theta2": {"kappa1": "2e9:1e9:5e9", "kappa2": [2e9, 3e9]},
             "theta3": {"kappa1": [3e9], "kappa2": [1e9, 3e9]}}
    space = parse_space(entry, "s").resolve(base)
    brute = set()
    for sub in ("theta1", "theta2", "theta3"):
        vals = entry[sub]
        k1 = parse_values(vals["kappa1"], "x").values
        k2 = parse_values(vals["kappa2"], "x").values
        brute |= set(itertools.product(k1, k2))
    cands = list(space.candidates())
    assert space.count() == len(cands) == len(brute)
    assert {(c["kappa1"], c["kappa2"]) for c in cands} == brute


def test_unknown_parameter_and_fixed_conflict(base):
    with pytest.raises(MastswayInputError, match="unknown parameter 'kapa1'"):
        parse_space({"theta1": {"kapa1": [1e9]}}, "s.toml")
    with pytest.raises(MastswayInputError, match="unknown parameter 'k9'"):
        parse_space({"fixed": {"k9": 1.0}, "theta1": {"kappa1": [1e9]}}, "s.toml")
    with pytest.raises(MastswayInputError, match="both fixed and in theta1"):
        parse_space({"fixed": {"c1": 1.0}, "theta1": {"c1": [1e9, 2e9]}}, "s.toml")
    with pytest.raises(MastswayInputError, match="no parameters to vary"):
        parse_space({"fixed": {"c1": 1.0}}, "s.toml")


def test_billions_refused_with_the_count_unless_confirmed(base):
    big = {n: "1:1:200" for n in ("kappa1", "kappa2", "kappa3", "c3", "c2")}
    space = parse_space({"theta1": big}, "big.toml").resolve(base)
    n = space.count()
    assert n == 200 ** 5
    with pytest.raises(MastswayInputError, match="320,000,000,000 candidates.*--yes"):
        check_size(n, 1_000_000, False, "big.toml")
    check_size(n, 1_000_000, True, "big.toml")  # --yes


def test_space_file_forms_and_interval(tmp_path, model, base):
    f = tmp_path / "s.toml"
    f.write_text('height = 11000.0\nload = 1000.0\nfixed = { c1 = 1.0 }\n'
                 '[[theta]]\nkappa1 = "4e9:5e8:5e9"\n[[theta]]\nkappa1 = [7e9]\n')
    space = load_space(f, model, 11000.0, 1000.0).resolve(base)
    assert [c["kappa1"] for c in space.candidates()] == [4e9, 4.5e9, 5e9, 7e9]
    with pytest.raises(MastswayInputError, match="no parameter space for height=7000"):
        load_space(f, model, 7000.0, 1000.0)
    g = tmp_path / "g.toml"
    g.write_text('kappa1 = "1e9..5e9"\nkappa2 = [1e9, 2e9]\n')
    space = load_space(g, model, 11000.0, 1000.0).resolve(base)
    assert not space.has_grid and space.bounds()["kappa1"] == (1e9, 5e9)
    with pytest.raises(MastswayInputError, match="interval"):
        space.count()
    assert set(space.start) == set(PARAMETER_NAMES)
