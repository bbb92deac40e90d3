"""The mast catalogue: builds generated from a short description, capacity charts, the physical
joint model and its calibration against Table 7.2 (docs/catalogue.md)."""
import copy
import json
import math
import tomllib
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

from mastsway.cli import main
from mastsway.errors import MastswayInputError
from mastsway.model.build import (
    CHAIN_POINTS,
    OVERLAP_MARGIN,
    SECTIONS,
    THESIS_BUILD,
    _lift_rises,
    generate,
    template_data,
)
from mastsway.model.catalogue import (
    CLASSES,
    TABLE_1_1,
    CapacityWarning,
    allowed_load,
    capacity_chart,
    catalogue_builds,
    entry,
    generated_model,
)
from mastsway.model.joint_model import joint_parameters
from mastsway.model.library import build_text, builtin_mast_text
from mastsway.model.lift import LiftScheme
from mastsway.model.loader import load_model
from mastsway.model.parameters import resolve_parameters
from mastsway.model.system import build_system
from mastsway.simulation.modes import natural_modes

BUILDS = catalogue_builds()
META = ("name", "description", "heights", "default_parameters")


def _without(data, keys=("build", "capacity", "joint_model")):
    out = {k: v for k, v in data.items() if k not in keys}
    out["mast"] = {k: v for k, v in out["mast"].items() if k not in META}
    return out


# ------------------------------------------------------------------ Table 1.1 --
def test_table_1_1_reading_reproduces_every_count():
    thesis = tomllib.loads(builtin_mast_text(None)[0])["mast_catalog"]
    for h, count in zip(thesis["heights_mm"], thesis["classes_offering"]):
        assert sum(h in heights for heights in TABLE_1_1.values()) == count, h
    assert set(TABLE_1_1) == set(CLASSES) == set(thesis["classes"])


def test_catalogue_has_every_type_class_and_height():
    for klass, heights in TABLE_1_1.items():
        for h in heights:
            for kind in ("triplex-hilo", "triplex-tele"):
                assert f"{kind}-{klass.lower().replace(' ', '-')}-{h:.0f}" in BUILDS
    duplex = [b for b in BUILDS.values() if b["type"] == "duplex-tele"]
    assert duplex and max(b["h_max"] for b in duplex) == 7500.0 and all(b["closed_height"] <= 4500 for b in duplex)
    assert "triplex-hilo-1.6t-11000" in BUILDS and "duplex-tele-1.6t-9500" not in BUILDS


# ----------------------------------------------------------- the thesis build --
def test_thesis_build_is_the_thesis_mast():
    """Same model data as triplex-hilo-1.6t (but for its name and default set) and the same sway."""
    generated = generated_model("triplex-hilo-1.6t-11000")
    assert generated["build"] == THESIS_BUILD
    assert _without(generated) == _without(template_data("triplex-hilo"))
    assert tomllib.loads(build_text("triplex-hilo-1.6t-11000")) == generated   # the text is the data
    from mastsway.simulation.simulate import Simulation

    results = []
    for mast in ("triplex-hilo-1.6t", "triplex-hilo-1.6t-11000"):
        model = load_model(None, [], mast=mast)
        system = build_system(model, 11000.0, 1000.0)
        trace = Simulation(system, resolve_parameters(model, "table-6.1", 11000.0, 1000.0)).run().sway()
        results.append(trace)
    for m in results[0].markers:
        assert np.array_equal(results[0].deflection[m], results[1].deflection[m])
    assert np.array_equal(results[0].time, results[1].time)


