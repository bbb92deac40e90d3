"""`mastsway tune` without a browser: the app's simulate endpoint against SwayCheckpoint,
bad input as one-line messages (page and terminal), a refine cancelled half-way,
parameter-set files, and the fit set-up object that `fit` and `tune` share."""
import json
import math
import sqlite3
import time

import numpy as np
import pytest
from click.testing import CliRunner
from starlette.testclient import TestClient

from mastsway.cli import main
from mastsway.identification.criterion import Criterion
from mastsway.identification.problem import FitSetup
from mastsway.identification.search import fit
from mastsway.identification.store import EvaluationStore
from mastsway.model.loader import PARAMETER_NAMES
from mastsway.model.parameter_set import (format_parameter_set, read_parameter_set,
                                          write_parameter_set)
from mastsway.model.parameters import Parameters
from mastsway.model.system import build_system
from mastsway.simulation.checkpoint import SwayCheckpoint
from mastsway.tuner.app import create_app
from mastsway.tuner.session import RecordingRequest, TuneSession
from tests.tuner_helpers import H, M, MARKERS, WINDOW, write_measurement

TOKEN, PORT = "test-token-0123456789", 8765      # no socket: the TestClient calls the app
ORIGIN = f"http://127.0.0.1:{PORT}"
from mastsway.errors import MastswayInputError


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tune")
    write_measurement(folder)
    return folder


@pytest.fixture(scope="module")
def setup(folder):
    criterion = Criterion.from_options(MARKERS, WINDOW, fit_offset=False)
    return FitSetup.create(H, M, criterion=criterion, params="table-7.2",
                           space=folder / "space.toml").calibrate()


@pytest.fixture()
def app(setup, folder, tmp_path):
    log: list[str] = []
    session = TuneSession(setup, tmp_path / "out", log.append)
    assert session.load(RecordingRequest(str(folder / "meas.csv"), sway_csv=True)) is None
    with TestClient(create_app(session, TOKEN, PORT), base_url=ORIGIN,
                    headers={"X-Mastsway-Token": TOKEN}) as client:
        yield client, session, log
    session.close()


def test_simulate_endpoint_returns_the_sway_test_traces_to_the_last_digit(app, setup):
    client, session, _ = app
    given = {"kappa1": 4.4e9, "kappa2": 1.6e9, "kappa3": 1.3e9, "c3": 3.3e8}
    reply = client.post("/api/simulate", json={"parameters": given})
    assert reply.status_code == 200
    data = reply.json()
    values = {**session.start_values(), **given}
    test = SwayCheckpoint(build_system(setup.config.model(), H, M))   # the calibrated fit tolerance
    trace = test.run(Parameters.from_dict(values, setup.base), duration=setup.config.duration)
    assert np.array_equal(np.array(data["time"]), trace.time)
    for marker, x in trace.deflection.items():
        assert np.array_equal(np.array(data["markers"][marker]), x), marker
    objective = session.problem.objective
    assert data["J"] == objective.value(trace).J
    assert data["parameters"] == values
    # the page shows the calibrated fit tolerance, the one these traces ran at
    assert session.describe()["rtol"] == setup.config.solver.fit_rtol == test.rtol


def test_analysis_gives_f_zeta_A_and_a_gradient_that_vanishes_at_the_fit(app, setup):
    client, session, _ = app
    far = {"kappa1": 3.6e9, "kappa2": 2.3e9, "kappa3": 3e8, "c3": 2e7}
    reply = client.post("/api/analysis", json={"parameters": far}).json()
    chars = reply["characteristics"]
    assert set(chars) == {"mast_frame", "middle_guide", "inner_guide"}
    assert all(0.2 < c["f"] < 1.0 and 0 < c["zeta"] < 0.5 for c in chars.values())  # ~0.5 Hz sway
    assert chars["inner_guide"]["A"] > chars["mast_frame"]["A"] > 0     # deflection grows upwards
    far_gradient = reply["sensitivity"]["gradient"]
    assert max(reply["sensitivity"]["relative"].values()) == 1.0
    best = session.problem.run("refine", workers=1, space=setup.start_at(far)).parameters
    at_fit = client.post("/api/analysis", json={"parameters": {n: best[n] for n in far}}).json()
    assert max(abs(g) for g in at_fit["sensitivity"]["gradient"].values()) \
        < 1e-2 * max(abs(g) for g in far_gradient.values())


