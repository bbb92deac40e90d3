"""Hostile inputs and outputs: links at output paths, failures midway, wrong types, huge sizes.

Every case is cheap (a short run at most) and asserts what could fail: the victim of a link
keeps its bytes, a failed command leaves no file, bad input is one line with exit code 2.
"""
import json
import zipfile

import numpy as np
import pytest
from click.testing import CliRunner

from mastsway.cli import main

VICTIM_TEXT = "victim: must never be overwritten\n"
POINT = ["--height", "11000", "--load", "1000"]
SHAPE = ["shape", *POINT, "--distance", "50", "--v-max", "300", "--a-max", "500", "--shapers", "zv",
         "--frequency", "2", "--damping", "0.1", "--window", "0.2"]


def invoke(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def one_line_error(result, *words):
    """Exit 2, one stderr line starting 'mastsway: error:' that holds every one of ``words``."""
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    assert len(lines) == 1 and lines[0].startswith("mastsway: error:"), result.stderr
    assert "Traceback" not in result.output
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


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
    from mastsway.outputs import StagedOutputs, staged_file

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
