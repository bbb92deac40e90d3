"""`mastsway tune` in a real headless Chromium (playwright): the page loads, a slider
moves the curve and J, "fit from here" ends where `mastsway fit --method refine`
ends, "save" writes a parameter set, and two tabs with a refine cancelled half-way
leave the app responsive and its store intact.

Skipped only when Chromium is absent (CI installs it with apt).  The latency from
a slider's release to the new curves is printed (``-s``) and kept in the test
report's properties; ``benchmarks/bench_tune.py`` measures it on its own.
"""
import json
import shutil
import sqlite3
import statistics
from pathlib import Path

import pytest
from click.testing import CliRunner

from mastsway.cli import main
from mastsway.model.parameter_set import read_parameter_set
from tests.tuner_helpers import H, M, MARKERS, WINDOW, tune_args, tune_server, write_measurement

CHROMIUM = "/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else shutil.which("chromium")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed "
                                                         "(Debian: apt-get install chromium)")
FAR = {"kappa1": 3.6e9, "kappa2": 2.3e9, "kappa3": 3e8, "c3": 2e7}   # far from the truth
SLOW_WINDOW = 9.0                                                    # s
SETTLED = "window.tuner && tuner.simCount > 0 && !tuner.inFlight && !tuner.pending"


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tune-browser")
    write_measurement(folder)
    return folder


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield b
        b.close()


@pytest.fixture(scope="module")
def server(folder):
    with tune_server(tune_args(folder, "--out", str(folder / "out"))) as s:
        yield s


def open_page(browser, url):
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    errors = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.goto(url)
    page.wait_for_function(SETTLED, timeout=60_000)
    page.js_errors = errors
    return page


def type_value(page, name, value):
    page.fill(f"#box-{name}", repr(value))
    page.press(f"#box-{name}", "Enter")
    page.wait_for_function(f"{SETTLED} && tuner.lastSim.parameters.{name} === {value!r}")


def test_page_loads_and_a_slider_moves_the_curve_and_J(browser, server, record_property):
    page = open_page(browser, server.url)
    assert page.title() == "mastsway tune"
    assert page.locator(".slider").count() == 4            # kappa1, kappa2, kappa3, c3
    assert "log" in page.eval_on_selector("#range-c3", "e => e.closest('.slider').textContent")
    J0 = page.inner_text("#J")
    trace0 = page.evaluate("tuner.lastSim.markers.mast_frame")
    canvas0 = page.evaluate("document.getElementById('plot-mast_frame').toDataURL()")
    kappa2 = page.evaluate("tuner.values.kappa2")
    page.focus("#range-kappa2")
    for _ in range(12):                                    # 12 slider steps, each released
        page.keyboard.press("ArrowRight")
        page.wait_for_function(SETTLED)
    page.wait_for_function(f"{SETTLED} && tuner.lastSim.parameters.kappa2 === tuner.values.kappa2")
    assert page.evaluate("tuner.values.kappa2") > kappa2
    assert page.inner_text("#J") != J0
    assert page.evaluate("tuner.lastSim.markers.mast_frame") != trace0
    assert page.evaluate("document.getElementById('plot-mast_frame').toDataURL()") != canvas0
    shown = float(page.inner_text("#J"))
    assert shown == pytest.approx(page.evaluate("tuner.lastSim.J"), rel=1e-4)
    page.wait_for_function("tuner.sensitivity !== null")
    assert page.locator("#sensitivity .bar").count() == 4
    latencies = page.evaluate("tuner.latencies")
    assert len(latencies) >= 10
    median = statistics.median(latencies)
    record_property("slider_release_to_curves_ms_median", round(median, 1))
    print(f"\nslider release -> new curves: median {median:.1f} ms, "
          f"max {max(latencies):.1f} ms over {len(latencies)} releases")
    assert not page.js_errors
    page.close()


def test_fit_from_here_ends_where_fit_refine_ends(browser, server, folder, tmp_path):
    page = open_page(browser, server.url)
    type_value(page, "kappa3", 1.5e9)
    type_value(page, "c3", 3e8)
    page.click("#fit")
    page.wait_for_function("tuner.refine && tuner.refine.state === 'done'", timeout=120_000)
    status = page.evaluate("tuner.refine")
    result = status["result"]["parameters"]
    page.wait_for_function(f"{SETTLED} && tuner.lastSim.parameters.c3 === {result['c3']!r}")
    for name in ("kappa1", "kappa2", "kappa3", "c3"):          # loaded back into the sliders
        assert page.evaluate(f"tuner.values.{name}") == result[name]
    start = status["start"]
    assert start["kappa3"] == 1.5e9 and start["c3"] == 3e8
    sets = [a for n, v in start.items() for a in ("--set", f"{n}={v!r}")]
    out = tmp_path / "fit"
    cli = CliRunner().invoke(main, [
        "fit", str(folder / "meas.csv"), "--sway-csv", "--height", str(H), "--load", str(M),
        "--params", "table-7.2", *sets, "--space", str(folder / "space.toml"),
        "--window", str(WINDOW), "--markers", MARKERS, "--method", "refine",
        "--workers", "1", "--no-progress", "--out", str(out)])
    assert cli.exit_code == 0, cli.output
    fitted = json.loads((out / "result.json").read_text())
    assert fitted["parameters"] == result                       # to the last digit
    assert float(page.inner_text("#J")) == pytest.approx(fitted["criterion"], rel=1e-4)
    page.close()


