"""Issue 9 for campaigns: a stored fit is reused only while its inputs are unchanged, keys are
unique, damaged files give one line, values that are not estimates are marked everywhere,
and the report escapes whatever the results folder holds (checked in headless Chromium)."""
from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mastsway.campaign.maps import FittedPoint, build_map
from mastsway.campaign.report import (Characteristics, FitTraces, characteristics_figure, fit_figure, render_html,
                                      report_data, write_report)
from mastsway.campaign.runner import run_campaign
from mastsway.campaign.spec import load_campaign
from mastsway.cli import main
from mastsway.errors import MastswayInputError

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CALLS: list[str] = []
AT_BOUND = {"h9500_m1000": ["c3"]}


def fake_fit(campaign_path: str, key: str, out: str) -> dict:
    """A known law of (h, m); c3 of the configurations in AT_BOUND sits on a bound, undetermined."""
    CALLS.append(key)
    h, m = (float(x[1:]) for x in key.split("_"))
    values = {"kappa1": 4e9 + 1e5 * m, "kappa3": 8e9 * (7000 / h) ** 2, "c3": 1e10 * (7000 / h) ** 4}
    return {"key": key, "height": h, "load": m, "parameters": values,
            "intervals": {n: [v * 0.9, v * 1.1] for n, v in values.items()}, "criterion": 1.5, "rms": 0.1,
            "at_bound": AT_BOUND.get(key, []), "undetermined": AT_BOUND.get(key, [])}


def write_campaign(folder: Path, configs, extra: str = "", window: float = 6.0, name: str = "trust demo") -> Path:
    text = (f'[campaign]\nname = "{name}"\n[fit]\nspace = "space.toml"\nwindow = {window}\n{extra}'
            '[maps]\nparameters = ["kappa1", "kappa3", "c3"]\nforms = ["interpolation", "polynomial"]\n')
    (folder / "space.toml").write_text("[space]\nkappa1 = [3e9, 5e9]\n")
    for h, m in configs:
        rec = folder / f"{h}_{m}.tsv"
        if not rec.exists():
            rec.write_text(f"recording {h} {m}")
        text += f'[[configuration]]\nheight = {h}\nload = {m}\nmeasurement = "{rec.name}"\n'
    (folder / "c.toml").write_text(text)
    return folder / "c.toml"


CONFIGS = [(h, m) for h in (7000, 9500, 11000) for m in (500, 1000)]


def test_a_stored_fit_is_reused_only_while_its_inputs_are_unchanged(tmp_path):
    path = write_campaign(tmp_path, CONFIGS)
    out = tmp_path / "out"
    notes: list[str] = []
    CALLS.clear()
    run_campaign(load_campaign(path), out, fake_fit, "serial", note=notes.append)
    assert len(CALLS) == 6 and any("fitting 6" in n for n in notes)
    CALLS.clear()
    run_campaign(load_campaign(path), out, fake_fit, "serial")
    assert CALLS == []                                                   # nothing changed: all reused
    (tmp_path / "9500_500.tsv").write_text("a new recording of the same configuration")
    run_campaign(load_campaign(path), out, fake_fit, "serial", note=notes.append)
    assert CALLS == ["h9500_m500"] and any("h9500_m500: its recording" in n for n in notes)
    CALLS.clear()
    (tmp_path / "space.toml").write_text("[space]\nkappa1 = [3e9, 6e9]\n")  # the space changed
    run_campaign(load_campaign(path), out, fake_fit, "serial")
    assert len(CALLS) == 6
    CALLS.clear()
    run_campaign(load_campaign(write_campaign(tmp_path, CONFIGS, window=5.0)), out, fake_fit, "serial")
    assert len(CALLS) == 6                                               # the window changed
    CALLS.clear()
    run_campaign(load_campaign(write_campaign(tmp_path, CONFIGS, window=5.0)), out, fake_fit, "serial")
    assert CALLS == []
    text = path.read_text().replace("[fit]", '[fit]\n', 1).replace('name = "trust demo"',
                                                                   'name = "trust demo"\nsets = ["clearance.alpha=0.3"]')
    path.write_text(text)
    run_campaign(load_campaign(path), out, fake_fit, "serial")
    assert len(CALLS) == 6                                               # the model changed