# -------------------------------------------------------- the generator's rules --
@pytest.mark.parametrize("name", list(BUILDS))
def test_generator_rules_hold_on_every_build(name):
    b = BUILDS[name]
    data = generated_model(name)
    kind, sections = b["type"], SECTIONS[b["type"]]
    lift = LiftScheme.from_data(data)
    assert lift.h_max == b["h_max"] and all(d >= OVERLAP_MARGIN - 1e-9 for d in lift.minimum_overlaps().values())
    assert min(lift.minimum_overlaps().values()) < OVERLAP_MARGIN + 60    # sections no longer than needed
    for i, s in enumerate(sections):
        body = data["bodies"][s]
        assert body["mass"] == round(b["mass_per_m"][i] * b["length"][i] / 1000, 1) > 0
        assert b["length"][i] <= b["closed_height"]
    if kind.endswith("hilo"):
        assert 0 < b["h_f"] == b["closed_height"] - 1100 < b["closed_height"] and data["lift"]["h_f"] == b["h_f"]
    else:
        assert "h_f" not in data["lift"]
    # every chain's vertical run is the same over the whole stroke (no segment inverts)
    stages = len(sections) - 1
    for chain in data["chains"].values():
        runs = []
        for h in np.linspace(0.0, b["h_max"], 7):
            rise = _lift_rises(kind, stages, b.get("h_f"), h)
            seg = [(e[3] + rise[e[0]]) - (a[3] + rise[a[0]]) for a, e in chain["segments"]]
            runs.append(seg)
        runs = np.array(runs)
        assert np.all(np.sign(runs) == np.sign(runs[0])), runs
        assert np.ptp(np.abs(runs).sum(axis=1)) < 1e-6
    assert set(CHAIN_POINTS[kind]) == set(b["chain_points"])


def _bad(**changes):
    b = copy.deepcopy(THESIS_BUILD)
    b.update(changes)
    return b


@pytest.mark.parametrize("changes, field", [
    ({"h_max": 12000.0}, r"build\.rollers\[0\] = \[4407\.0, 116\.0\]: the roller overlap at h_max = 12000 mm"),
    ({"chain_points": {**THESIS_BUILD["chain_points"], "main_stage_anchor": 800.0}},
     r"build\.chain_points\.\w+ = .*: chain main_left inverts"),
    ({"mass_per_m": [122.62, -94.07, 80.55]}, r"build\.mass_per_m\[1\] = -94\.07: must be > 0"),
    ({"carriage_mass": -1.0}, r"build\.carriage_mass = -1\.0: must be > 0"),
    ({"h_f": 4600.0}, r"build\.h_f = 4600\.0: the free lift must stay below the closed height"),
    ({"type": "quad-hilo"}, r"build\.type = 'quad-hilo'"),
    ({"EI": [1.0, 2.0]}, r"build\.EI = \[1\.0, 2\.0\]: expected a list of 3"),
])
def test_bad_build_descriptions_name_the_field(changes, field):
    with pytest.raises(MastswayInputError, match=field):
        generate(_bad(**changes), "my.toml")


def test_a_build_file_is_read_and_a_bad_one_fails_in_one_line(tmp_path):
    from mastsway.model.derive import dumps

    path = tmp_path / "mine.toml"
    mine = _bad(h_max=10000.0)
    path.write_text(dumps({"mast": {"name": "my-mast"}, "build": mine}))
    model = load_model(path)
    assert model.name == "my-mast" and model.data["lift"]["h_max"] == 10000.0
    assert resolve_parameters(model, None, 10000.0, 500.0) == joint_parameters(model.data, 10000.0, 500.0)
    bad = tmp_path / "bad.toml"
    bad.write_text(dumps({"build": _bad(h_f=5000.0)}))
    result = CliRunner().invoke(main, ["modes", "--model", str(bad), "--height", "9000", "--load", "500"])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert result.output.strip().count("\n") == 0 and "bad.toml: build.h_f = 5000.0" in result.output


# -------------------------------------------------------------------- masts --
def test_masts_lists_every_build_as_json_and_shows_one():
    runner = CliRunner()
    entries = json.loads(runner.invoke(main, ["masts", "--json"]).output)
    builds = {e["name"]: e for e in entries if not e.get("kept")}
    assert set(builds) == set(BUILDS)
    e = builds["triplex-hilo-2.0t-8500"]
    assert {k: e[k] for k in ("type", "class", "stages", "h_min", "h_max", "rated_load")} == {
        "type": "triplex-hilo", "class": "2.0t", "stages": 3, "h_min": 0.0, "h_max": 8500.0, "rated_load": 2000.0}
    assert e["h_f"] == 2550.0 and builds["triplex-tele-2.0t-8500"]["h_f"] is None
    assert e["capacity"][0] == [7000.0, 2000.0] and e["capacity"][-1][0] == 8500.0
    kept = {e["name"] for e in entries if e.get("kept")}
    assert kept == {"triplex-hilo-1.6t", "triplex-hilo-2.0t", "triplex-hilo-2.0t-hd", "triplex-hilo-2.5t",
                    "triplex-tele-1.6t", "duplex-tele-1.6t"}
    for k in (e for e in entries if e.get("kept")):               # the kept masts' charts: the same rule
        assert k["capacity"] == capacity_chart(k["rated_load"], k["h_max"]), k["name"]
    assert next(e for e in entries if e["name"] == "triplex-hilo-1.6t")["capacity"][-1] == [11000.0, 1000.0]
    shown = runner.invoke(main, ["masts", "--show", "duplex-tele-2.0t-5400"])
    assert shown.exit_code == 0 and tomllib.loads(shown.output) == generated_model("duplex-tele-2.0t-5400")
    assert runner.invoke(main, ["masts", "--show", "nope"]).exit_code == 2


