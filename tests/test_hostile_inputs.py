"""Hostile inputs and outputs: links at output paths, failures midway, wrong types, huge sizes.

Every case is cheap (a short run at most) and asserts what could fail: the victim of a link
keeps its bytes, a failed command leaves no file, bad input is one line with exit code 2.
"""
import json
import zipfile

import numpy as np
import pytest
from cli_helpers import invoke, one_line_error


VICTIM_TEXT = "victim: must never be overwritten\n"
POINT = ["--height", "11000", "--load", "1000"]
SHAPE = ["shape", *POINT, "--distance", "50", "--v-max", "300", "--a-max", "500", "--shapers", "zv",
         "--frequency", "2", "--damping", "0.1", "--window", "0.2"]




@pytest.fixture
def victim(tmp_path):
    """A file elsewhere that a symlink at an output path points to."""
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    path = elsewhere / "victim.txt"
    path.write_text(VICTIM_TEXT)
    return path


def _link(at, victim):
    at.symlink_to(victim)
    return at


# ------------------------------------------------------------------ outputs never follow links --
@pytest.mark.parametrize("suffix", [".npz", ".mat", ".json"])
def test_linearize_out_replaces_a_link_and_leaves_its_target(tmp_path, victim, suffix):
    out = _link(tmp_path / f"lin{suffix}", victim)
    result = invoke(["linearize", *POINT, "--out", out])
    assert result.exit_code == 0, result.output
    assert victim.read_text() == VICTIM_TEXT
    assert not out.is_symlink() and out.stat().st_size > 100
    from mastsway.export.files import read_arrays
    arrays, meta = read_arrays(out)
    assert arrays["A"].shape == (10, 10) and meta["height_mm"] == 11000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["elsewhere", f"lin{suffix}"]   # no temporary left


def test_fmu_out_replaces_a_link_and_leaves_its_target(tmp_path, victim):
    pytest.importorskip("pythonfmu")
    out = _link(tmp_path / "mast.fmu", victim)
    result = invoke(["fmu", *POINT, "--out", out])
    assert result.exit_code == 0, result.output
    assert victim.read_text() == VICTIM_TEXT
    assert not out.is_symlink()
    with zipfile.ZipFile(out) as z:
        assert "modelDescription.xml" in z.namelist()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["elsewhere", "mast.fmu"]


def test_shape_files_replace_links_and_leave_their_targets(tmp_path, victim):
    folder = tmp_path / "s"
    folder.mkdir()
    for name in ("shaping.json", "shaping.png"):
        _link(folder / name, victim)
    result = invoke([*SHAPE, "--out", folder])
    assert result.exit_code == 0, result.output
    assert victim.read_text() == VICTIM_TEXT
    assert not (folder / "shaping.json").is_symlink() and not (folder / "shaping.png").is_symlink()
    assert json.loads((folder / "shaping.json").read_text())["frequency_hz"] == 2.0
    assert (folder / "shaping.png").read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in folder.iterdir()) == ["shaping.json", "shaping.png"]


def _failing_plot(*args, **kwargs):
    raise RuntimeError("plot failed midway")


@pytest.mark.parametrize("existing", [False, True])
def test_shape_failing_midway_leaves_no_files(tmp_path, monkeypatch, existing):
    """The summary is staged before the plot: a failing plot leaves neither (and no new folder);
    an existing folder keeps its earlier files as they were."""
    import mastsway.export.plots as plots

    monkeypatch.setattr(plots, "plot_shaping", _failing_plot)
    folder = tmp_path / "s"
    if existing:
        folder.mkdir()
        (folder / "shaping.json").write_text("earlier run\n")
    result = invoke([*SHAPE, "--out", folder])
    assert result.exit_code != 0 and isinstance(result.exception, RuntimeError)
    if existing:
        assert sorted(p.name for p in folder.iterdir()) == ["shaping.json"]
        assert (folder / "shaping.json").read_text() == "earlier run\n"
    else:
        assert not folder.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == (["s"] if existing else [])