@pytest.mark.parametrize("damage", ["{", '{"key": "h7000_m500"}', "[1, 2]", ""])
def test_a_damaged_fit_file_is_fitted_again_and_named_by_the_report(tmp_path, damage):
    path = write_campaign(tmp_path, CONFIGS)
    out = tmp_path / "out"
    run_campaign(load_campaign(path), out, fake_fit, "serial")
    (out / "fits" / "h7000_m500.json").write_text(damage)
    with pytest.raises(MastswayInputError, match=r"h7000_m500\.json: not a readable campaign fit"):
        report_data(out)
    notes: list[str] = []
    CALLS.clear()
    run_campaign(load_campaign(path), out, fake_fit, "serial", note=notes.append)
    assert CALLS == ["h7000_m500"] and any("not a readable campaign fit" in n for n in notes)
    assert report_data(out).rows[0].key == "h7000_m500"


def test_report_command_on_a_damaged_results_folder_is_one_line(tmp_path):
    out = tmp_path / "out"
    run_campaign(load_campaign(write_campaign(tmp_path, CONFIGS)), out, fake_fit, "serial")
    (out / "maps" / "polynomial.loo.json").write_text('{"predictions": [{"height": 1}], "skipped": []}')
    result = CliRunner().invoke(main, ["report", str(out)])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert result.stderr.strip().splitlines() == [result.stderr.strip()]
    assert "polynomial.loo.json" in result.stderr


@pytest.mark.parametrize("configs, message", [
    ([("7000", "500"), ("7000.0000000001", "500")], r"configuration\[1\]: height = 7000.0000000001 mm.* "
                                                    r"duplicates configuration\[0\].*both key h7000_m500"),
    ([("11000", "1000"), ("11000", "1000.0000001")], r"duplicates configuration\[0\]"),
])
def test_configurations_that_share_a_key_are_an_error(tmp_path, configs, message):
    text = ""
    for i, (h, m) in enumerate(configs):
        (tmp_path / f"{i}.tsv").write_text("x")
        text += f'[[configuration]]\nheight = {h}\nload = {m}\nmeasurement = "{i}.tsv"\n'
    (tmp_path / "c.toml").write_text(text)
    with pytest.raises(MastswayInputError, match=message):
        load_campaign(tmp_path / "c.toml")


def test_campaign_naming_a_missing_absolute_path_is_one_line(tmp_path):
    (tmp_path / "c.toml").write_text('[[configuration]]\nheight = 7000\nload = 0\n'
                                     'measurement = "/nonexistent/rec.tsv"\n')
    result = CliRunner().invoke(main, ["campaign", "run", str(tmp_path / "c.toml")])
    assert result.exit_code == 2 and "Traceback" not in result.output, result.output
    assert "measurement = '/nonexistent/rec.tsv': file /nonexistent/rec.tsv does not exist" in result.stderr


def test_campaign_marker_map_giving_one_recorded_marker_twice_is_an_error(tmp_path):
    (tmp_path / "a.tsv").write_text("x")
    (tmp_path / "c.toml").write_text('[[configuration]]\nheight = 7000\nload = 0\nmeasurement = "a.tsv"\n'
                                     'markers = { mast_frame = "M1", inner_guide = "M1" }\n')
    with pytest.raises(MastswayInputError, match="'M1' is given for mast_frame and inner_guide"):
        load_campaign(tmp_path / "c.toml")


def test_values_on_a_bound_or_undetermined_are_marked_in_every_table(tmp_path):
    out = tmp_path / "out"
    lines: list[str] = []
    run_campaign(load_campaign(write_campaign(tmp_path, CONFIGS)), out, fake_fit, "serial",
                 on_row=lambda r: lines.append(str(r.flags("c3"))))
    table = {(r["height_mm"], r["load_kg"]): r for r in csv.DictReader(open(out / "table.csv"))}
    assert table[("9500.0", "1000.0")]["c3_flag"] == "at_bound;undetermined"
    assert table[("9500.0", "500.0")]["c3_flag"] == "" and table[("9500.0", "1000.0")]["kappa1_flag"] == ""
    md = (out / "table.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| 9.5 | 1000 |"))
    c3 = 1e10 * (7000 / 9500) ** 4
    assert f"{c3:.3g}‡?" in row and md.count("‡?") == 1 and "on a bound of the parameter space" in md
    page = render_html(report_data(out))
    assert page.count('class="flagged"') == 1 and 'title="at bound, undetermined"' in page
    assert "these values are not estimates" in page