# ----------------------------------------------------------------- capacity --
def test_capacity_chart_rule_and_the_warning_above_it():
    chart = capacity_chart(1600.0, 11000.0)
    assert chart[0] == [7000.0, 1600.0] and chart[-1] == [11000.0, 1000.0]   # the thesis' 1000 kg at 11 m
    loads = [q for _, q in chart]
    assert loads == sorted(loads, reverse=True) and all(q % 50 == 0 for q in loads)
    assert allowed_load(chart, 4000.0) == 1600.0 and allowed_load(chart, 9200.0) == 1150.0
    assert allowed_load(chart, 11001.0) is None
    assert capacity_chart(2000.0, 4800.0) == [[4800.0, 2000.0]]
    model = load_model(None, [], mast="triplex-hilo-1.6t-11000")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        build_system(model, 11000.0, 1000.0)                 # on the chart: no warning
    with pytest.warns(CapacityWarning, match="load 1100 kg at 11000 mm is above the capacity chart"):
        system = build_system(model, 11000.0, 1100.0)
    assert system.load == 1100.0                             # still simulated


def test_kept_masts_have_charts_the_thesis_configurations_stay_on_them():
    """The six kept masts: a chart by the catalogue's rule, so their rated load at h_max warns (one
    line on the CLI); the thesis' Table 7.2 / 5.1 configurations (7, 9.5, 11 m x 0, 500, 1000 kg)
    do not."""
    from mastsway.model.library import mast_names

    for name in mast_names():
        model = load_model(None, [], mast=name)
        h_max, rated = model.data["lift"]["h_max"], model.data["mast"]["rated_load"]
        assert model.data["capacity"]["chart"] == capacity_chart(rated, h_max), name
        with pytest.warns(CapacityWarning, match=f"load {rated:g} kg at {h_max:g} mm is above"):
            build_system(model, h_max, rated)
    thesis = load_model()
    with warnings.catch_warnings():
        warnings.simplefilter("error", CapacityWarning)
        for h in (7000.0, 9500.0, 11000.0):
            for m in (0.0, 500.0, 1000.0):
                build_system(thesis, h, m)
    result = CliRunner().invoke(main, ["modes", "--height", "11000", "--load", "1600"])
    assert result.exit_code == 0, result.output
    lines = [ln for ln in result.output.splitlines() if "capacity" in ln]
    assert lines == ["mastsway: warning: built-in mast triplex-hilo-1.6t: load 1600 kg at 11000 mm is above the "
                     "capacity chart (1000 kg there); simulated anyway"]


# ------------------------------------------------------------- joint model --
def test_physical_joints_follow_overlap_and_load():
    model = load_model(None, [], mast="triplex-hilo-1.6t-11000")
    lo, hi = (joint_parameters(model.data, h, 500.0) for h in (7000.0, 11000.0))
    assert lo.kappa[1] > hi.kappa[1] and lo.kappa[2] > hi.kappa[2]          # overlap d(h) shrinks
    assert lo.kappa[0] == hi.kappa[0] and lo.kappa[3] == hi.kappa[3]
    light, heavy = (joint_parameters(model.data, 9500.0, m) for m in (0.0, 1000.0))
    assert heavy.kappa[1] > light.kappa[1]                                   # roller force stiffens
    assert all(c > 0 for c in heavy.c)
    assert resolve_parameters(model, None, 9500.0, 1000.0) == heavy         # the default set
    with pytest.raises(MastswayInputError, match="needs a mast build"):
        legacy = load_model(None, [])
        resolve_parameters(legacy, "physical", 9500.0, 1000.0)