def test_staged_outputs_group_commits_all_or_nothing(tmp_path, victim):
    from mastsway.files.outputs import StagedOutputs, staged_file

    link = _link(tmp_path / "a.txt", victim)
    with pytest.raises(ZeroDivisionError):
        with StagedOutputs() as out:
            out.folder(tmp_path / "new" / "deeper")
            out.text(tmp_path / "new" / "deeper" / "b.txt", "b")
            out.text(link, "a")
            1 / 0
    assert not (tmp_path / "new").exists() and link.is_symlink() and victim.read_text() == VICTIM_TEXT
    with staged_file(link) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".txt" and not tmp.is_symlink()
        tmp.write_text("new")
    assert not link.is_symlink() and link.read_text() == "new" and victim.read_text() == VICTIM_TEXT
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "elsewhere"]


def test_write_arrays_keeps_an_upper_case_suffix_and_leaves_no_temporary(tmp_path):
    from mastsway.export.files import read_arrays, write_arrays

    write_arrays(tmp_path / "m.NPZ", {"A": np.eye(2)}, {"x": 1})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.NPZ"]
    arrays, meta = read_arrays(tmp_path / "m.NPZ")
    assert np.array_equal(arrays["A"], np.eye(2)) and meta == {"x": 1}


# ------------------------------------------------------------------ files of the wrong type --
def _toml(value) -> str:
    """``value`` as a TOML value (inline tables: any tree can be written back)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {_toml(v)}" for k, v in value.items()) + "}"


def write_model(path, dotted: str | None = None, value=None, bom: bool = False):
    """The built-in mast's file with ``dotted`` set to ``value`` (every section as an inline table)."""
    import tomllib

    from mastsway.model.library import builtin_mast_text

    data = tomllib.loads(builtin_mast_text(None)[0])
    if dotted:
        node = data
        parts = dotted.split(".")
        for part in parts[:-1]:
            node = node[part]
        node[parts[-1]] = value
    path.write_text(("\ufeff" if bom else "") + "".join(f"{json.dumps(k)} = {_toml(v)}\n" for k, v in data.items()),
                    encoding="utf-8")
    return path


@pytest.mark.parametrize("dotted, value, shown", [
    ("gravity", 5, "gravity = 5: expected a table"),
    ("bodies.load", 3, "bodies.load = 3: expected a table"),
    ("joints.j2.parent", ["mast_frame"], "joints.j2.parent = ['mast_frame']: expected the name of a body"),
    ("bodies.middle_guide.attached_to", {"a": 1}, "bodies.middle_guide.attached_to = {'a': 1}"),
    ("mast.default_parameters", 5, "mast.default_parameters = 5: expected the name of a set"),
    ("mast.default_parameters", [], "mast.default_parameters = []"),
    ("parameter_analysis.kappa1", 5, "parameter_analysis.kappa1 = 5: expected a list of finite numbers"),
    ("criterion.marker", 5, "criterion.marker = 5"),
    ("parameter_spaces", 5, "parameter_spaces = 5: expected an array of tables"),
    ("markers", [1], "markers = [1]: expected a table"),
])
def test_model_value_of_the_wrong_type_is_one_line_naming_file_and_field(tmp_path, dotted, value, shown):
    path = write_model(tmp_path / "bad.toml", dotted, value)
    one_line_error(invoke(["static", *POINT, "--model", path]), "bad.toml: ", shown)


@pytest.mark.parametrize("item, shown", [
    ("mast.default_parameters=5", "mast.default_parameters = '5': no such set in [parameters]"),
    ("pull.profile=STEP5(time, 1, 0, 1.0000001, F)", "pull.profile = 'STEP5(time, 1, 0, 1.0000001, F)': t1 - t0"),
    ("motions.main=STEP5(time, 0, 0, 1e300, x_m/2)", "motions.main = 'STEP5(time, 0, 0, 1e300, x_m/2)': t0, h0"),
])
def test_set_of_a_text_field_names_the_field(item, shown):
    one_line_error(invoke(["static", *POINT, "--set", item]), shown)


@pytest.mark.parametrize("entry, shown", [
    ({"height": "11 m"}, "parameter_spaces[0].height = '11 m': expected a number"),
    ({"fixed": 5}, "fixed = 5: expected a table"),
])
def test_a_parameter_space_of_the_wrong_type_is_one_line(tmp_path, entry, shown):
    from mastsway.errors import MastswayInputError
    from mastsway.identification.spaces import load_space
    from mastsway.model.loader import load_model

    space = tmp_path / "space.toml"
    space.write_text("".join(f"{k} = {_toml(v)}\n" for k, v in {"kappa1": "1e9:1e9:3e9", **entry}.items()))
    with pytest.raises(MastswayInputError, match=shown.replace("[", r"\[").replace("]", r"\]")):
        load_space(space, load_model(), 11000, 1000)