@pytest.mark.parametrize("given, words", [
    ({"kappa1": 9e12}, ["kappa1", "9e+12", "outside the bounds", "3.5e+09 .. 5e+09"]),
    ({"kappa9": 1.0}, ["kappa9", "unknown"]),
    ({"c3": "soft"}, ["c3", "not a number"]),
    ({"c1": 5.0}, ["c1", "fixed at 1"]),
])
def test_bad_values_are_one_line_on_the_page_and_the_terminal(app, given, words):
    client, _, log = app
    reply = client.post("/api/simulate", json={"parameters": given})
    assert reply.status_code == 400
    message = reply.json()["error"]
    assert "\n" not in message and all(w in message for w in words), message
    assert log[-1] == f"mastsway: error: {message}"
    assert client.post("/api/simulate", json={"parameters": {}}).status_code == 200  # still up


def test_a_recording_that_does_not_load_leaves_the_page_alive(app, folder):
    client, session, log = app
    reply = client.post("/api/recording", json={"path": str(folder / "nothing.tsv")})
    assert reply.status_code == 400 and "nothing.tsv" in reply.json()["error"]
    assert log[-1].startswith("mastsway: error: ") and "nothing.tsv" in log[-1]
    state = client.get("/api/state").json()
    assert state["measured"] is None and "nothing.tsv" in state["error"]
    simulated = client.post("/api/simulate", json={"parameters": {}})
    assert simulated.status_code == 400 and "nothing.tsv" in simulated.json()["error"]
    good = client.post("/api/recording", json={"path": str(folder / "meas.csv"), "sway_csv": True})
    assert good.status_code == 200 and good.json()["error"] is None
    assert client.post("/api/simulate", json={"parameters": {}}).status_code == 200


def test_a_marker_map_naming_no_marker_is_reported(app, tmp_path):
    from mastsway.identification.synthetic import synthesize_recording

    client, _, log = app
    path = tmp_path / "m11.tsv"
    synthesize_recording(path, H, M, {"c3": 1.2e9}, sets=("solver.rtol=1e-3",), params="table-7.2")
    reply = client.post("/api/recording", json={"path": str(path), "marker_map": "mast_frame=MF9"})
    assert reply.status_code == 400
    assert "MF9" in reply.json()["error"] and "m11.tsv" in reply.json()["error"]
    assert "MF9" in log[-1]
    assert client.get("/api/state").json()["error"] == reply.json()["error"]


def test_malformed_requests_get_a_message_not_a_traceback(app):
    client, _, _ = app
    reply = client.post("/api/simulate", content=b"{not json", headers={"content-type": "application/json"})
    assert reply.status_code == 400 and "JSON" in reply.json()["error"]
    assert client.post("/api/save", json={"parameters": {}, "name": "../escape"}).status_code == 400


def test_a_refine_cancelled_half_way_leaves_the_app_responsive_and_the_store_intact(app, setup):
    client, session, _ = app
    far = {"kappa1": 3.6e9, "kappa2": 2.3e9, "kappa3": 3e8, "c3": 2e7}
    assert client.post("/api/refine", json={"parameters": far}).json()["state"] == "running"
    deadline = time.time() + 60
    while session.job.simulations < 12 and session.job.running and time.time() < deadline:
        time.sleep(0.002)
    busy = client.post("/api/simulate", json={"parameters": {}})      # answered during the refine
    assert busy.status_code == 200
    second = client.post("/api/refine", json={"parameters": far})     # one refine at a time
    assert second.status_code == 400 and "already running" in second.json()["error"]
    client.post("/api/refine/cancel", json={})
    session.job.join(timeout=60)
    status = client.get("/api/refine").json()
    assert status["state"] == "cancelled", status
    with sqlite3.connect(session.store_path) as con:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        stored = con.execute("SELECT ok, n, data, markers FROM evaluations").fetchall()
    rows = len(stored)
    assert 12 <= rows <= status["simulations"]      # repeats (the Jacobian's centre) are not stored twice
    n = int(round(setup.config.duration * 60)) + 1
    from mastsway.identification.store import decode_trace

    for ok, k, data, m in stored:                    # every row a whole trace
        trace = decode_trace(json.loads(m), k, data)
        assert ok == 1 and k == n and len(trace.time) == n
        assert all(len(v) == n and np.all(np.isfinite(v)) for v in trace.deflection.values())
    # the same refine again finishes from the stored rows at the uninterrupted result
    client.post("/api/refine", json={"parameters": far})
    session.job.join(timeout=120)
    done = client.get("/api/refine").json()
    assert done["state"] == "done" and done["result"]["cached"] >= rows
    problem = session.problem
    with EvaluationStore(session.store_path.parent / "fresh.sqlite") as store, \
            problem.evaluator(store, workers=1) as ev:
        fresh = fit(ev, problem.objective, setup.start_at(far), "refine")
    assert done["result"]["parameters"] == fresh.parameters