def _f1(name, h, m):
    model = load_model(None, [], mast=name)
    return natural_modes(build_system(model, h, m), resolve_parameters(model, None, h, m)).frequencies[0]


def test_every_build_is_stable_and_its_first_frequency_falls_with_height():
    """At h_max with its chart's load there (and at an equal 500 kg): stable, 0.3-1.5 Hz (2.5 Hz), and
    within a type and class the taller build sways slower."""
    groups = {}
    for name, b in BUILDS.items():
        h = b["h_max"]
        f_chart = _f1(name, h, allowed_load(entry(name)["capacity"], h))
        f_equal = _f1(name, h, 500.0)
        assert 0.3 <= f_chart <= 1.5 and 0.3 <= f_equal <= 2.5, (name, f_chart, f_equal)
        groups.setdefault((b["type"], b["class"]), []).append((h, f_chart, f_equal))
    for key, rows in groups.items():
        rows.sort()
        for column in (1, 2):
            f = [r[column] for r in rows]
            assert all(np.diff(f) < 0), (key, column, f)


# -------------------------------------------------------------- calibration --
def test_calibration_reproduces_table_7_2_sway_within_stated_bounds():
    """The stored figures [f Hz, zeta, peak mm] are what the sway tests give now, with Table
    7.2's values and with the physical model (fit on all six, and with each left out)."""
    from importlib import resources

    from mastsway.catalogue.calibrate import Calibration
    from mastsway.model.joint_model import FIXED, default_constants

    stored = tomllib.loads(resources.files("mastsway").joinpath("data/joint_model.toml").read_text())
    cal = Calibration()
    constants = default_constants()
    assert {k: constants[k] for k in stored["constants"]} == stored["constants"]
    for row in stored["calibration"]:
        h, m = row["height"], row["load"]
        for key, figures in (("table_7_2", cal.table_7_2(h, m)), ("physical", cal.physical(h, m, constants)),
                             ("leave_one_out", cal.physical(h, m, {**row["leave_one_out_constants"], **FIXED}))):
            assert np.allclose(figures.as_list(), row[key], rtol=1e-3), (h, m, key)
        f72, z72, p72 = row["table_7_2"]
        f, z, p = row["physical"]
        assert abs(f / f72 - 1) < 0.15 and abs(p / p72 - 1) < 0.15 and 0.3 < z / z72 < 3, (h, m, row)
        f, z, p = row["leave_one_out"]
        assert abs(f / f72 - 1) < 0.15 and abs(p / p72 - 1) < 0.2 and 0.1 < z / z72 < 10, (h, m, row)
    # Table 7.2's own printed values give the thesis' sway: 0.468 Hz at 11 m, 1000 kg
    at_11 = next(r for r in stored["calibration"] if r["height"] == 11000.0 and r["load"] == 1000.0)
    assert math.isclose(at_11["table_7_2"][0], 0.468, abs_tol=0.005)


# ------------------------------------------------------------ fleet and docs --
def test_fleet_chart_resumes_and_skips_loads_above_the_chart(tmp_path, monkeypatch):
    from mastsway.catalogue import fleet

    cells = fleet.plan(["triplex-hilo-1.6t-11000"], (1.0,), (500.0, 1000.0, 1500.0))
    assert [(c.height, c.load) for c in cells] == [(11000.0, 500.0), (11000.0, 1000.0)]   # 1500 > chart
    rows = fleet.run_chart(cells[:1], tmp_path)
    assert len(rows) == 1 and rows[0]["peak_mm"] > 10 and rows[0]["settling_s"] > 0 and 0.3 < rows[0]["f1_hz"] < 1
    calls = []
    real = fleet.run_cell
    monkeypatch.setattr(fleet, "run_cell", lambda c, band=10.0, cap=120.0: calls.append(c) or real(c, band, cap))
    rows = fleet.run_chart(cells, tmp_path)
    assert calls == cells[1:] and len(rows) == 2                  # the first cell was not run again
    assert len(fleet.read_cells(tmp_path / "cells.csv")) == 2
    other = tmp_path / "dask"                             # the Dask path (run in this process)
    assert fleet.run_chart(cells[:1], other, scheduler="serial") == fleet.read_cells(other / "cells.csv")
    assert fleet.read_cells(other / "cells.csv")[0] == fleet.read_cells(tmp_path / "cells.csv")[0]
    t = np.linspace(0, 1, 11)
    assert fleet.settling_time(t, np.array([20.0] * 3 + [5.0] * 8), 10.0) == pytest.approx(0.3)
    assert fleet.settling_time(t, np.zeros(11), 10.0) == 0.0
    assert fleet.settling_time(t, np.full(11, 11.0), 10.0) == math.inf


