"""Parameter analysis (chapter 6): one-at-a-time sweeps and global sensitivity."""
import json

import numpy as np
import pytest
from click.testing import CliRunner

from mastsway.cli import main
from mastsway.identification.analysis import (one_at_a_time, output_function, sensitivity,
                                              table_6_3)
from mastsway.identification.batch import BatchEvaluator, SimConfig
from mastsway.model.parameters import resolve_parameters

H, M = 11000.0, 1000.0
SETS = ("solver.rtol=1e-4",)


@pytest.fixture(scope="module")
def setup():
    config = SimConfig(H, M, 4.0, None, SETS)
    base = resolve_parameters(config.model(), "table-7.2", H, M).as_dict()
    with BatchEvaluator(config, None, workers=2) as ev:
        yield config, base, ev


def test_table_6_3_is_the_default_sweep(setup):
    values = table_6_3(setup[0].model())
    assert list(values) == ["kappa1", "kappa2", "kappa3", "c1", "c2", "c3"]
    assert all(len(v) == 11 for v in values.values())
    assert values["c1"][0] == 1.0 and values["c1"][-1] == 1e10


def test_one_at_a_time_changes_against_the_base(setup):
    config, base, ev = setup
    analysis = one_at_a_time(ev, base, {"kappa1": [3e9, 4e9, 5e9], "c1": [1.0, 1e3]})
    rows = analysis.rows()
    assert len(rows) == 5 * 3
    at_base = [r for r in rows if r["parameter"] == "kappa1" and r["value"] == base["kappa1"]]
    assert all(r["change_frequency_pct"] == 0 and r["change_deflection_pct"] == 0 for r in at_base)
    for m in analysis.markers:
        k = [r for r in rows if r["parameter"] == "kappa1" and r["marker"] == m]
        assert k[0]["frequency"] < k[1]["frequency"] < k[2]["frequency"]   # section 8.3
        assert k[0]["deflection"] > k[1]["deflection"] > k[2]["deflection"]
        c = [r for r in rows if r["parameter"] == "c1" and r["marker"] == m]
        assert abs(c[1]["change_frequency_pct"]) < 1e-3 and abs(c[1]["change_damping_ratio_pct"]) < 1e-2
    summary = {(r["parameter"], r["marker"]): r for r in analysis.summary()}
    assert summary[("kappa1", "mast_frame")]["frequency_max_change_pct"] > 5


def test_morris_finds_the_parameters_the_output_cannot_see(setup):
    config, base, ev = setup
    bounds = {"kappa1": (3e9, 5e9), "kappa2": (1.5e9, 2.5e9), "c1": (1.0, 1e4), "c4": (1.0, 1e6)}
    ref = ev.evaluate([base])[0].trace
    out = output_function("rms:mast_frame", ref)
    result = sensitivity(ev, base, bounds, out, "rms:mast_frame", "morris", samples=4, seed=2)
    assert result.evaluations == 4 * 5 and result.failed == 0
    assert sorted(result.no_effect) == ["c1", "c4"]
    # checked independently: across its whole range a no-effect parameter moves the
    # trace by less than 1 % of what the strongest parameter does, the others by more
    change = {}
    for name, (lo, hi) in bounds.items():
        a, b = ev.evaluate([{**base, name: lo}, {**base, name: hi}])
        change[name] = np.max(np.abs(a.trace.deflection["mast_frame"] - b.trace.deflection["mast_frame"]))
    top = max(change.values())
    assert sorted(n for n, c in change.items() if c < 0.01 * top) == ["c1", "c4"], change


def test_sobol_total_indices_agree(setup):
    config, base, ev = setup
    bounds = {"kappa1": (3e9, 5e9), "c1": (1.0, 1e4), "c4": (1.0, 1e6)}
    out = output_function("deflection:inner_guide")
    result = sensitivity(ev, base, bounds, out, "deflection:inner_guide", "sobol", samples=8)
    assert result.evaluations == 8 * 5
    assert result.indices["kappa1"]["ST"] > 0.5
    assert sorted(result.no_effect) == ["c1", "c4"]


