"""The campaign runner: resumable, finished fits kept, tables and maps written (fake fits, serial)."""
import csv
import json

import numpy as np
import pytest

from mastsway.campaign.maps import load_map
from mastsway.campaign.runner import run_campaign
from mastsway.campaign.spec import load_campaign
from mastsway.errors import MastswayInputError

CALLS = []


def fake_fit(campaign_path: str, key: str, out: str) -> dict:
    """Parameters from a known law of (h, m); raises for keys listed in FAIL."""
    CALLS.append(key)
    if key in FAIL:
        raise RuntimeError(f"fit of {key} failed")
    h, m = (float(x[1:]) for x in key.split("_"))
    values = {"kappa1": 4e9 + 1e5 * m, "kappa3": 8e9 * (7000 / h) ** 2, "c3": 1e10 * (7000 / h) ** 4, "c1": 1.0}
    return {"key": key, "height": h, "load": m, "parameters": values,
            "intervals": {n: [v * 0.9, v * 1.1] for n, v in values.items()}, "criterion": 1.5, "rms": 0.1}


FAIL: set = set()


def campaign_file(tmp_path, configs, forms=("interpolation", "polynomial")):
    text = '[maps]\nparameters = ["kappa1", "kappa3", "c3"]\nforms = ' + json.dumps(list(forms)) + '\n'
    for h, m in configs:
        (tmp_path / f"{h}_{m}.tsv").write_text("x")
        text += f'[[configuration]]\nheight = {h}\nload = {m}\nmeasurement = "{h}_{m}.tsv"\n'
    (tmp_path / "c.toml").write_text(text)
    return load_campaign(tmp_path / "c.toml")


def test_resumable_and_finished_fits_kept(tmp_path):
    c = campaign_file(tmp_path, [(h, m) for h in (7000, 9500, 11000) for m in (500, 1000)])
    CALLS.clear()
    FAIL.add("h9500_m1000")
    with pytest.raises(RuntimeError, match="h9500_m1000"):
        run_campaign(c, tmp_path / "out", fake_fit, "serial")
    FAIL.clear()
    kept = sorted(p.stem for p in (tmp_path / "out" / "fits").glob("*.json"))
    assert kept == ["h7000_m1000", "h7000_m500", "h9500_m500"]
    CALLS.clear()
    rows = run_campaign(c, tmp_path / "out", fake_fit, "serial")
    assert CALLS == ["h9500_m1000", "h11000_m500", "h11000_m1000"]
    assert [r.key for r in rows] == [cf.key for cf in c.configurations]
    CALLS.clear()
    run_campaign(c, tmp_path / "out", fake_fit, "serial")
    assert CALLS == []
    table = list(csv.DictReader(open(tmp_path / "out" / "table.csv")))
    assert len(table) == 6 and float(table[0]["kappa3_ci_high"]) == pytest.approx(8e9 * 1.1)
    md = (tmp_path / "out" / "table.md").read_text()
    assert md.count("\n") == 8 and "| 9.5 | 1000 |" in md
    pmap = load_map(tmp_path / "out" / "maps" / "interpolation.json")
    assert pmap.predict(9500.0, 1000.0)["kappa3"] == pytest.approx(8e9 * (7000 / 9500) ** 2)
    loo = json.loads((tmp_path / "out" / "maps" / "polynomial.loo.json").read_text())
    assert len(loo["predictions"]) == 6 and loo["rms_log10_error"]["kappa1"] < 0.01