def test_fleet_settling_extends_the_sway_up_to_its_cap_and_labels_every_cell(tmp_path):
    """A tall, lightly damped cell settles only after the script's 10 s: the sway is extended
    until it settles (numbers, not inf); with a cap below that it is "> cap"."""
    from mastsway.catalogue import fleet

    cell = fleet.Cell("triplex-hilo-2.0t-10500", 7900.0, 1000.0)
    row = fleet.run_cell(cell)
    assert 10.0 < row["settling_s"] < row["sway_s"] <= fleet.SETTLING_CAP, row
    short = fleet.run_cell(cell, cap=15.0)
    assert short["settling_s"] == math.inf and short["sway_s"] == 15.0
    assert short["peak_mm"] == pytest.approx(row["peak_mm"]) and short["f1_hz"] == row["f1_hz"]
    assert fleet.cell_label(short, "settling_s", False) == "> 15 s"
    assert fleet.cell_label(row, "f1_hz", False) == f"{row['f1_hz']:.2f}"
    assert fleet.cell_label(None, "peak_mm", True) == "above\nchart"
    assert fleet.cell_label(None, "peak_mm", False) == "not run"
    # resume: a cell not settled within a shorter sway than the cap is run again, a settled one not
    (tmp_path / "cells.csv").write_text(fleet._csv([short]))
    assert fleet.run_chart([cell], tmp_path, cap=15.0) == [short]
    assert fleet.run_chart([cell], tmp_path)[0]["settling_s"] == pytest.approx(row["settling_s"])
    assert fleet.draw_maps([row], tmp_path)[0].exists()


def test_every_command_in_docs_catalogue_runs(tmp_path, monkeypatch):
    import shlex
    from pathlib import Path

    text = (Path(__file__).parent.parent / "docs" / "catalogue.md").read_text()
    blocks = [b.split("```", 1)[0] for b in text.split("```sh\n")[1:]]
    commands = [ln.split("#")[0].strip() for b in blocks for ln in b.splitlines() if ln.startswith("mastsway ")]
    assert len(commands) >= 5
    monkeypatch.chdir(tmp_path)
    for cmd in commands:
        result = CliRunner().invoke(main, shlex.split(cmd)[1:])
        assert result.exit_code == 0, (cmd, result.output)
    assert (tmp_path / "fleet" / "table.csv").exists() and (tmp_path / "fleet" / "duplex-tele-2.0t-hd-4800.png").exists()


@pytest.mark.parametrize("name", ["triplex-tele-2.0t-hd-4800", "duplex-tele-1.6t-7500"])
def test_a_scenario_runs_on_a_build_of_each_type_at_h_max_and_its_chart_load(name):
    from mastsway.scenarios.run import run_scenario
    from mastsway.scenarios.spec import load_scenario

    model = load_model(None, [], mast=name)
    h = model.data["lift"]["h_max"]
    m = allowed_load(model.data["capacity"]["chart"], h)
    system = build_system(model, h, m)
    res = run_scenario(load_scenario("brake"), system, resolve_parameters(model, None, h, m))
    for marker, v in res.metrics.items():
        assert math.isfinite(v.peak_deflection) and abs(v.peak_deflection) > 0.0, marker


