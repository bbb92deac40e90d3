"""Issue 9, results a user can trust: hostile command-line input gives one line and exit 2,
reports say what failed, and outputs appear whole or not at all."""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mastsway.cli import main
from mastsway.errors import MastswayInputError
from mastsway.identification.analysis import SweepAnalysis, Sweep, sensitivity
from mastsway.identification.batch import Evaluation
from mastsway.measurements.characteristics import characterize_marker, free_decay
from mastsway.measurements.preprocess import parse_marker_map
from mastsway.measurements.synth import analytic_sway_result, write_synthetic_recording
from mastsway.model.loader import PARAMETER_NAMES
from mastsway.trace import SwayTrace

MAST = ["--height", "11000", "--load", "1000"]


def run_cli(*args: str):
    return CliRunner().invoke(main, list(args))


def one_line_error(result, *fragments: str) -> str:
    """Exit 2 and exactly one 'mastsway: error:' line on stderr holding every fragment."""
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    assert "Traceback" not in result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mastsway: error: "), result.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def recording(tmp_path) -> Path:
    path = tmp_path / "sway.tsv"
    write_synthetic_recording(analytic_sway_result(), path)
    return path


# ------------------------------------------------------------ measurements --
@pytest.mark.parametrize("option, value", [("--window", "nan"), ("--window", "inf"), ("--axis", "nan"),
                                           ("--axis", "infdeg"), ("--max-gap", "nan")])
def test_characterize_refuses_non_finite_options(recording, option, value):
    one_line_error(run_cli("characterize", str(recording), option, value), option)


@pytest.mark.parametrize("value", ["-1", "nan", "inf"])
def test_fit_refuses_a_screening_window_that_is_no_number_of_seconds(recording, tmp_path, value):
    one_line_error(run_cli("fit", str(recording), "--height", "11000", "--load", "1000", "--screen", value,
                           "--out", str(tmp_path / "fit")), f"--screen {value}")
    assert not (tmp_path / "fit").exists()


@pytest.mark.parametrize("spec, fragment", [("mast_frame=Mast frame,mast_frame=Inner guide", "given twice"),
                                            ("mast_frame=Mast frame,inner_guide=Mast frame", "for both")])
def test_marker_map_given_twice_is_an_error(recording, spec, fragment):
    with pytest.raises(MastswayInputError, match=fragment):
        parse_marker_map(spec)
    one_line_error(run_cli("characterize", str(recording), "--marker-map", spec), "--marker-map", fragment)


@pytest.mark.parametrize("name", ["secrets.txt", "secrets.tsv"])
def test_error_for_a_file_that_is_no_recording_never_echoes_it(tmp_path, name):
    path = tmp_path / name
    path.write_text("password = hunter2-SECRET\nroot:x:0:0\n")
    line = one_line_error(run_cli("inspect", str(path)), str(path), "expected").replace(str(path), "FILE")
    assert "hunter2" not in line and "SECRET" not in line and "root" not in line


def test_synth_refuses_nan_noise_and_an_idle_time_beyond_memory(tmp_path, monkeypatch):
    out = tmp_path / "rec.tsv"
    one_line_error(run_cli("synth", *MAST, "--noise", "nan", "--out", str(out)), "--noise")
    one_line_error(run_cli("synth", *MAST, "--idle", "inf", "--out", str(out)), "--idle")
    monkeypatch.setattr("mastsway.runtime.budget.memory_limit", lambda: 10 * 2 ** 20)   # a 10 MiB machine
    # 1000 s of idle at 60 Hz: 60,000 frames of 9 coordinates, ~54 MB as built: refused up front
    one_line_error(run_cli("synth", *MAST, "--idle", "1000", "--out", str(out)), "--idle 1000 s", "GiB")
    assert not out.exists()


def test_characteristics_call_an_overdamped_trace_no_oscillation():
    """A release that creeps back (two real exponentials) and a marker at rest have no
    frequency (not even the periodogram's peak) or damping ratio to report; a damped sinusoid
    keeps its exact f and zeta."""
    t = np.arange(0.0, 6.0, 1 / 60)
    creep = characterize_marker(t, 10 * (1.5 * np.exp(-0.4 * t) - 0.5 * np.exp(-1.2 * t)))
    assert not creep.oscillates and math.isnan(creep.frequency) and math.isnan(creep.damping_ratio)
    assert math.isnan(creep.frequency_spectral) and creep.to_dict()["frequency_spectral"] is None
    # a marker at rest (its samples only rounded): the periodogram's peak is rounding noise
    still = characterize_marker(t, np.round(12.3 + 1e-7 * np.sin(7 * t), 6))
    assert not still.oscillates and math.isnan(still.frequency_spectral) and math.isnan(still.frequency)
    sway = characterize_marker(t, 10 * free_decay(t, 1.0, 0.05))
    assert sway.oscillates and sway.frequency == pytest.approx(1.0, rel=1e-6)
    assert sway.frequency_spectral == pytest.approx(1.0, abs=1 / 6)     # the periodogram's bin: 1/6 Hz
    assert sway.damping_ratio == pytest.approx(0.05, rel=1e-4)