def test_save_writes_a_parameter_set_that_reads_back_exactly(app):
    client, session, log = app
    given = {"kappa1": 4.123456789e9, "c3": 7.77e8}
    reply = client.post("/api/save", json={"parameters": given, "name": "mine"})
    assert reply.status_code == 200
    path = reply.json()["path"]
    assert path.endswith("mine.toml") and log[-1] == f"saved {path}"
    saved = read_parameter_set(path)
    assert saved.values == {**session.start_values(), **given}
    assert saved.meta["height"] == H and saved.meta["load"] == M
    assert saved.meta["criterion"] == client.post("/api/simulate", json={"parameters": given}).json()["J"]


def test_parameter_set_files_round_trip_and_refuse_bad_content(tmp_path):
    values = {n: float(1.0 + i) * 1.23456789012345e9 / 7 for i, n in enumerate(PARAMETER_NAMES)}
    path = write_parameter_set(tmp_path / "p.toml", values, {"height": H, "source": 'a "quoted" name'})
    back = read_parameter_set(path)
    assert back.values == values and back.meta["source"] == 'a "quoted" name'
    assert back.parameters().as_dict() == values
    text = format_parameter_set(values)
    bad = {"missing": text.replace("c4 =", "# c4 ="), "unknown": text + "kappa9 = 1.0\n",
           "negative": text.replace("c2 = ", "c2 = -")}
    for why, body in bad.items():
        (tmp_path / f"{why}.toml").write_text(body)
        with pytest.raises(MastswayInputError) as err:
            read_parameter_set(tmp_path / f"{why}.toml")
        assert f"{why}.toml" in str(err.value)
        assert {"missing": "c4 is missing", "unknown": "kappa9", "negative": "c2"}[why] in str(err.value)


def test_simulate_params_file_reproduces_the_saved_values(tmp_path):
    values = {"kappa1": 4.3e9, "kappa2": 1.7e9, "kappa3": 2.2e9, "kappa4": 5e8,
              "c1": 1.0, "c2": 1.0, "c3": 9.1e8, "c4": 1.0}
    path = write_parameter_set(tmp_path / "tuned.toml", values, {"height": H, "load": M})
    runner = CliRunner()
    common = ["simulate", "--height", str(H), "--load", str(M)]
    by_file = runner.invoke(main, [*common, "--params", str(path), "--out", str(tmp_path / "a.csv")])
    sets = [a for n, v in values.items() for a in ("--set", f"{n}={v!r}")]
    by_set = runner.invoke(main, [*common, *sets, "--out", str(tmp_path / "b.csv")])
    assert by_set.exit_code == 0, by_set.output
    assert by_file.exit_code == 0, by_file.output
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


def test_tune_refuses_a_bad_configuration_with_one_line(folder):
    result = CliRunner().invoke(main, ["tune", str(folder / "meas.csv"), "--sway-csv",
                                       "--height", str(H), "--load", "-5"])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mastsway: error:") and "load" in lines[0]


def test_fit_setup_runs_the_same_refine_as_the_fit_command(folder, setup, tmp_path):
    """The CLI's `fit --method refine` and FitProblem.run agree exactly (one set-up object)."""
    out = tmp_path / "fit"
    args = ["fit", str(folder / "meas.csv"), "--sway-csv", "--height", str(H), "--load", str(M),
            "--params", "table-7.2", "--space", str(folder / "space.toml"), "--window", str(WINDOW),
            "--markers", MARKERS, "--method", "refine", "--workers", "1", "--no-progress",
            "--out", str(out)]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    cli = json.loads((out / "result.json").read_text())
    problem = setup.load_recording(folder / "meas.csv", sway_csv=True)
    mine = problem.run("refine", workers=1)
    assert cli["parameters"] == mine.parameters and math.isclose(cli["criterion"], mine.criterion)
    assert cli["config"]["sets"] == list(problem.setup.config.as_sets())