def test_a_parameter_set_of_the_wrong_type_is_one_line(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text("parameter_set = 5\n")
    one_line_error(invoke(["static", *POINT, "--params", path]), "mine.toml: parameter_set = 5: expected a table")


def test_a_model_file_with_a_byte_order_mark_reads_as_without(tmp_path):
    from mastsway.model.loader import load_model

    plain = load_model(write_model(tmp_path / "plain.toml"))
    marked = load_model(write_model(tmp_path / "bom.toml", bom=True))
    assert marked.data == plain.data and marked.data["bodies"]["load"]["mass"] == plain.data["bodies"]["load"]["mass"]


# ------------------------------------------------------------------ sizes --
@pytest.mark.parametrize("args, words", [
    (["static", *POINT, "--model", "/dev/zero"], "/dev/zero: larger than 8 MiB: too large for a model file"),
    (["simulate", *POINT, "--scenario", "/dev/zero"], "/dev/zero: larger than 8 MiB: too large for a scenario file"),
    (["inspect", "/dev/zero"], "/dev/zero: line 1: not a recording"),
    (["linearize", "--map", "/dev/zero", "--heights", "11000", "--loads", "1000", "--out", "x.npz"],
     "/dev/zero: larger than 8 MiB: too large for a map file"),
    (["campaign", "run", "/dev/zero"], "/dev/zero: larger than 8 MiB: too large for a campaign file"),
    (["fit", "rec.csv", *POINT, "--space", "/dev/zero", "--out", "o"],
     "/dev/zero: larger than 8 MiB: too large for a parameter-space file"),
])
def test_an_endless_file_is_refused_after_a_bounded_read(tmp_path, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    one_line_error(invoke(args), words)


def test_a_recording_beyond_the_table_limit_is_refused(tmp_path, monkeypatch):
    import mastsway.files.inputs as inputs

    path = tmp_path / "big.csv"
    path.write_text("time,mast_frame\n" + "".join(f"{k / 100},{k % 7}\n" for k in range(400)))
    monkeypatch.setattr(inputs, "TABLE_LIMIT", 1000)
    one_line_error(invoke(["inspect", path]), "big.csv: larger than", "too large for a recording")
    monkeypatch.undo()
    assert invoke(["inspect", path]).exit_code == 0


@pytest.mark.parametrize("args, words", [
    (["sweep", *POINT, "--duration", "1e6", "--out", "o"], "--duration 1e+06: more than 600 s of simulated time"),
    (["sensitivity", *POINT, "--duration", "1e6", "--out", "o"], "--duration 1e+06: more than 600 s"),
    (["sweep", *POINT, "--duration", "nan", "--out", "o"], "--duration nan: must be a number of seconds > 0"),
    (["tune", "rec.csv", *POINT, "--window", "1e6"], "--window 1e+06: more than 600 s"),
    (["fit", "rec.csv", *POINT, "--window", "1e6", "--out", "o"], "--window 1e+06: more than 600 s"),
    ([*SHAPE[:-2], "--window", "1e7", "--out", "s"], "shape: window = 1e+07 s: more than 600 s"),
    ([*SHAPE[:-6], "--frequency", "1e-9", "--damping", "0.1", "--out", "s"],
     "of a 1e-09 Hz mode last 3.5e+09 s: more than 600 s"),
    ([*SHAPE[:-6], "--frequency", "1e9", "--damping", "0.1", "--out", "s"], "shape: frequency 1e+09 Hz: at most 100"),
    (["fmu", *POINT, "--rtol", "nan", "--out", "m.fmu"], "--rtol nan: the integrator's relative tolerance"),
    (["fmu", *POINT, "--rtol", "0", "--out", "m.fmu"], "--rtol 0: "),
    (["fmu", *POINT, "--rtol", "-1", "--out", "m.fmu"], "--rtol -1: "),
    (["fmu", *POINT, "--rtol", "0.5", "--out", "m.fmu"], "must be a number > 0 and <= 0.01"),
])
def test_sizes_and_tolerances_from_options_are_bounded_before_any_work(tmp_path, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "rec.csv").write_text("time,mast_frame\n0,1\n0.01,2\n")
    one_line_error(invoke(args), words)
    assert not (tmp_path / "m.fmu").exists() and not (tmp_path / "s").exists()


# ------------------------------------------------------------------ expressions and CSV --
@pytest.mark.parametrize("text, words", [
    ("1+" * 3000 + "1", "longer than 4000 characters"),
    ("-" * 2000 + "1", "nested too deeply"),
    ("STEP5(time, 1, 0, 2, " * 200 + "1" + ")" * 200, "longer than 4000"),
    ("1e999", "the number inf is not a finite number of size <= 1e+12"),
    ("9" * 400, "is not a finite number of size <= 1e+12"),
    ("STEP5(time, 1, 0, 2, 1e300)", "the number 1e+300"),
    ("1e11 * 1e11 * time", "a constant part 1e+22"),
    ("-" * 300 + "time", "nested too deeply"),
    ("STEP5(time, 1, 0, 1.0000001, 5)", "narrower than 0.001 s"),
    ("STEP(time, 2, 0, 2, 5)", "needs x0 < x1"),
])
def test_expression_limits_are_one_line(text, words):
    from mastsway.errors import MastswayInputError
    from mastsway.physics.expressions import Expression

    with pytest.raises(MastswayInputError) as info:
        Expression.parse(text, "s.toml: base.x")
    message = str(info.value)
    assert message.startswith("s.toml: base.x = ") and words in message and len(message) < 300, message


def test_expressions_at_the_limits_still_parse():
    from mastsway.physics.expressions import Expression

    e = Expression.parse("STEP5(time, 1, 0, 1.002, 1e12) / 1e12 + " + "+".join(["time"] * 190))
    assert e.evaluate([0.0, 2.0])[0].tolist() == [0.0, 381.0]
    assert e.to_profile(3.0).evaluate([2.0])[0][0] == pytest.approx(381.0)


def test_scenario_with_a_deep_expression_is_one_line(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text('[script]\nsteps = ["SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=2, DTOUT=0.01"]\n'
                    f'[base]\nx = "{"1+" * 3000}1"\n')
    one_line_error(invoke(["simulate", *POINT, "--scenario", path]), "deep.toml: base.x = ", "longer than 4000")


def test_motion_series_is_bounded_and_never_echoes_its_header(tmp_path):
    from mastsway.errors import MastswayInputError
    from mastsway.scenarios.series import read_series

    evil = tmp_path / "evil.csv"
    evil.write_text("time,\x1b[2Jx\n0,0\n1,1\n")
    with pytest.raises(MastswayInputError) as info:
        read_series(evil, "x", "s.toml: base.x")
    assert "\x1b" not in str(info.value) and "\\x1b[2Jx" in str(info.value)
    huge = tmp_path / "huge.csv"
    huge.write_text("time,x\n0,0\n1,1e300\n")
    with pytest.raises(MastswayInputError, match="not a finite number of size <= 1e"):
        read_series(huge, "x", "s.toml: base.x")
    close = tmp_path / "close.csv"
    close.write_text("time,x\n0,0\n1e-9,1\n1,1\n")
    with pytest.raises(MastswayInputError, match="samples 1e-09 s apart"):
        read_series(close, "x", "s.toml: base.x")
    marked = tmp_path / "marked.csv"
    marked.write_text("\ufefftime,x\n0,0\n1,2\n", encoding="utf-8")
    assert read_series(marked, "x", "w").evaluate([1.0])[0][0] == pytest.approx(2.0)


def test_recording_header_with_terminal_codes_is_never_echoed_raw(tmp_path):
    path = tmp_path / "rec.csv"
    path.write_text("\ufefftime,\x1b[2J\x1b[31mm1\x07,mast_frame\n0,1,2\n0.01,2,3\n0.02,3,4\n", encoding="utf-8")
    result = invoke(["inspect", path])
    assert result.exit_code == 0, result.output
    assert "\x1b" not in result.output and "\x07" not in result.output
    assert "\\x1b[2J\\x1b[31mm1\\x07" in result.output and "mast_frame" in result.output
    assert "3 frames" in result.output                       # the BOM did not hide the time column


# ------------------------------------------------------------------ stores, fits, plots --
def _evaluation(i):
    from mastsway.identification import batch
    from mastsway.identification.store import stored_form
    from mastsway.trace import SwayTrace

    params = {**{f"kappa{j}": 1e9 * (i + j) for j in range(1, 5)}, **{f"c{j}": 1e7 for j in range(1, 5)}}
    t = np.arange(50) / 60.0
    trace = SwayTrace(t, {m: (i + 1) * np.cos(3 * t) for m in ("mast_frame", "middle_guide", "inner_guide")})
    return batch.Evaluation(batch.candidate_key("cfg", params), "cfg", params, True, "", stored_form(trace))


def test_store_rows_that_do_not_belong_to_their_key_are_not_used(tmp_path):
    """A row whose parameters were swapped with another's, or whose trace bytes are damaged, is
    not handed out (a warning says so); storing the candidate again replaces it."""
    import sqlite3

    from mastsway.identification.store import EvaluationStore

    evs = [_evaluation(i) for i in range(3)]
    path = tmp_path / "ev.sqlite"
    with EvaluationStore(path) as st:
        st.put_many(evs)
    with sqlite3.connect(path) as con:
        a, b = (con.execute("SELECT parameters FROM evaluations WHERE key=?", (e.key,)).fetchone()[0] for e in evs[:2])
        con.execute("UPDATE evaluations SET parameters=? WHERE key=?", (b, evs[0].key))
        con.execute("UPDATE evaluations SET data=? WHERE key=?", (b"\x78\x9c garbage", evs[2].key))
    with EvaluationStore(path) as st:
        with pytest.warns(UserWarning, match="2 stored evaluation"):
            got = st.get_many([e.key for e in evs])
        assert list(got) == [evs[1].key]
        assert np.array_equal(got[evs[1].key].trace.deflection["mast_frame"], evs[1].trace.deflection["mast_frame"])
        assert st.put_many([evs[0], evs[2]]) == 2                    # replaced, not ignored
        again = st.get_many([e.key for e in evs])
    assert sorted(again) == sorted(e.key for e in evs)
    assert again[evs[0].key].parameters == evs[0].parameters


def test_store_traces_moved_to_another_row_are_not_used(tmp_path):
    """Format 3 binds each trace to its row's key: traces swapped between two rows whose
    parameters still hash to their keys are both refused; a format-2 store is read and extended
    in its own format, its traces unbound."""
    import sqlite3

    from mastsway.identification import store as store_module
    from mastsway.identification.store import EvaluationStore

    evs = [_evaluation(i) for i in range(3)]
    path = tmp_path / "ev.sqlite"
    with EvaluationStore(path) as st:
        assert st.format == 3
        st.put_many(evs)
    with sqlite3.connect(path) as con:
        a, b = (con.execute("SELECT data FROM evaluations WHERE key=?", (e.key,)).fetchone()[0] for e in evs[:2])
        con.execute("UPDATE evaluations SET data=? WHERE key=?", (b, evs[0].key))
        con.execute("UPDATE evaluations SET data=? WHERE key=?", (a, evs[1].key))
    with EvaluationStore(path) as st, pytest.warns(UserWarning, match="2 stored evaluation"):
        assert list(st.get_many([e.key for e in evs])) == [evs[2].key]
    old = tmp_path / "v2.sqlite"
    with sqlite3.connect(old) as con:
        con.executescript(store_module.SCHEMA)
        con.execute("PRAGMA user_version=2")
    with EvaluationStore(old) as st:
        assert st.format == 2
        st.put_many(evs[:1])
        got = st.get_many([evs[0].key])[evs[0].key]
    assert np.array_equal(got.trace.deflection["inner_guide"], evs[0].trace.deflection["inner_guide"])
    blob = sqlite3.connect(old).execute("SELECT data FROM evaluations").fetchone()[0]
    assert store_module.decode_trace(evs[0].trace.markers, 50, blob, 2).time.size == 50


def test_a_damaged_store_file_is_one_line(tmp_path):
    from mastsway.errors import MastswayInputError
    from mastsway.identification.store import EvaluationStore

    path = tmp_path / "ev.sqlite"
    path.write_bytes(b"SQLite format 3\x00" + b"\xff" * 4000)
    with pytest.raises(MastswayInputError, match=r"--store .*ev\.sqlite: "):
        with EvaluationStore(path) as st:
            st.get_many(["k"])


@pytest.mark.parametrize("field, value, shown", [
    ("height", "11 m", 'height = "11 m": expected a number'),
    ("parameters", [1, 2], "parameters = [1, 2]: expected a table of numbers"),
    ("at_bound", 5, "at_bound = 5: expected a list of parameter names"),
    ("traces", {"measured": {"time": [0, 1], "mast_frame": [1]}, "simulated": {"time": []}},
     "traces.measured = "),
    ("characteristics", {"measured": {"mast_frame": "fast"}, "simulated": {}}, "characteristics.measured = "),
])
def test_report_on_a_fit_file_of_the_wrong_types_is_one_line(tmp_path, field, value, shown):
    fits = tmp_path / "run" / "fits"
    fits.mkdir(parents=True)
    fit = {"key": "h11000_m1000", "height": 11000.0, "load": 1000.0, "criterion": 1.0, "rms": 0.5,
           "parameters": {"kappa1": 1e9}, "intervals": {}, "at_bound": [], "undetermined": []}
    (fits / "h11000_m1000.json").write_text(json.dumps({**fit, field: value}))
    one_line_error(invoke(["report", tmp_path / "run"]), "h11000_m1000.json: not a readable campaign fit: ", shown)


def test_names_with_math_text_are_drawn_literally(tmp_path):
    from mastsway.plotting import plot_sway
    from mastsway.trace import SwayTrace

    t = np.linspace(0.0, 2.0, 50)
    trace = SwayTrace(t, {r"$\undefinedmacro$": np.sin(t), "mast_frame": np.cos(t)})
    plot_sway(trace, tmp_path / "a.png", title=r"$\undefinedmacro$ recording")
    plot_sway(trace, tmp_path / "b.png", title=r"$\undefinedmacro$", compare=trace)
    assert (tmp_path / "a.png").read_bytes()[:4] == b"\x89PNG" and (tmp_path / "b.png").stat().st_size > 1000


SCRIPT = '[script]\nsteps = ["SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=2, DTOUT=0.01"]\n'


@pytest.mark.parametrize("text, shown", [
    ("base = 5\n" + SCRIPT, "base = 5: expected a table [base]"),
    ("lift = [1]\n" + SCRIPT, "lift = [1]: expected a table [lift]"),
    ("[script]\nsteps = 5\n", "script.steps = 5: expected a non-empty list"),
    ('[script]\nsteps = ["SIMULATE/STATIC", 5]\n', "script.steps[1] = 5: a step must be a string"),
    ('[parameters]\nspeed = [1]\n' + SCRIPT + '[base]\nx = "speed * time"\n',
     "parameters.speed = [1]: expected a number or an expression"),
])
def test_scenario_value_of_the_wrong_type_is_one_line(tmp_path, text, shown):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    one_line_error(invoke(["simulate", *POINT, "--scenario", path]), "bad.toml: ", shown)


@pytest.mark.parametrize("text, shown", [
    ('[[configuration]]\nheight = "11 m"\nload = 1000\nmeasurement = "r.csv"\n',
     "configuration[0].height = '11 m': must be a number"),
    ("campaign = 5\n", "[campaign] must be a table"),
    ("configuration = [5]\n", "configuration[0]: must be a table"),
    ('[fit]\nwindow = [1]\n[[configuration]]\nheight = 11000\nload = 1000\nmeasurement = "r.csv"\n',
     "fit.window = [1]: must be a number"),
])
def test_campaign_value_of_the_wrong_type_is_one_line(tmp_path, text, shown):
    (tmp_path / "r.csv").write_text("time,mast_frame\n0,1\n0.01,2\n")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    one_line_error(invoke(["campaign", "run", path, "--out", tmp_path / "out"]), "bad.toml: ", shown)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("text, words", [
    ("0:1e-300:1e300", "inf values in one range"),
    ("linspace(1, 2, 99999999999)", "99,999,999,999 values in one range"),
    ("1:*1.0000000000000002:1e300", "values in one range (more than 10,000,000)"),
])
def test_value_ranges_are_bounded_before_they_are_listed(text, words):
    from mastsway.errors import MastswayInputError
    from mastsway.identification.spaces import parse_values

    with pytest.raises(MastswayInputError, match=r"^--values kappa1 = ") as info:
        parse_values(text, "--values kappa1")
    assert words in str(info.value)