def test_report_title_last_line_and_colours(tmp_path):
    out = tmp_path / "out"
    run_campaign(load_campaign(write_campaign(tmp_path, CONFIGS, name="Mast RRE 2016")), out, fake_fit, "serial")
    data = report_data(out)
    assert data.title == "Mast RRE 2016: campaign report"
    page = render_html(data)
    assert "<h1>Mast RRE 2016: campaign report</h1>" in page and "not checked" not in page
    assert '<p id="render-check">' in page and "images embedded" in page
    t = np.linspace(0, 6, 50)
    fig = fit_figure(FitTraces("k", "k", t, {"mast_frame": np.sin(t)}, t, {"mast_frame": np.sin(t)}))
    measured, simulated = fig.axes[0].get_lines()
    assert measured.get_color() != simulated.get_color()
    chars = [Characteristics(f"h{h}", h, m, "mast_frame", (1.0, 0.05, 10.0), (1.1, 0.04, 11.0))
             for h, m in CONFIGS]
    fig = characteristics_figure(chars, "mast_frame")
    for ax in fig.axes:
        labels = {line.get_label(): line.get_color() for line in ax.get_lines()}
        meas = {c for label, c in labels.items() if label.endswith("measured")}
        sim = {c for label, c in labels.items() if label.endswith("simulated")}
        assert meas and sim and not meas & sim


HOSTILE = "<img src=x onerror=document.body.setAttribute('data-pwned',1)>"


def hostile_results(folder: Path) -> Path:
    """A results folder whose file names and stored names are script."""
    out = folder / "out"
    run_campaign(load_campaign(write_campaign(folder, CONFIGS)), out, fake_fit, "serial")
    fit = json.loads((out / "fits" / "h7000_m500.json").read_text())
    fit["parameters"][HOSTILE] = 1.0
    fit["key"] = HOSTILE
    (out / "fits" / "h7000_m500.json").write_text(json.dumps(fit))
    pts = [FittedPoint(h, m, {"kappa1": 4e9 + m, "c3": 1e10 * h}) for h, m in CONFIGS]
    build_map(pts, "polynomial", ("kappa1", "c3")).save(out / "maps" / f"{HOSTILE}.json")
    loo = json.loads((out / "maps" / "polynomial.loo.json").read_text())
    loo["skipped"] = [HOSTILE]
    loo["predictions"][0]["sway_failure"] = HOSTILE + '"><b>'
    loo["predictions"][0]["sway_rms_mm"] = None
    (out / "maps" / f"{HOSTILE}.loo.json").write_text(json.dumps(loo))
    return out


def test_report_escapes_names_from_the_results_folder(tmp_path):
    page = render_html(report_data(hostile_results(tmp_path)))
    assert HOSTILE not in page and "<img src=x" not in page
    assert "&lt;img src=x onerror=document.body.setAttribute(&#x27;data-pwned&#x27;,1)&gt;" in page


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed (Debian: apt-get install chromium)")
def test_hostile_names_do_not_run_in_a_real_browser(tmp_path):
    page = write_report(report_data(hostile_results(tmp_path)), tmp_path / "report.html")
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={tmp_path / 'prof'}",
           "--virtual-time-budget=5000", "--dump-dom", page.as_uri()]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
    assert run.returncode == 0, run.stderr[-2000:]
    dom = run.stdout
    assert "<body" in dom and "data-pwned" not in dom.split("<body", 1)[1].split(">", 1)[0]
    assert 'src="x"' not in dom                                 # no <img> element was made of a name
    assert "onerror=document.body.setAttribute" in dom          # the name is shown, as text
    n = dom.count('class="plot"')
    assert n > 0 and f"images {n}/{n} rendered" in dom


def test_dask_task_errors_are_one_line_without_worker_tracebacks(tmp_path):
    """A configuration whose fit fails on a Dask worker: `campaign run` ends with the one-line
    error, and no worker log ("Compute Failed", a traceback) comes before it."""
    (tmp_path / "a.tsv").write_text("not a recording\n")
    (tmp_path / "b.tsv").write_text("not a recording\n")
    (tmp_path / "c.toml").write_text(
        '[maps]\nforms = ["interpolation"]\nparameters = ["kappa1"]\n'
        + "".join(f'[[configuration]]\nheight = {h}\nload = {m}\nmeasurement = "{f}"\n'
                  for h, m, f in ((7000, 0, "a.tsv"), (7000, 1000, "b.tsv"), (11000, 0, "a.tsv"),
                                  (11000, 1000, "b.tsv"))))
    run = subprocess.run([sys.executable, "-m", "mastsway", "campaign", "run", str(tmp_path / "c.toml"),
                          "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=240)
    assert run.returncode == 2, run.stderr[-3000:]
    lines = [line for line in run.stderr.splitlines() if not line.startswith("campaign: ")]
    assert len(lines) == 1 and lines[0].startswith("mastsway: error: "), run.stderr
    assert "a.tsv" in lines[0] or "b.tsv" in lines[0]
    assert "Compute Failed" not in run.stderr and "Traceback" not in run.stderr
