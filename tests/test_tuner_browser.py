"""`mastsway tune` in a real headless Chromium (playwright): the page loads, a slider
moves the curve and J, "fit from here" ends where `mastsway fit --method refine`
ends, "save" writes a parameter set, and two tabs with a refine cancelled half-way
leave the app responsive and its store intact; the printed URL carries the token,
and a page of another origin or a DNS-rebound name gets nothing done.

Skipped only when Chromium is absent (CI installs it with apt).  The latency from
a slider's release to the new curves is printed (``-s``) and kept in the test
report's properties; ``benchmarks/bench_tune.py`` measures it on its own.
"""
import http.client
import json
import re
import shutil
import sqlite3
import statistics
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import urlsplit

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
REBOUND = "rebound.test"              # resolved to 127.0.0.1 by Chromium, as DNS rebinding does


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tune-browser")
    write_measurement(folder)
    return folder


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=[
            "--no-sandbox", f"--host-resolver-rules=MAP {REBOUND} 127.0.0.1"])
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
    page.wait_for_url(lambda u: "token=" not in u)     # the cookie is set, the token gone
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


def test_saving_over_an_existing_file_asks_first(browser, server, folder):
    page = open_page(browser, server.url)
    path = folder / "out" / "twice.toml"
    page.fill("#save-name", "twice")
    page.click("#save")
    page.wait_for_function("document.getElementById('save-text').textContent.startsWith('saved')")
    first = path.read_text()
    type_value(page, "kappa1", 4.3e9)
    asked = []

    def answer(dialog, accept):
        asked.append(dialog.message)
        dialog.accept() if accept else dialog.dismiss()

    page.once("dialog", lambda d: answer(d, False))
    page.click("#save")
    page.wait_for_function("document.getElementById('save-text').textContent === 'not saved'")
    assert path.read_text() == first and "exists" in asked[0] and "twice.toml" in asked[0]
    page.once("dialog", lambda d: answer(d, True))
    page.click("#save")
    page.wait_for_function("tuner.saved.parameters.kappa1 === 4.3e9")
    assert len(asked) == 2 and read_parameter_set(path).values["kappa1"] == 4.3e9
    assert not page.js_errors
    page.close()


def _ask(port, method, path, headers, body=None):
    con = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    con.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
    for k, v in headers.items():
        con.putheader(k, v)
    con.endheaders(body)
    reply = con.getresponse()
    status, text = reply.status, reply.read().decode()
    con.close()
    return status, text


def test_the_printed_url_carries_the_token_and_the_socket_is_guarded(server):
    url = urlsplit(server.url)
    assert url.hostname == "127.0.0.1" and re.fullmatch(r"token=[\w-]{43}", url.query), server.url
    token, host = url.query.split("=", 1)[1], {"Host": url.netloc}
    assert _ask(url.port, "GET", "/api/state", host)[0] == 403
    assert _ask(url.port, "GET", "/api/state", {"Host": f"{REBOUND}:{url.port}",
                                                "X-Mastsway-Token": token})[0] == 403
    assert _ask(url.port, "GET", "/api/state", {**host, "X-Mastsway-Token": token})[0] == 200
    status, text = _ask(url.port, "POST", "/api/simulate", {   # refused before the body comes
        **host, "X-Mastsway-Token": token, "Content-Type": "application/json",
        "Content-Length": str(300 << 20)}, b"{}")
    assert status == 413 and "over" in json.loads(text)["error"]
    status, text = _ask(url.port, "GET", f"/?{url.query}", host)
    assert status == 200 and 'content="0;url=/"' in text


ATTACK = """<!doctype html><title>elsewhere</title><body>
<form id="f" method="POST" enctype="text/plain" target="sink" action="TUNER/api/save">
<input name='{"parameters": {}, "name": "form", "x": "' value='"}'></form>
<iframe name="sink"></iframe>
<script>
window.done = (async () => {
  const out = {};
  const post = (path, body, type, mode = "no-cors") => fetch("TUNER" + path, {method: "POST",
    mode, credentials: "include", headers: {"Content-Type": type}, body: JSON.stringify(body)});
  await post("/api/save", {parameters: {}, name: "nocors"}, "text/plain");
  await post("/api/recording", {path: "SECRET"}, "text/plain");
  await post("/api/refine", {parameters: {}}, "text/plain");
  try { await post("/api/save", {parameters: {}, name: "cors"}, "application/json", "cors"); out.cors = "sent"; }
  catch (e) { out.cors = "blocked"; }
  try { out.read = await (await fetch("TUNER/api/state", {credentials: "include"})).text(); }
  catch (e) { out.read = "blocked"; }
  document.getElementById("f").submit();
  await new Promise((r) => setTimeout(r, 500));
  return out;
})();
</script>"""


def test_a_page_of_another_origin_or_a_rebound_name_gets_nothing_done(browser, server, folder):
    """The tuner's cookie is set (its own tab is open); a page served from another port of
    127.0.0.1 (the same site, so the SameSite=Strict cookie goes along) posts to the API with
    and without CORS and submits a form, and a DNS-rebound name asks for the state."""
    context = browser.new_context()
    own = context.new_page()
    own.goto(server.url)
    own.wait_for_url(lambda u: "token=" not in u)
    own.wait_for_function(SETTLED, timeout=60_000)
    tuner = f"http://127.0.0.1:{urlsplit(server.url).port}"
    secret = folder / "secret.csv"
    secret.write_text((folder / "meas.csv").read_text())
    page_text = ATTACK.replace("TUNER", tuner).replace("SECRET", str(secret)).encode()

    class Attacker(BaseHTTPRequestHandler):
        def do_GET(self):
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.end_headers()
            self.wfile.write(page_text)

        def log_message(self, *args):
            pass

    evil = ThreadingHTTPServer(("127.0.0.1", 0), Attacker)
    threading.Thread(target=evil.serve_forever, daemon=True).start()
    try:
        page = context.new_page()
        page.goto(f"http://127.0.0.1:{evil.server_address[1]}/")
        out = page.evaluate("window.done")
        page.close()
    finally:
        evil.shutdown()
    assert out["cors"] == "blocked" and out["read"] == "blocked"
    for name in ("form", "nocors", "cors"):
        assert not (folder / "out" / f"{name}.toml").exists(), name
    state = own.evaluate("fetch('/api/state').then((r) => r.json())")
    assert state["recording"]["path"] != str(secret)
    assert own.evaluate("fetch('/api/refine').then((r) => r.json())")["state"] in ("idle", "done",
                                                                                 "cancelled")
    rebound = context.new_page()
    reply = rebound.goto(f"http://{REBOUND}:{urlsplit(server.url).port}/api/state?"
                         f"{urlsplit(server.url).query}")
    assert reply.status == 403 and "host" in reply.json()["error"]
    context.close()


def test_the_url_opened_from_a_link_on_another_site_works_and_survives_a_reload(browser, server):
    """A 303 would lose the SameSite=Strict cookie here (Chromium: a redirect, and every
    reload after it, of a navigation another site started)."""
    context = browser.new_context()
    page = context.new_page()
    page.route("http://elsewhere.test/", lambda route: route.fulfill(
        content_type="text/html", body=f'<a id="go" href="{server.url}">the tuner</a>'))
    page.goto("http://elsewhere.test/")
    page.click("#go")
    page.wait_for_url(lambda u: u.startswith("http://127.0.0.1") and "token=" not in u)
    page.wait_for_function(SETTLED, timeout=60_000)
    page.reload()
    page.wait_for_function(SETTLED, timeout=60_000)
    assert page.title() == "mastsway tune"
    context.close()