# -------------------------------------------------------------------- sweep --
def _trace(x: np.ndarray, t: np.ndarray) -> SwayTrace:
    return SwayTrace(t, {"mast_frame": x})


def test_sweep_names_failures_formats_ranges_and_calls_overdamped_what_it_is(capsys, tmp_path):
    from mastsway.cli.fit_cmds import _print_sweep
    from mastsway.identification.analysis import characteristics

    t = np.arange(0.0, 6.0, 1 / 60)
    swing = _trace(-419.31 * free_decay(t, 0.8, 0.05), t)
    other = _trace(170.36 * free_decay(t, 0.9, 0.06), t)
    creep = _trace(-50 * (1.5 * np.exp(-0.4 * t) - 0.5 * np.exp(-1.2 * t)), t)
    base = dict.fromkeys(PARAMETER_NAMES, 1.0)
    evs = [Evaluation("a", "c", base, True, "", swing), Evaluation("b", "c", base, True, "", other),
           Evaluation("c", "c", base, True, "", creep),
           Evaluation("d", "c", base, False, "no equilibrium: the mast tips over", None)]
    chars = [{"mast_frame": characteristics(e.trace, "mast_frame")} if e.ok else None for e in evs]
    analysis = SweepAnalysis(base, evs[0], chars[0], [Sweep("c3", [1e8, 1e9, 1e12, 1e13], evs, chars)],
                             ["mast_frame"])
    _print_sweep(analysis, (4, 4, 0, 1), tmp_path)
    out = capsys.readouterr().out
    assert "-419.31 .. 170.36" in out and "-419.31-170.36" not in out
    assert "c3 = 1e+13 failed: no equilibrium: the mast tips over" in out
    assert "overdamped / no oscillation at 1e+12" in out
    summary = analysis.summary()[0]
    assert summary["no_oscillation"] == [1e12]
    assert summary["frequency_max"] == pytest.approx(0.9, rel=1e-6)   # the creep's "f" is not in the range


# -------------------------------------------------------------- sensitivity --
class FailingEvaluator:
    """Stands in for a BatchEvaluator: the output is log10(kappa1) + 0 * c3, and every sample with
    kappa1 above ``limit`` fails (as a mast that tips over would)."""

    def __init__(self, limit: float):
        self.limit = limit

    def evaluate(self, candidates, desc=""):
        out = []
        for p in candidates:
            ok = p["kappa1"] <= self.limit
            trace = SwayTrace(np.array([0.0, 1.0]), {"mast_frame": np.array([math.log10(p["kappa1"]), 0.0])})
            out.append(Evaluation("k", "c", p, ok, "" if ok else "no equilibrium", trace if ok else None))
        return out


@pytest.mark.parametrize("limit, conclusive", [(1e12, True), (5e9, False)])
def test_sensitivity_shows_failures_and_refuses_what_the_survivors_cannot_support(limit, conclusive):
    from mastsway.identification.plots import sensitivity_figure

    base = dict.fromkeys(PARAMETER_NAMES, 1.0)
    bounds = {"kappa1": (1e9, 1e10), "c3": (1e8, 1e10), "c1": (1.0, 1e4)}
    result = sensitivity(FailingEvaluator(limit), base, bounds, lambda tr: float(tr.deflection["mast_frame"][0]),
                         "out", "morris", samples=10, seed=3)
    assert result.groups == 10 and result.conclusive is conclusive
    if conclusive:
        assert result.failed == 0 and sorted(result.no_effect) == ["c1", "c3"] and result.note == ""
        return
    assert result.dropped > 0.25 * result.groups and result.no_effect == []
    assert f"{result.dropped} of 10 trajectories dropped" in result.note and "no conclusion" in result.note
    assert result.to_dict()["conclusive"] is False
    fig = sensitivity_figure(result)
    title = fig.axes[0].get_title()
    assert f"{result.failed} of {result.evaluations} simulations failed" in title and "NO CONCLUSION" in title