def test_bad_joint_model_and_capacity_tables_name_the_field(tmp_path):
    from mastsway.model.parameters import named_sets

    model = load_model(None, [], mast="triplex-tele-1.6t-8000")
    assert named_sets(model) == ["table-6.1", "physical"] and "physical" not in named_sets(load_model(None, []))
    with pytest.raises(MastswayInputError, match=r"joint_model\.roller_stiffness = -1\.0: must be > 0 \(N/mm\)"):
        load_model(None, ["joint_model.roller_stiffness=-1"], mast="triplex-tele-1.6t-8000")
    with pytest.raises(MastswayInputError, match=r"capacity\.chart = .*heights must ascend"):
        load_model(None, ["capacity.chart=[[8000, 1000], [7000, 1400]]"], mast="triplex-tele-1.6t-8000")
    soft = load_model(None, ["joint_model.bending_length=7.5"], mast="triplex-tele-1.6t-8000")
    assert resolve_parameters(soft, None, 8000.0, 500.0).kappa[1] < resolve_parameters(model, None, 8000.0, 500.0).kappa[1]


def test_internal_mode_estimates_print_no_linear_validity_warnings(tmp_path):
    """The fleet chart's f1 and the shaper's mode estimate are labels, not the linear model the
    user asked for: no `modes at ...: j2's damping` lines; `mastsway modes` still prints them."""
    import warnings

    from mastsway.export.commands import sway_mode
    from mastsway.model.loader import load_model
    from mastsway.model.parameters import resolve_parameters
    from mastsway.model.system import build_system

    point = ["--mast", "triplex-hilo-2.0t-10500", "--height", "10500", "--load", "1000"]
    modes = CliRunner().invoke(main, ["modes", *point])
    assert modes.exit_code == 0 and "mastsway: warning: modes at height=10500 mm" in modes.output
    result = CliRunner().invoke(main, ["chart", "--out", str(tmp_path / "f"), "--mast", "triplex-hilo-2.0t-10500",
                                       "--heights", "1", "--loads", "1000", "--workers", "1",
                                       "--settle-cap", "10", "--no-maps"])
    assert result.exit_code == 0, result.output
    assert "warning" not in result.output and "> 10" in result.output
    model = load_model(None, [], mast="triplex-hilo-2.0t-10500")
    system = build_system(model, 10500.0, 1000.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        f, zeta = sway_mode(system, resolve_parameters(model, None, 10500.0, 1000.0))
    assert 0.3 < f < 1.0 and 0 < zeta < 0.2


def test_fit_on_a_catalogue_build_recovers_its_stage_stiffness_and_damping(tmp_path):
    """synth a build's sway (its physical defaults, c3 moved up or down), then `fit --space
    default --method refine` on the build: it runs, fits to the noise, the stage stiffness comes
    back within 10 % and c3 follows its truth (the derived space keeps the build's c1, c2: with
    Table 7.1's c2 = 1 instead, c3 ends at its range's top for either truth and kappa3 is 20 % off)."""
    import json

    from mastsway.model.loader import load_model
    from mastsway.model.parameters import resolve_parameters

    point = ["--mast", "triplex-hilo-2.0t-8500", "--height", "8500", "--load", "1000"]
    truth = resolve_parameters(load_model(None, [], mast="triplex-hilo-2.0t-8500"), None, 8500.0, 1000.0).as_dict()
    found = {}
    for c3 in (8e7, 2e7):                                              # base c3 = 4.4e7
        rec = tmp_path / f"rec-{c3:g}.tsv"
        synth = CliRunner().invoke(main, ["synth", *point, "--set", f"c3={c3:g}", "--out", str(rec), "--seed", "1"])
        assert synth.exit_code == 0, synth.output
        out = tmp_path / f"fit-{c3:g}"
        fit = CliRunner().invoke(main, ["fit", str(rec), *point, "--space", "default", "--method", "refine",
                                        "--window", "4", "--out", str(out)])
        assert fit.exit_code == 0, fit.output
        result = json.loads((out / "result.json").read_text())
        est = result["parameters"]
        assert result["rms"] < 0.2                                      # the noise is 0.1 mm
        assert est["c2"] == pytest.approx(truth["c2"], rel=1e-2)       # kept at the build's value
        for name in ("kappa2", "kappa3"):
            assert abs(est[name] / truth[name] - 1) < 0.1, (c3, name, est[name], truth[name])
        lo, hi = result["confidence_intervals"]["c3"]
        assert lo <= c3 <= hi, (c3, lo, hi)
        found[c3] = est["c3"]
    # the high c3 is identified; the low one (beside c2 = 5.5e7) is undetermined in 4 s, but below
    assert abs(found[8e7] / 8e7 - 1) < 0.3 and found[2e7] < 0.5 * found[8e7], found