def test_a_stored_fit_is_redone_when_its_inputs_change(tmp_path):
    """A finished fit is kept only while what it was fitted from is unchanged: a replaced
    recording refits that configuration alone, a changed [fit] window every one, a changed
    screening window none."""
    c = campaign_file(tmp_path, [(h, m) for h in (7000, 11000) for m in (500, 1000)])
    CALLS.clear()
    run_campaign(c, tmp_path / "out", fake_fit, "serial")
    assert len(CALLS) == 4
    CALLS.clear()
    run_campaign(c, tmp_path / "out", fake_fit, "serial")
    assert CALLS == []
    (tmp_path / "11000_500.tsv").write_text("a new recording")
    run_campaign(c, tmp_path / "out", fake_fit, "serial")
    assert CALLS == ["h11000_m500"]
    CALLS.clear()
    text = (tmp_path / "c.toml").read_text()
    # the grid's screening window changes what a grid costs, not its result: nothing is redone
    (tmp_path / "c.toml").write_text("[fit]\nscreen = 0.5\n" + text)
    assert load_campaign(tmp_path / "c.toml").fit.screen == 0.5
    run_campaign(load_campaign(tmp_path / "c.toml"), tmp_path / "out", fake_fit, "serial")
    assert CALLS == []
    (tmp_path / "c.toml").write_text("[fit]\nwindow = 4.0\n" + text)
    run_campaign(load_campaign(tmp_path / "c.toml"), tmp_path / "out", fake_fit, "serial")
    assert sorted(CALLS) == ["h11000_m1000", "h11000_m500", "h7000_m1000", "h7000_m500"]


@pytest.mark.parametrize("form", ["interpolation", "joint"])
def test_campaign_that_cannot_support_its_maps_fails_before_fitting(tmp_path, form):
    c = campaign_file(tmp_path, [(7000, 1000), (9500, 1000), (11000, 1000)], forms=[form])
    CALLS.clear()
    with pytest.raises(MastswayInputError, match=f"{form} map.* needs configurations at >= 2 loads; have 1000 kg"):
        run_campaign(c, tmp_path / "out", fake_fit, "serial")
    assert CALLS == []


def test_joint_map_needs_the_recordings_stored_with_the_fits(tmp_path):
    """Fits without their measured sway (here: fake ones) cannot carry a joint map: one line
    naming the fit file; the fits and the other maps are kept."""
    c = campaign_file(tmp_path, [(h, m) for h in (7000, 11000) for m in (500, 1000)],
                      forms=["interpolation", "joint"])
    with pytest.raises(MastswayInputError, match=r"joint map: .*h7000_m500\.json stores no measured sway"):
        run_campaign(c, tmp_path / "out", fake_fit, "serial")
    assert len(list((tmp_path / "out" / "fits").glob("*.json"))) == 4
    assert (tmp_path / "out" / "maps" / "interpolation.json").is_file()


