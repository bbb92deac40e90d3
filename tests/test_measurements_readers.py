"""Readers: every real QTM export in the test data loads and matches expected.json;
the header variants that the real files lack are built from them and checked too."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mastsway.errors import MastswayInputError
from mastsway.measurements.io import detect_format, read_recording

from paths import QTM_DATA, missing_testdata, needs_qtm_data

DATA = QTM_DATA
EXPECTED = json.loads((DATA / "expected.json").read_text()) if missing_testdata() is None else {}
FILES = sorted(k for k in EXPECTED if not k.startswith("_"))
TSV_3D = [f for f in FILES if f.endswith(".tsv") and EXPECTED[f].get("DATA_INCLUDED") == "3D"]

pytestmark = needs_qtm_data


@pytest.fixture(scope="module")
def recordings():
    """Each test-data file read once."""
    return {name: read_recording(DATA / name) for name in FILES}


def test_there_is_test_data():
    assert len(FILES) == 8


@pytest.mark.parametrize("name", FILES)
def test_frames_rate_and_names_match(recordings, name):
    rec, exp = recordings[name], EXPECTED[name]
    frames = exp.get("NO_OF_FRAMES", exp.get("frames"))
    assert rec.n_frames == frames
    assert rec.time.shape == (frames,)
    assert rec.rate == pytest.approx(exp.get("FREQUENCY", exp.get("frequency_hz")))
    names = exp.get("marker_names") or exp.get("body_names")
    assert rec.markers == names
    assert list(rec.positions) == names
    assert all(p.shape == (frames, 3) for p in rec.positions.values())
    assert rec.frames[0] == exp["first_frame_number"]
    assert rec.frames[-1] == exp["last_frame_number"]


@pytest.mark.parametrize("name", FILES)
def test_first_values_match(recordings, name):
    rec, exp = recordings[name], EXPECTED[name]
    if "first_data_row_per_body" in exp:  # 6DOF
        for body, first in exp["first_data_row_per_body"].items():
            xyz = rec.positions[body][0]
            if first is None:
                assert np.isnan(xyz).all()
            else:
                np.testing.assert_allclose(xyz, [first["X"], first["Y"], first["Z"]], atol=5e-6)
        return
    first = rec.positions[rec.markers[0]][0]
    if exp.get("first_data_row_first_marker_valid", True):
        np.testing.assert_allclose(first, exp["first_data_row_first_marker_xyz"], atol=5e-4)
    else:
        assert np.isnan(first).all()
        valid = exp["first_valid_sample_first_marker"]
        k = valid["frame_index_from_0"]
        np.testing.assert_allclose(rec.positions[rec.markers[0]][k], valid["xyz"], atol=1e-3)
        assert rec.frames[k] == valid["c3d_frame_number"]


@pytest.mark.parametrize("name", FILES)
def test_missing_samples_match(recordings, name):
    rec, exp = recordings[name], EXPECTED[name]
    if "missing_body_samples_per_body" in exp:
        per = exp["missing_body_samples_per_body"]
    elif "missing_per_marker" in exp:
        per = exp["missing_per_marker"]
    else:
        per = {**exp["missing_as_zero_triplet"], **exp["missing_as_empty_cells"]}
    got = {m: int(rec.missing(m).sum()) for m in rec.markers if rec.missing(m).any()}
    assert got == {m: int(v) for m, v in per.items() if v}


@pytest.mark.parametrize("name", [f for f in FILES if f.endswith(".tsv")])
def test_tsv_time_column(recordings, name):
    rec, exp = recordings[name], EXPECTED[name]
    assert rec.time[0] == pytest.approx(exp["first_time"], abs=1e-9)
    assert rec.time[-1] == pytest.approx(exp["last_time"], abs=1e-9)
    np.testing.assert_allclose(np.diff(rec.time), 1.0 / rec.rate, rtol=1e-9)


def test_gap_conventions(recordings):
    zero = recordings["paf_excel_rec2016_dynamic2_zero_gaps.tsv"]
    assert zero.meta["gap_convention"] == "zeros"
    assert np.flatnonzero(zero.missing("R_HEAD")).tolist() == list(range(222, 229))
    empty = recordings["isabella_rec2022_truv_3d_empty_gaps.tsv"]
    assert empty.meta["gap_convention"] == "empty"
    assert empty.meta["trajectory_types"] == ["Mixed"] * 4 + ["Virtual"]


def test_trimmed_tsv_equals_c3d_of_the_same_take(recordings):
    tsv = recordings["paf_excel_rec2016_dynamic3_starts_frame12.tsv"]
    c3d = recordings["paf_python_qtm2.16_dynamic3.c3d"]
    assert tsv.markers == c3d.markers
    np.testing.assert_array_equal(tsv.frames, c3d.frames)
    np.testing.assert_allclose(tsv.time, c3d.time, atol=1e-12)
    for m in tsv.markers:
        np.testing.assert_allclose(tsv.positions[m], c3d.positions[m], atol=5.01e-4)


def test_sixdof_bodies_and_rotations(recordings):
    rec = recordings["isabella_rec2022_truv_6dof_two_bodies.tsv"]
    assert rec.kind == "6dof"
    assert rec.bodies == ["Drone", "DroneElCapitan"]
    assert rec.missing("Drone").all()
    rot = rec.rotations["DroneElCapitan"]
    ok = ~rec.missing("DroneElCapitan")
    # the matrix equals Rx(roll) Ry(pitch) Rz(yaw) (SOURCES.md), checked on the first row
    exp = EXPECTED["isabella_rec2022_truv_6dof_two_bodies.tsv"]["first_data_row_per_body"]
    first = exp["DroneElCapitan"]
    ref = Rotation.from_euler("XYZ", [first["Roll"], first["Pitch"], first["Yaw"]],
                              degrees=True).as_matrix()
    np.testing.assert_allclose(rot[0], ref, atol=1e-4)
    assert np.isnan(rot[~ok]).all()
    dets = np.linalg.det(rot[ok])
    np.testing.assert_allclose(dets, 1.0, atol=1e-3)
    assert rec.meta["residuals"]["DroneElCapitan"][0] == pytest.approx(first["Residual"])


def test_virtual_marker_missing_where_body_missing(recordings):
    body = recordings["isabella_rec2022_truv_6dof_two_bodies.tsv"].missing("DroneElCapitan")
    virtual = recordings["isabella_rec2022_truv_3d_empty_gaps.tsv"].missing("DroneElCapitan - 5")
    np.testing.assert_array_equal(body, virtual)


def test_c3d_long_file_and_events(recordings):
    long = recordings["aza_qtm2021.2_template_62576frames.c3d"]
    assert long.n_frames == 62576 > 32767
    assert (~long.missing("a_supprimer")).sum() == 3
    qual = recordings["ezc3d_qtm2.17_qualisys.c3d"]
    exp = EXPECTED["ezc3d_qtm2.17_qualisys.c3d"]["events"]
    assert [e.name for e in qual.events] == exp["LABELS"]
    np.testing.assert_allclose([e.time for e in qual.events], exp["TIMES_pairs"][1::2], atol=1e-6)
    # the events lie inside the cropped take, in the same (uncropped) time base
    assert all(qual.time[0] <= e.time <= qual.time[-1] for e in qual.events)


def test_dispatch_on_content_not_extension(tmp_path):
    tsv = tmp_path / "renamed.dat"
    shutil.copy(DATA / "paf_excel_rec2016_dynamic2_zero_gaps.tsv", tsv)
    c3d = tmp_path / "renamed.bin"
    shutil.copy(DATA / "paf_python_qtm2.16_dynamic3.c3d", c3d)
    assert detect_format(tsv) == "qtm-tsv"
    assert detect_format(c3d) == "c3d"
    assert read_recording(c3d).n_frames == 197


# ---- header variants built from a real file -------------------------------

def _real_lines() -> list[str]:
    return (DATA / "reiv27_rec2026_measurement1_trajtypes.tsv").read_text().split("\n")


def _write(tmp_path: Path, lines: list[str], name: str = "variant.tsv") -> Path:
    path = tmp_path / name
    path.write_bytes("\n".join(lines).encode())
    return path


@pytest.fixture(scope="module")
def reference_recording():
    return read_recording(DATA / "reiv27_rec2026_measurement1_trajtypes.tsv")


def test_variant_without_frame_and_time_columns(tmp_path, reference_recording):
    lines = _real_lines()
    out = []
    for k, line in enumerate(lines):
        if k == 11:
            out.append("\t".join(line.rstrip("\r").split("\t")[2:]) + "\r")
        elif k > 11 and line:
            out.append("\t".join(line.split("\t")[2:]))
        else:
            out.append(line)
    rec = read_recording(_write(tmp_path, out))
    assert rec.n_frames == reference_recording.n_frames
    np.testing.assert_allclose(rec.time, reference_recording.time, atol=1e-12)
    for m in rec.markers:
        np.testing.assert_array_equal(rec.positions[m], reference_recording.positions[m])


def test_variant_without_column_header_row(tmp_path, reference_recording):
    lines = _real_lines()
    for strip_frame_time in (False, True):
        out = lines[:11] + [("\t".join(ln.split("\t")[2:]) if strip_frame_time else ln)
                            for ln in lines[12:] if ln]
        rec = read_recording(_write(tmp_path, out))
        assert rec.markers == reference_recording.markers
        assert rec.meta["has_column_header"] is False
        assert rec.meta["has_frame_time_columns"] is (not strip_frame_time)
        np.testing.assert_array_equal(rec.positions["New 0015"],
                                      reference_recording.positions["New 0015"])


def test_variant_with_events_and_file_version(tmp_path, reference_recording):
    lines = _real_lines()
    out = (["FILE_VERSION\t2.0.0\r"] + lines[:11] + ["EVENT\tPull\t101\t1.000\r",
                                                     "EVENT\tRelease\t1501\t15.000\r"]
           + lines[11:])
    rec = read_recording(_write(tmp_path, out))
    assert [(e.name, e.frame, e.time) for e in rec.events] == [("Pull", 101, 1.0),
                                                               ("Release", 1501, 15.0)]
    assert rec.n_frames == reference_recording.n_frames
    assert rec.meta["header"]["FILE_VERSION"] == ["2.0.0"]


def test_sixdof_without_column_header(tmp_path):
    lines = (DATA / "isabella_rec2022_truv_6dof_two_bodies.tsv").read_text().split("\n")
    full = read_recording(DATA / "isabella_rec2022_truv_6dof_two_bodies.tsv")
    rec = read_recording(_write(tmp_path, lines[:13] + lines[14:]))
    np.testing.assert_array_equal(rec.positions["DroneElCapitan"], full.positions["DroneElCapitan"])
    np.testing.assert_array_equal(rec.rotations["DroneElCapitan"], full.rotations["DroneElCapitan"])


# ---- CSV ------------------------------------------------------------------

def test_csv_one_column_per_marker(tmp_path):
    path = tmp_path / "plain.csv"
    t = np.arange(0, 2, 0.01)
    path.write_text("time,A,B\n" + "\n".join(f"{a:.2f},{np.sin(a):.4f},"
                                             f"{'' if k == 7 else f'{np.cos(a):.4f}'}"
                                             for k, a in enumerate(t)) + "\n")
    rec = read_recording(path)
    assert rec.kind == "1d" and rec.markers == ["A", "B"]
    assert rec.rate == pytest.approx(100.0)
    np.testing.assert_allclose(rec.positions["A"][:, 0], np.round(np.sin(t), 4))
    assert rec.missing("B").sum() == 1 and rec.missing("B")[7]


def test_csv_three_columns_per_marker_semicolon(tmp_path):
    path = tmp_path / "xyz.csv"
    rows = ["Time (s);M1 X;M1 Y;M1 Z"] + [f"{k / 60:.5f};{k}.5;{-k};{2 * k}" for k in range(10)]
    path.write_text("\n".join(rows))
    rec = read_recording(path)
    assert rec.kind == "3d" and rec.markers == ["M1"]
    np.testing.assert_allclose(rec.positions["M1"][3], [3.5, -3, 6])


def test_bad_variant_raises_input_error(tmp_path):
    lines = _real_lines()
    lines[14] = lines[14].replace("\t", "\tx", 1)
    with pytest.raises(MastswayInputError, match=r"line 15.*'x"):
        read_recording(_write(tmp_path, lines))