# ------------------------------------------------------------ who may talk to it --
def _one_line_error(reply, status: int, *words: str) -> str:
    assert reply.status_code == status, (reply.status_code, reply.text)
    message = reply.json()["error"]
    assert "\n" not in message and "Traceback" not in reply.text, message
    assert all(w in message for w in words), message
    return message


@pytest.fixture()
def bare(app):
    """A client of the same app that sends no token (nor cookie) by itself."""
    client, session, _ = app
    with TestClient(client.app, base_url=ORIGIN) as other:
        yield other, session


@pytest.mark.parametrize("method, path", [("GET", "/"), ("GET", "/static/tuner.js"),
                                          ("GET", "/api/state"), ("POST", "/api/simulate"),
                                          ("POST", "/api/recording"), ("GET", "/nowhere")])
def test_without_the_token_every_path_is_refused(bare, method, path):
    client, session = bare
    for headers in ({}, {"X-Mastsway-Token": TOKEN[:-1] + "x"}, {"Authorization": "token nope"},
                    {"Cookie": f"mastsway-tune-{PORT}=nope"}, {"Cookie": f"mastsway-tune-1={TOKEN}"}):
        reply = client.request(method, path, headers=headers, json={"path": "/etc/passwd"})
        _one_line_error(reply, 403, "token")
        assert "measured" not in reply.text and "mast_frame" not in reply.text
    assert session.recording.path.endswith("meas.csv")               # nothing was loaded
    for headers in ({"X-Mastsway-Token": TOKEN}, {"Authorization": f"token {TOKEN}"},
                    {"Cookie": f"mastsway-tune-{PORT}={TOKEN}"}):
        assert client.get("/api/state", headers=headers).status_code == 200, headers


def test_the_token_in_the_url_sets_a_strict_cookie_and_redirects_to_the_clean_url(bare):
    client, _ = bare
    first = client.get(f"/?token={TOKEN}&x=1", follow_redirects=False)
    assert first.status_code == 200 and '<meta http-equiv="refresh" content="0;url=/?x=1">' \
        in first.text and TOKEN not in first.text and first.headers["cache-control"] == "no-store"
    cookie = first.headers["set-cookie"]
    assert cookie.startswith(f"mastsway-tune-{PORT}={TOKEN};")
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie and "Path=/" in cookie
    page = client.get("/")                                     # the cookie is all it needs now
    assert page.status_code == 200 and "<title>mastsway tune</title>" in page.text
    assert client.get("/api/state").json()["measured"] is not None
    assert client.post("/api/simulate", json={"parameters": {}}).status_code == 200
    assert page.headers["x-frame-options"] == "DENY"
    import httpx

    url = httpx.URL(ORIGIN).copy_with(raw_path=f"//evil.example/?token={TOKEN}".encode())
    elsewhere = client.get(url)                                  # no redirect off the site
    assert elsewhere.status_code == 200
    assert 'url=/evil.example/"' in elsewhere.text


@pytest.mark.parametrize("host", ["evil.example", f"evil.example:{PORT}", "127.0.0.1",
                                  "127.0.0.1:9999", f"127.0.0.2:{PORT}", f"localhost.evil:{PORT}", ""])
def test_a_foreign_host_is_refused_even_with_the_token(app, host):
    client, _, _ = app
    reply = client.get(f"/api/state?token={TOKEN}", headers={"Host": host})
    _one_line_error(reply, 403, "host")
    assert "measured" not in reply.text


def test_the_three_loopback_names_are_accepted(app):
    client, _, _ = app
    for host in (f"127.0.0.1:{PORT}", f"localhost:{PORT}", f"[::1]:{PORT}"):
        assert client.get("/api/state", headers={"Host": host}).status_code == 200, host
        own = client.post("/api/simulate", json={"parameters": {}},
                          headers={"Host": host, "Origin": f"http://{host}"})
        assert own.status_code == 200, host