def test_predict_and_report_commands(tmp_path):
    from click.testing import CliRunner

    from mastsway.cli import main

    c = campaign_file(tmp_path, [(h, m) for h in (7000, 9500, 11000) for m in (500, 1000)])
    run_campaign(c, tmp_path / "out", fake_fit, "serial")
    runner = CliRunner()
    res = runner.invoke(main, ["predict", "--height", "9000", "--load", "1200", "--map",
                               str(tmp_path / "out" / "maps" / "polynomial.json"), "--set", "solver.rtol=1e-4",
                               "--out", str(tmp_path / "p.csv"), "--json"])
    assert res.exit_code == 0, res.output
    assert "load 1200 kg is outside the measured 500-1000 kg" in res.stderr
    summary = json.loads(res.stdout)
    assert summary["extrapolated"] and (tmp_path / "p.csv").stat().st_size > 1000
    # its parameters are the map's where the map has them, the model's defaults elsewhere
    # (as `simulate` states them) ...
    predicted = load_map(tmp_path / "out" / "maps" / "polynomial.json").predict(9000.0, 1200.0)
    assert set(predicted) >= {"kappa1", "kappa3", "c3"}       # and c1, fixed in every fit
    sim_args = ["simulate", "--height", "9000", "--load", "1200", "--set", "solver.rtol=1e-4"]
    defaults = json.loads(runner.invoke(main, [*sim_args, "--out", str(tmp_path / "d.csv"), "--json"]).stdout)
    for name, value in summary["parameters"].items():
        assert value == pytest.approx(predicted.get(name, defaults["parameters"][name]), rel=1e-12), name
    assert any(predicted[n] != pytest.approx(defaults["parameters"][n], rel=0.01) for n in predicted)
    # ... and its sway is `simulate`'s with those parameters
    sets = [a for n in predicted for a in ("--set", f"{n}={predicted[n]!r}")]
    res = runner.invoke(main, [*sim_args, *sets, "--out", str(tmp_path / "s.csv")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "p.csv").read_text() == (tmp_path / "s.csv").read_text()
    res = runner.invoke(main, ["report", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "out" / "report.html").read_text().count('class="plot"') == 6
    res = runner.invoke(main, ["predict", "--height", "9000", "--load", "800", "--map", str(tmp_path / "no.json"),
                               "--out", str(tmp_path / "p.csv")])
    assert res.exit_code == 2 and res.stderr.strip().count("\n") == 0 and "does not exist" in res.stderr


def test_what_a_fit_says_of_its_integration_check_reaches_the_campaign_notes(tmp_path):
    """A fit reports the sway at its result against an rtol 1e-8 integration; a refit at a
    recalibrated tolerance and a result still beyond fit_accuracy become one line each, which
    the campaign says with the configuration's key and stores with the fit."""
    import dataclasses

    from mastsway.identification.search import FitResult, Identifiability

    fields = {f.name: None for f in dataclasses.fields(FitResult)
              if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING}
    held = FitResult(**fields, integration_error=0.004, fit_accuracy=0.02)
    refit = dataclasses.replace(held, integration_error=0.014, recalibration={
        "error_mm": 0.026, "criterion": 4.07, "fit_rtol": 1e-3, "refit_rtol": 3.16e-4})
    beyond = dataclasses.replace(held, integration_error=0.031,
                                 suggested_sets=["solver.fit_method=bdf", "solver.fit_rtol=1e-4"])
    assert held.integration_notes() == [] and held.refit_note() is None and held.accuracy_warning() is None
    (line,) = refit.integration_notes()
    assert "0.026 mm" in line and "0.001 -> 0.000316" in line and "refined again" in line
    (line,) = beyond.integration_notes()
    assert line.startswith("warning: ") and "0.031 mm" in line \
        and line.endswith("--set solver.fit_method=bdf --set solver.fit_rtol=1e-4")
    # an estimate the integration error moves by more than its interval (+-10 % in c3: a
    # half-width of log(1.1/0.9)/2 = 0.100 in log c3; moved by 0.25 of it, or by 2.5 times it)
    idf = Identifiability(["c3"], {}, {"c3": (0.9, 1.1)}, np.eye(1), np.ones(1), [], 10, 0.1)
    small = dataclasses.replace(held, identifiability=idf, integration_bias={"c3": 0.025})
    large = dataclasses.replace(small, integration_bias={"c3": -0.25})
    assert small.bias_shares()["c3"] == pytest.approx(0.025 / (0.5 * np.log(1.1 / 0.9)))
    assert small.integration_notes() == [] and "of a 95% interval's half-width (c3 +2.53%)" in small.bias_note()
    (line,) = large.integration_notes()
    assert line.startswith("warning: the integration error moves c3 by 2.5 times the half-width")

    c = campaign_file(tmp_path, [(h, m) for h in (7000, 11000) for m in (500, 1000)])
    said = {"h7000_m500": refit.integration_notes(), "h7000_m1000": beyond.integration_notes()}

    def checked_fit(campaign_path, key, out):
        return {**fake_fit(campaign_path, key, out), "integration_notes": said.get(key, [])}

    notes = []
    run_campaign(c, tmp_path / "out", checked_fit, "serial", note=notes.append)
    assert [n for n in notes if "integration" in n] == [f"h7000_m500: {said['h7000_m500'][0]}",
                                                          f"h7000_m1000: {said['h7000_m1000'][0]}"]
    stored = json.loads((tmp_path / "out" / "fits" / "h7000_m1000.json").read_text())
    assert stored["integration_notes"] == said["h7000_m1000"]