def test_sweep_and_sensitivity_commands_write_their_files(tmp_path):
    runner = CliRunner()
    args = ["--height", str(H), "--load", str(M), "--set", "solver.rtol=1e-4", "--params",
            "table-7.2", "--duration", "2", "--no-progress"]
    res = runner.invoke(main, ["sweep", *args, "--values", "kappa2=1.5e9,2.1e9",
                               "--parameter", "kappa2", "--out", str(tmp_path / "s")])
    assert res.exit_code == 0, res.output + res.stderr
    data = json.loads((tmp_path / "s" / "sweep.json").read_text())
    assert data["evaluations"] == 3 and len(data["rows"]) == 2 * 3
    assert (tmp_path / "s" / "sweep_kappa2.png").stat().st_size > 10_000
    res = runner.invoke(main, ["sensitivity", *args, "--range", "kappa1=3e9..5e9",
                               "--range", "c1=1..1e3", "--parameter", "kappa1", "--parameter", "c1",
                               "--samples", "3", "--out", str(tmp_path / "g")])
    assert res.exit_code == 0, res.output + res.stderr
    data = json.loads((tmp_path / "g" / "sensitivity.json").read_text())
    assert data["no_effect"] == ["c1"] and data["evaluations"] == 3 * 3
    assert data["simulations"] == data["computed"] <= 1 + 3 * 3   # Morris repeats some points
    res = runner.invoke(main, ["sweep", *args, "--values", "kappa9=1,2", "--out", str(tmp_path / "x")])
    assert res.exit_code == 2 and "unknown parameter" in res.stderr


def test_sensitivity_of_the_criterion_profiles_out_the_reference_offset(tmp_path):
    """--output criterion with --fit-offset (as `mastsway fit`): a recording shifted by a constant
    0.5 mm gives the same indices; without it the shift changes J."""
    from mastsway.identification.batch import evaluate_one

    config = SimConfig(H, M, 2.0 + 1 / 60, None, SETS)
    base = resolve_parameters(config.model(), "table-7.2", H, M).as_dict()
    trace = evaluate_one(config, {**base, "kappa2": 1.9e9}).trace
    trace.to_csv(tmp_path / "a.csv")
    trace.deflection = {m: y + 0.5 for m, y in trace.deflection.items()}
    trace.to_csv(tmp_path / "b.csv")
    args = ["sensitivity", "--height", str(H), "--load", str(M), "--set", "solver.rtol=1e-4", "--params",
            "table-7.2", "--duration", "2", "--no-progress", "--output", "criterion", "--sway-csv",
            "--range", "kappa2=1.5e9..2.5e9", "--range", "c3=5e8..2e9", "--parameter", "kappa2",
            "--parameter", "c3", "--samples", "2"]
    runs = {}
    for name, csv_file, flag in (("a", "a.csv", "--fit-offset"), ("b", "b.csv", "--fit-offset"),
                                 ("plain", "b.csv", "--no-fit-offset")):
        res = CliRunner().invoke(main, [*args, "--measurement", str(tmp_path / csv_file), flag,
                                        "--out", str(tmp_path / name)])
        assert res.exit_code == 0, res.output + res.stderr
        runs[name] = json.loads((tmp_path / name / "sensitivity.json").read_text())
    assert runs["a"]["fit_offset"] is True and runs["plain"]["fit_offset"] is False
    assert runs["a"]["indices"]["kappa2"]["mu_star"] > 1.0                  # mm^2: J does see kappa2
    for n in ("kappa2", "c3"):
        assert runs["b"]["indices"][n]["mu_star"] == pytest.approx(runs["a"]["indices"][n]["mu_star"], rel=1e-6)
    assert runs["plain"]["indices"]["kappa2"]["mu_star"] != pytest.approx(runs["a"]["indices"]["kappa2"]["mu_star"],
                                                                         rel=1e-3)


class IshigamiEvaluator:
    """Stands in for the simulator: the Ishigami function of the log10-parameters (the sampled
    coordinates) of kappa1..kappa3; c1 is sampled too but has no effect."""

    A, B = 7.0, 0.1

    def __init__(self):
        self.calls = 0

    def evaluate(self, candidates, desc=""):
        from mastsway.identification.batch import Evaluation

        out = []
        for p in candidates:
            self.calls += 1
            x1, x2, x3 = (np.log10(p[n]) for n in ("kappa1", "kappa2", "kappa3"))
            y = np.sin(x1) + self.A * np.sin(x2) ** 2 + self.B * x3 ** 4 * np.sin(x1)
            out.append(Evaluation(str(self.calls), "ishigami", dict(p), True, trace=float(y)))
        return out