@pytest.mark.parametrize("origin", ["http://evil.example", f"http://127.0.0.1:{PORT + 1}",
                                    f"https://127.0.0.1:{PORT}", "null", f"http://localhost:{PORT}"])
def test_a_post_from_another_origin_is_refused_and_changes_nothing(app, origin, tmp_path):
    client, session, _ = app
    generation = session.generation
    posts = [("/api/recording", {"path": str(tmp_path / "x.csv")}),
             ("/api/save", {"parameters": {}, "name": "csrf"}),
             ("/api/refine", {"parameters": {}}), ("/api/refine/cancel", {})]
    for path, data in posts:
        _one_line_error(client.post(path, json=data, headers={"Origin": origin}), 403, "origin")
    assert session.generation == generation and session.job is None
    assert not (session.out / "csrf.toml").exists()


@pytest.mark.parametrize("content_type", ["text/plain", "application/x-www-form-urlencoded",
                                          "multipart/form-data; boundary=x", None])
def test_a_post_that_is_not_json_is_refused_with_415(app, content_type):
    client, session, _ = app
    headers = {"Origin": ORIGIN} | ({"Content-Type": content_type} if content_type else {})
    body = json.dumps({"parameters": {}, "name": "plain"}).encode()
    reply = client.post("/api/save", content=body, headers=headers)
    if content_type is None:          # httpx adds none for raw bytes; be sure
        assert "content-type" not in reply.request.headers
    _one_line_error(reply, 415, "application/json")
    assert not (session.out / "plain.toml").exists()
    ok = client.post("/api/save", content=body,
                     headers={"Content-Type": "application/json; charset=utf-8"})
    assert ok.status_code == 200 and (session.out / "plain.toml").exists()


def _call(app, method, headers, chunks):
    """Run one request through the ASGI ``app`` with its body in ``chunks`` (an iterator);
    returns (status, body, number of chunks the app asked for)."""
    import asyncio

    asked, sent = [0], []

    async def receive():
        asked[0] += 1
        chunk = next(chunks, None)
        if chunk is None:
            return {"type": "http.request", "body": b"", "more_body": False}
        return {"type": "http.request", "body": chunk, "more_body": True}

    async def send(message):
        sent.append(message)

    scope = {"type": "http", "http_version": "1.1", "method": method, "path": "/api/simulate",
             "raw_path": b"/api/simulate", "root_path": "", "scheme": "http", "query_string": b"",
             "server": ("127.0.0.1", PORT), "client": ("127.0.0.1", 50000),
             "headers": [(k.encode(), v.encode()) for k, v in
                         {"host": f"127.0.0.1:{PORT}", "x-mastsway-token": TOKEN,
                          "content-type": "application/json", **headers}.items()]}
    asyncio.run(app(scope, receive, send))
    status = next(m["status"] for m in sent if m["type"] == "http.response.start")
    body = b"".join(m.get("body", b"") for m in sent if m["type"] == "http.response.body")
    return status, body, asked[0]


def test_an_oversized_body_is_refused_without_reading_it(app):
    from mastsway.tuner.guard import MAX_BODY

    client, _, _ = app
    chunk = b" " * 65536
    def long():                                              # 4 MiB in 64 KiB pieces
        return iter([chunk] * 64)

    status, body, asked = _call(client.app, "POST", {"content-length": str(300 << 20)}, long())
    assert status == 413 and asked == 0                      # declared too long: nothing read
    assert "over 1048576 bytes" in json.loads(body)["error"]
    status, body, asked = _call(client.app, "POST", {}, long())       # chunked, no length
    assert status == 413 and asked == MAX_BODY // len(chunk) + 1      # stopped at the limit
    payload = json.dumps({"parameters": {}}).encode()
    just_under = iter([payload + b" " * (MAX_BODY - len(payload))])
    status, body, asked = _call(client.app, "POST", {}, just_under)
    assert status == 200 and "J" in json.loads(body)


@pytest.mark.parametrize("text", ["[" * 100_000, '{"a":' * 100_000, "[" * 20 + "]" * 20,
                                  json.dumps({"parameters": {"kappa1": [[[[[[[[[[[[[[[[[1]]]]]]]]]]]]]]]]]}})])