# ------------------------------------------------------------------ outputs --
def test_staged_outputs_appear_together_or_not_at_all(tmp_path):
    from mastsway.files.outputs import StagedOutputs

    a, b = tmp_path / "a.csv", tmp_path / "b.json"
    a.write_text("old a")
    with pytest.raises(RuntimeError):
        with StagedOutputs() as staged:
            staged.text(a, "new a")
            staged.text(b, "new b")
            raise RuntimeError("the run failed after writing")
    assert a.read_text() == "old a" and not b.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]          # no temporary left
    with StagedOutputs() as staged:
        staged.text(a, "new a")
        staged.text(b, "new b")
    assert a.read_text() == "new a" and b.read_text() == "new b"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "b.json"]
    assert oct(a.stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_outputs_replace_a_symlink_instead_of_writing_through_it(tmp_path):
    from mastsway.files.outputs import write_text

    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    link = tmp_path / "result.json"
    link.symlink_to(victim)
    write_text(link, "{}\n")
    assert victim.read_text() == "precious"
    assert not link.is_symlink() and link.read_text() == "{}\n"


def test_unwritable_output_is_refused_before_any_work(tmp_path):
    one_line_error(run_cli("simulate", *MAST, "--out", "/proc/sway.csv"), "--out /proc/sway.csv")
    one_line_error(run_cli("fit", str(tmp_path / "none.tsv"), *MAST, "--out", "/proc/fit-out"), "--out /proc/fit-out")
    one_line_error(run_cli("simulate", *MAST, "--out", str(tmp_path / "s.csv"), "--plot", str(tmp_path / "s.xyz")),
                   "--plot", "image format")


def test_fit_refuses_a_global_search_without_simulations(recording, tmp_path):
    one_line_error(run_cli("fit", str(recording), *MAST, "--method", "global", "--max-evals", "0",
                           "--out", str(tmp_path / "f")), "--max-evals 0")


@pytest.mark.parametrize("setting, fragment", [("criterion.window_s=0", "criterion.window_s = 0"),
                                               ("pull.body=reach_carriage", "grounded")])
def test_model_settings_without_meaning_are_refused_by_the_commands(tmp_path, setting, fragment):
    one_line_error(run_cli("simulate", *MAST, "--set", setting, "--out", str(tmp_path / "s.csv")), fragment)
    assert not (tmp_path / "s.csv").exists()


def test_simulate_replaces_its_outputs_only_when_it_succeeds(tmp_path):
    out, victim = tmp_path / "sway.csv", tmp_path / "victim.csv"
    victim.write_text("precious\n")
    out.symlink_to(victim)
    result = run_cli("simulate", *MAST, "--params", "table-7.2", "--out", str(out))
    assert result.exit_code == 0, result.output
    assert victim.read_text() == "precious\n" and not out.is_symlink()
    assert out.read_text().startswith("time,mast_frame")
    # a solver setting too loose for the stated accuracy is named on stderr; one that cannot
    # mean anything (static_tol = 1: 108 mm instead of 62.7 mm) is refused
    warned = run_cli("static", *MAST, "--set", "solver.rtol=0.005")
    assert "warning: solver.rtol = 0.005" in warned.stderr
    refused = run_cli("static", *MAST, "--set", "solver.static_tol=1")
    assert refused.exit_code == 2 and "solver.static_tol" in refused.stderr


def test_predict_prints_frequency_damping_and_deflection(tmp_path):
    from mastsway.campaign.maps import FittedPoint, build_map
    from mastsway.model.loader import load_model
    from mastsway.model.parameters import resolve_parameters

    model = load_model(None, [])
    pts = [FittedPoint(h, m, resolve_parameters(model, "table-7.2", h, m).as_dict())
           for h in (9500.0, 11000.0) for m in (500.0, 1000.0)]
    build_map(pts, "polynomial", ("kappa1", "c3")).save(tmp_path / "map.json")
    result = run_cli("predict", *MAST, "--map", str(tmp_path / "map.json"), "--out", str(tmp_path / "p.csv"))
    assert result.exit_code == 0, result.output
    assert "frequency [Hz]" in result.output and "damping ratio" in result.output
    assert "deflection [mm]" in result.output
    rows = [line.split() for line in result.output.splitlines() if line.startswith(("mast_frame", "inner_guide"))]
    assert len(rows) == 2 and 0.1 < float(rows[0][1]) < 2.0 and float(rows[1][3]) > float(rows[0][3]) > 0


@pytest.mark.parametrize("steps, fragment", [
    ('["SIMULATE/STATIC"]', "no SIMULATE/DYNAMIC step"),                        # IndexError before
    ('["SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=nan, DTOUT=0.01"]', "must be finite"),
    ('["SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=10, DTOUT=1e-9"]', "output samples"),  # 74.5 GiB before
])
def test_scripts_that_cannot_run_are_refused_by_the_commands(tmp_path, steps, fragment):
    one_line_error(run_cli("simulate", *MAST, "--set", f"script.steps={steps}", "--out", str(tmp_path / "s.csv")),
                   "script", fragment)