def test_sobol_indices_of_the_ishigami_function():
    """Known answer (Ishigami & Homma 1990; Saltelli et al. 2008, section 4.5): with X_i uniform
    on [-pi, pi], V = a^2/8 + b pi^4/5 + b^2 pi^8/18 + 1/2, V1 = (1 + b pi^4/5)^2 / 2,
    V2 = a^2/8, V3 = 0 and the only interaction V13 = 8 b^2 pi^8 / 225."""
    a, b, pi = IshigamiEvaluator.A, IshigamiEvaluator.B, np.pi
    var = a ** 2 / 8 + b * pi ** 4 / 5 + b ** 2 * pi ** 8 / 18 + 0.5
    v1, v2, v13 = (1 + b * pi ** 4 / 5) ** 2 / 2, a ** 2 / 8, 8 * b ** 2 * pi ** 8 / 225
    s1 = {"kappa1": v1 / var, "kappa2": v2 / var, "kappa3": 0.0, "c1": 0.0}
    st = {"kappa1": (v1 + v13) / var, "kappa2": v2 / var, "kappa3": v13 / var, "c1": 0.0}
    bounds = {n: (10 ** -pi, 10 ** pi) for n in s1}           # log10-uniform on [-pi, pi]
    ev = IshigamiEvaluator()
    base = {n: 1.0 for n in ("kappa1", "kappa2", "kappa3", "kappa4", "c1", "c2", "c3", "c4")}
    result = sensitivity(ev, base, bounds, lambda y: y, "ishigami", "sobol", samples=2 ** 13, seed=4)
    assert ev.calls == result.evaluations == 2 ** 13 * (len(bounds) + 2)
    for name in bounds:
        assert result.indices[name]["S1"] == pytest.approx(s1[name], abs=0.03), name
        assert result.indices[name]["ST"] == pytest.approx(st[name], abs=0.03), name
    assert result.no_effect == ["c1"]


def test_stable_ranges_raise_table_6_3_lower_bounds_to_the_softest_standing_corner():
    """At 11 m / 1000 kg Table 6.3's softest corner (every kappa 1e8) is unstable: the lower
    bounds rise together to just above where the corner first stands, and no further."""
    from mastsway.errors import NoEquilibriumError
    from mastsway.identification.analysis import (STABILITY_MARGIN, STABILITY_STEPS, stable_ranges,
                                                  table_6_3)
    from mastsway.model.loader import load_model
    from mastsway.model.parameters import Parameters
    from mastsway.model.system import build_system
    from mastsway.simulation.checkpoint import SwayCheckpoint

    model = load_model()
    system = build_system(model, 11000.0, 1000.0)
    base = resolve_parameters(model, None, 11000.0, 1000.0)
    table = {n: (min(v), max(v)) for n, v in table_6_3(model).items()}
    bounds, note = stable_ranges(system, base, table, list(table))
    kappas = ["kappa1", "kappa2", "kappa3"]
    assert all(bounds[n][0] > table[n][0] and bounds[n][1] == table[n][1] for n in kappas)
    assert all(bounds[n] == table[n] for n in ("c1", "c2", "c3"))
    assert "unstable" in note and "kappa1 1e+08" in note
    test = SwayCheckpoint(system)

    def stands(values):
        try:
            test.equilibria(Parameters.from_dict(values, base))
            return True
        except NoEquilibriumError:
            return False

    assert stands({n: bounds[n][0] for n in kappas})
    # one bisection step and the margin lower, the corner falls over
    f = [np.log(bounds[n][0] / table[n][0]) / np.log(table[n][1] / table[n][0]) for n in kappas]
    assert f[0] == pytest.approx(f[1], abs=0.01) and f[1] == pytest.approx(f[2], abs=0.01)
    below = f[0] - STABILITY_MARGIN - 2.0 ** -STABILITY_STEPS
    assert not stands({n: table[n][0] ** (1 - below) * table[n][1] ** below for n in kappas})
    # ranges the user gave (--range) stay; a box that stands stays
    assert stable_ranges(system, base, table, [])[0] == table
    firm = {**table, "kappa1": (1e9, 5e9), "kappa2": (1e9, 2e9), "kappa3": (1e9, 2e9)}
    assert stable_ranges(system, base, firm, list(firm)) == (firm, "")
