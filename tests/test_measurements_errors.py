"""Bad input gives one line naming the file, line or marker, exit code 2, no traceback."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mastsway.cli import main
from mastsway.measurements.synth import analytic_sway_result, format_qtm_tsv, \
    write_synthetic_recording

from paths import QTM_DATA, needs_qtm_data

DATA = QTM_DATA
REAL_TSV = DATA / "paf_excel_rec2016_dynamic2_zero_gaps.tsv"
REAL_C3D = DATA / "paf_python_qtm2.16_dynamic3.c3d"
needs_data = needs_qtm_data


def run_cli(*args: str):
    return CliRunner().invoke(main, list(args))


def assert_one_line_error(result, *fragments: str) -> str:
    """Exit 2, a single 'mastsway: error:' line on stderr containing every fragment."""
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("mastsway: error: ")
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


@pytest.fixture()
def synth_file(tmp_path):
    """A synthetic recording (pull, hold, release, sway) and its path."""
    path = tmp_path / "sway.tsv"
    write_synthetic_recording(analytic_sway_result(), path)
    return path


def _tsv_lines(path: Path) -> list[str]:
    return path.read_bytes().decode().split("\r\n")


@pytest.mark.parametrize("command", ["inspect", "characterize"])
def test_empty_file(tmp_path, command):
    path = tmp_path / "empty.tsv"
    path.write_bytes(b"")
    assert_one_line_error(run_cli(command, str(path)), str(path), "empty")


def test_missing_file(tmp_path):
    path = tmp_path / "nothere.tsv"
    assert_one_line_error(run_cli("inspect", str(path)), str(path))


@needs_data
def test_truncated_tsv_mid_row(tmp_path):
    raw = REAL_TSV.read_bytes()
    path = tmp_path / "cut.tsv"
    path.write_bytes(raw[:len(raw) // 2])
    assert_one_line_error(run_cli("inspect", str(path)), str(path), "line ", "truncated")


@needs_data
def test_truncated_tsv_at_row_end(tmp_path):
    lines = REAL_TSV.read_bytes().split(b"\r\n")
    path = tmp_path / "short.tsv"
    path.write_bytes(b"\r\n".join(lines[:100]) + b"\r\n")
    msg = assert_one_line_error(run_cli("inspect", str(path)), str(path), "NO_OF_FRAMES")
    assert "229" in msg


@needs_data
def test_truncated_c3d(tmp_path):
    path = tmp_path / "cut.c3d"
    path.write_bytes(REAL_C3D.read_bytes()[:100_000])
    assert_one_line_error(run_cli("inspect", str(path)), str(path), "truncated")
    path.write_bytes(REAL_C3D.read_bytes()[:3000])
    assert_one_line_error(run_cli("inspect", str(path)), str(path))


def test_header_not_qtm(tmp_path):
    path = tmp_path / "other.tsv"
    path.write_text("Some other program\t1.0\nFrame\tTime\n1\t0.0\n")
    assert_one_line_error(run_cli("inspect", str(path)), str(path), "line 1",
                          "not a QTM TSV header")
    other = tmp_path / "notes.txt"
    other.write_text("hello world\n")
    assert_one_line_error(run_cli("characterize", str(other)), str(other), "line 1")


def test_marker_not_in_file(synth_file):
    result = run_cli("characterize", str(synth_file), "--marker-map",
                     "mast_frame=Mast frame,inner_guide=Top marker")
    assert_one_line_error(result, str(synth_file), "'Top marker'", "Inner guide")


def test_marker_map_with_unknown_model_marker(synth_file):
    result = run_cli("characterize", str(synth_file), "--marker-map", "fork=Inner guide")
    assert_one_line_error(result, "--marker-map", "'fork'")


def test_unmappable_markers_ask_for_a_map(tmp_path):
    res = analytic_sway_result()
    path = tmp_path / "names.tsv"
    # all three at the same height: neither the names nor the heights tell them apart
    pos = {f"M{k}": np.column_stack([res.marker_positions[m][:, 0], np.zeros(len(res.time)),
                                     np.full(len(res.time), 5000.0)])
           for k, m in enumerate(res.marker_positions)}
    path.write_bytes(format_qtm_tsv(list(pos), pos, 60.0).encode())
    assert_one_line_error(run_cli("characterize", str(path)), str(path), "--marker-map", "'M0'")


def test_non_numeric_cell(synth_file):
    lines = _tsv_lines(synth_file)
    cells = lines[40].split("\t")
    cells[4] = "n/a"  # Frame, Time, X, Y, Z: the fifth column
    lines[40] = "\t".join(cells)
    synth_file.write_bytes("\r\n".join(lines).encode())
    assert_one_line_error(run_cli("inspect", str(synth_file)), str(synth_file), "line 41",
                          "column 5", "'n/a'", "Mast frame Z")


def test_decimal_commas(synth_file):
    lines = _tsv_lines(synth_file)
    lines[12:] = [ln.replace(".", ",") for ln in lines[12:]]
    synth_file.write_bytes("\r\n".join(lines).encode())
    assert_one_line_error(run_cli("inspect", str(synth_file)), str(synth_file), "line 13",
                          "decimal comma")


def test_decimal_commas_in_csv(tmp_path):
    path = tmp_path / "comma.csv"
    path.write_text("time;A\n0,00;1,5\n0,01;1,6\n")
    assert_one_line_error(run_cli("inspect", str(path)), str(path), "line 2", "decimal comma")


def test_zero_frames(synth_file):
    lines = _tsv_lines(synth_file)
    lines = ["NO_OF_FRAMES\t0"] + lines[1:12]
    synth_file.write_bytes("\r\n".join(lines).encode())
    assert_one_line_error(run_cli("inspect", str(synth_file)), str(synth_file), "no frames")


def test_recording_without_release(tmp_path):
    res = analytic_sway_result()
    keep = res.time < res.release_time - 0.5  # stop recording during the hold
    res.time = res.time[keep]
    res.marker_positions = {m: p[keep] for m, p in res.marker_positions.items()}
    path = tmp_path / "held.tsv"
    write_synthetic_recording(res, path, n_gaps=0)
    assert_one_line_error(run_cli("characterize", str(path)), str(path), "no release")


def test_recording_without_pull(tmp_path):
    rng = np.random.default_rng(3)
    pos = {n: np.array([900.0, 0.0, 5000.0 + 3000 * k]) + rng.normal(0, 0.1, (600, 3))
           for k, n in enumerate(["Mast frame", "Middle guide", "Inner guide"])}
    path = tmp_path / "still.tsv"
    path.write_bytes(format_qtm_tsv(list(pos), pos, 60.0).encode())
    assert_one_line_error(run_cli("characterize", str(path)), str(path), "no pull")


def test_long_gap_is_refused(tmp_path):
    path = tmp_path / "gap.tsv"
    write_synthetic_recording(analytic_sway_result(), path, n_gaps=0,
                              long_gap=("inner_guide", 8.0, 0.5))
    msg = assert_one_line_error(run_cli("characterize", str(path)), str(path),
                                "'Inner guide'", "gap of 30 frames", "--max-gap")
    assert "t = 8.000 s" in msg
    # allowed when asked for
    assert run_cli("characterize", str(path), "--max-gap", "0.6").exit_code == 0


def test_release_time_outside_recording(synth_file):
    result = run_cli("characterize", str(synth_file), "--release-time", "99")
    assert_one_line_error(result, str(synth_file), "release time 99")


def test_bad_axis(synth_file):
    assert_one_line_error(run_cli("characterize", str(synth_file), "--axis", "sideways"),
                          "--axis", "'sideways'")