def test_deeply_nested_json_is_one_line_400_not_a_traceback(app, text, capfd):
    client, _, _ = app
    reply = client.post("/api/simulate", content=text.encode(),
                        headers={"Content-Type": "application/json"})
    _one_line_error(reply, 400, "nested deeper than 16 levels")
    assert "Traceback" not in capfd.readouterr().err
    assert client.post("/api/simulate", json={"parameters": {}}).status_code == 200


@pytest.mark.parametrize("where", ["folder", "device", "missing"])
def test_a_recording_must_be_a_regular_file_with_one_message_for_every_other_case(app, tmp_path, where):
    client, session, _ = app
    path = {"folder": str(tmp_path), "device": "/dev/zero", "missing": str(tmp_path / "no.tsv")}[where]
    message = _one_line_error(client.post("/api/recording", json={"path": path}), 400, path)
    assert message == f"recording {path}: not an existing regular file"
    assert session.problem is None and session.load_error == message


def test_save_refuses_to_overwrite_unless_told_and_never_replaces_a_link(app, tmp_path):
    client, session, log = app
    first = client.post("/api/save", json={"parameters": {"kappa1": 4.1e9}, "name": "mine"})
    path = session.out / "mine.toml"
    assert first.status_code == 200 and read_parameter_set(path).values["kappa1"] == 4.1e9
    again = client.post("/api/save", json={"parameters": {"kappa1": 4.2e9}, "name": "mine"})
    message = _one_line_error(again, 409, str(path), "exists")
    assert log[-1] == f"mastsway: error: {message}"
    assert read_parameter_set(path).values["kappa1"] == 4.1e9             # untouched
    for flag in ("yes", 1, None):                                         # only a literal true
        told = client.post("/api/save", json={"parameters": {"kappa1": 4.2e9}, "name": "mine",
                                              "overwrite": flag})
        assert told.status_code == 409
    told = client.post("/api/save", json={"parameters": {"kappa1": 4.2e9}, "name": "mine",
                                          "overwrite": True})
    assert told.status_code == 200 and read_parameter_set(path).values["kappa1"] == 4.2e9
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    link = session.out / "link.toml"
    link.symlink_to(victim)
    for overwrite in (False, True):
        reply = client.post("/api/save", json={"parameters": {}, "name": "link",
                                               "overwrite": overwrite})
        _one_line_error(reply, 400, str(link), "symbolic link")
    assert victim.read_text() == "keep me" and link.is_symlink()
    assert not [p for p in session.out.iterdir() if p.name.startswith(".")]   # no temporary left



@pytest.mark.parametrize("factor", [1.12, 0.88])
def test_sensitivity_sign_and_size_match_a_finite_difference_of_J_both_sides(setup, folder, tmp_path, factor):
    """kappa1 above its best value (the measurement's truth) gives dJ/d ln kappa1 > 0, below it
    < 0; the gradient agrees with a central difference of J computed independently from
    :meth:`TuneSession.simulate` (the sway test's own trace), and the strip is |g| / max |g|."""
    from tests.tuner_helpers import TRUTH
    session = TuneSession(setup, tmp_path / "out", [].append)
    try:
        assert session.load(RecordingRequest(str(folder / "meas.csv"), sway_csv=True)) is None
        point = {n: TRUTH[n] for n in ("kappa1", "kappa2", "kappa3", "c3")}
        point["kappa1"] *= factor
        sens = session.sensitivity(point)
        g = sens["gradient"]["kappa1"]
        h = 0.02                                       # in ln kappa1
        up = session.simulate({**point, "kappa1": point["kappa1"] * math.exp(h)})["J"]
        down = session.simulate({**point, "kappa1": point["kappa1"] * math.exp(-h)})["J"]
        at = session.simulate(point)["J"]
        fd = (up - down) / (2 * h)
        assert sens["J"] == pytest.approx(at, rel=1e-3)
        assert math.copysign(1.0, g) == math.copysign(1.0, factor - 1.0) == math.copysign(1.0, fd)
        assert g == pytest.approx(fd, rel=0.02)                 # measured 0.2 %
        scale = max(abs(v) for v in sens["gradient"].values())
        for name, v in sens["gradient"].items():
            assert sens["relative"][name] == pytest.approx(abs(v) / scale), name
    finally:
        session.close()