def test_save_writes_a_parameter_set(browser, server, folder):
    page = open_page(browser, server.url)
    type_value(page, "kappa1", 4.4e9)
    page.fill("#save-name", "from-browser")
    page.click("#save")
    page.wait_for_function("document.getElementById('save-text').textContent.startsWith('saved')")
    path = Path(page.evaluate("tuner.saved.path"))
    assert path == folder / "out" / "from-browser.toml"
    saved = read_parameter_set(path)
    for name, value in page.evaluate("tuner.values").items():
        assert saved.values[name] == value
    assert server.shows("saved"), server.terminal
    page.close()


def test_out_of_bounds_typed_value_gives_a_message_on_the_page_and_terminal(browser, server):
    page = open_page(browser, server.url)
    before = page.evaluate("tuner.lastSim.J")
    page.fill("#box-kappa1", "9e12")
    page.press("#box-kappa1", "Enter")
    page.wait_for_selector(".slider[data-name=kappa1] .error:not(.hidden)")
    message = page.inner_text(".slider[data-name=kappa1] .error")
    assert "outside the bounds" in message and "kappa1" in message
    assert page.is_visible("#banner") and "outside the bounds" in page.inner_text("#banner-text")
    assert page.evaluate("tuner.lastSim.J") == before              # nothing simulated
    page.wait_for_timeout(200)
    assert any(line.startswith("mastsway: error: kappa1 = 9e+12") for line in server.lines)
    type_value(page, "kappa1", 4.0e9)                              # and the page goes on
    assert not page.is_visible(".slider[data-name=kappa1] .error")
    page.close()


def test_two_tabs_and_a_refine_cancelled_half_way(browser, tmp_path):
    """A slow refine: a 9 s window and the Rosenbrock at rtol 1e-8 (~60 ms per
    simulation, a refine from far away of ~130 simulations runs for about ten
    seconds), so tab B sees tab A's refine, simulates during it, and cancels it; the
    store stays whole and the app goes on."""
    write_measurement(tmp_path, window=SLOW_WINDOW)
    out = tmp_path / "slow"
    args = tune_args(tmp_path, "--set", "solver.fit_rtol=1e-8", "--set", "solver.fit_method=rosenbrock",
                     "--out", str(out), window=SLOW_WINDOW)
    with tune_server(args) as s:
        a, b = open_page(browser, s.url), open_page(browser, s.url)
        for name, value in FAR.items():
            type_value(a, name, value)
        a.click("#fit")
        b.wait_for_function("tuner.refine && tuner.refine.state === 'running' "
                            "&& tuner.refine.simulations >= 12", timeout=60_000)
        assert b.is_disabled("#fit") and "running" in b.inner_text("#progress-text")
        J_b = b.evaluate("tuner.lastSim.J")
        b.focus("#range-kappa1")
        b.keyboard.press("ArrowRight")                              # tab B stays responsive
        b.wait_for_function(f"{SETTLED} && tuner.lastSim.J !== {J_b!r}")
        assert b.evaluate("tuner.refine.state") == "running"        # still half-way
        b.click("#cancel")
        for page in (a, b):
            page.wait_for_function("tuner.refine.state === 'cancelled'", timeout=30_000)
            assert "cancelled" in page.inner_text("#progress-text")
        status = a.evaluate("tuner.refine")
        for name, value in FAR.items():                             # a cancelled fit moves nothing
            assert a.evaluate(f"tuner.values.{name}") == value
        with sqlite3.connect(out / "evaluations.sqlite") as con:
            assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
            rows = con.execute("SELECT COUNT(*), MIN(ok), MIN(n) FROM evaluations").fetchone()
        assert 12 <= rows[0] <= status["simulations"] and rows[1] == 1 and rows[2] > 100
        type_value(a, "kappa2", 2.0e9)                              # both tabs go on working
        type_value(b, "kappa2", 1.9e9)
        a.click("#fit")                                             # and a new refine can start
        a.wait_for_function("tuner.refine.state === 'running'")
        a.click("#cancel")
        a.wait_for_function("tuner.refine.state === 'cancelled'", timeout=30_000)
        assert not a.js_errors and not b.js_errors
        assert "Traceback" not in s.terminal
        a.close()
        b.close()


def test_a_recording_that_does_not_load_shows_on_the_page_and_another_can_be_loaded(
        browser, server, folder):
    page = open_page(browser, server.url)
    if not page.evaluate("document.getElementById('recording-box').open"):
        page.click("#recording-box summary")
    page.fill("#recording-form input[name=path]", str(folder / "missing.tsv"))
    page.uncheck("#recording-form input[name=sway_csv]")
    page.click("#recording-form button[type=submit]")
    page.wait_for_selector("#banner:not(.hidden)")
    assert "missing.tsv" in page.inner_text("#banner-text")
    page.wait_for_timeout(200)
    assert any(line.startswith("mastsway: error: ") and "missing.tsv" in line for line in server.lines)
    page.fill("#recording-form input[name=path]", str(folder / "meas.csv"))
    page.check("#recording-form input[name=sway_csv]")
    page.click("#recording-form button[type=submit]")
    page.wait_for_function(f"{SETTLED} && tuner.info.error === null && tuner.simCount > 1")
    assert not page.is_visible("#banner") and page.inner_text("#J") != "–"
    assert not page.js_errors
    page.close()
