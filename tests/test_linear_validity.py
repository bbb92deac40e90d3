"""Linear models and modes: damped beside undamped, and warnings where the linearisation's
damping or first mode does not represent the nonlinear sway (issue 27).

The linear damping is BISTOP's ramp factor STEP(|theta_eq|, 0, 0, 1 deg) times c at the
static lean; at 11 m / 500 kg (Table 7.2, c3 = 1.8e10 N mm s/rad) it nearly locks j3, so the
first mode is 0.573 Hz undamped and 0.640 Hz damped, and the sway test's swing takes the ramp
factor from 0.016 to 0.73 c3 about its 0.30 c3 at the lean.
"""
import json
import warnings
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import mast
from mastsway.export.statespace import linear_model
from mastsway.physics.adams import STEP
from mastsway.simulation.modes import RAMP_BAND, linear_validity, natural_modes, pre_pull_equilibrium

LIGHT = ["clearance.penetration_full_damping_deg=0.01", "c1=1e6", "c2=1e6", "c3=1e6", "c4=1e6"]


def quiet(fun, *args):
    """fun(*args) with every warning an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return fun(*args)


def test_modes_give_damped_beside_undamped_and_agree_with_linearize():
    system, parameters = mast((), 11000.0, 500.0)
    with pytest.warns(UserWarning) as caught:
        modes = natural_modes(system, parameters)
        lm = linear_model(system, parameters)
    lam = np.linalg.eigvals(lm.A)
    osc = np.sort_complex(lam[lam.imag > 0])
    osc = osc[np.argsort(np.abs(osc))]
    assert modes.damped_natural == pytest.approx(np.abs(osc) / (2 * np.pi), rel=1e-9)
    assert modes.damped == pytest.approx(osc.imag / (2 * np.pi), rel=1e-9)
    assert modes.damping_ratios == pytest.approx(-osc.real / np.abs(osc), rel=1e-9)
    assert lm.damped_frequencies == pytest.approx(modes.damped, rel=1e-9)
    assert lm.undamped_frequencies == pytest.approx(modes.frequencies, rel=1e-9)
    assert modes.overdamped == 1 and len(modes.damped) == len(modes.frequencies) - 1
    # damping locks j3: the first frequency rises 0.573 -> 0.640 Hz (the sway test: 0.626 Hz)
    assert modes.frequencies[0] == pytest.approx(0.5729, abs=1e-3)
    assert modes.damped_natural[0] == pytest.approx(0.6397, abs=1e-3)
    assert (modes.damped < modes.damped_natural).all()
    text = [str(w.message) for w in caught]
    assert len(text) == 4                                             # two lines, each from both
    assert sum("j3's damping is 0.304 c3" in t and "ranges 0.0161-0.728 c3" in t for t in text) == 2
    assert sum("from 0.5729 Hz (undamped) to 0.6397 Hz" in t and "nearly locks" in t for t in text) == 2
    assert modes.warnings == [t.split(": ", 1)[1] for t in text[:2]]
    assert lm.warnings == modes.warnings and lm.metadata()["warnings"] == lm.warnings


def test_ramp_warning_names_the_joint_and_its_ramp_factors():
    """11 m / 1000 kg: only the ramp line (the damping moves the first mode by 0.3 %); its numbers
    are STEP of the lean and of the lean -+ the sway test's swing."""
    system, parameters = mast()
    eq = pre_pull_equilibrium(system, parameters)
    from mastsway.export.statespace import damping_matrix
    from mastsway.solvers.linear import linearize

    M, Kmat = linearize(eq.system, parameters, eq.q, eq.time, eq.switches)
    notes = linear_validity(eq, parameters, M, Kmat, damping_matrix(eq, parameters))
    assert len(notes) == 1 and notes[0].startswith("j3's damping")
    chi = np.radians(1.0)
    lean, swing = abs(eq.q[2]), abs(eq.full_pull[2] - eq.q[2])
    assert 0 < lean < chi and swing > 0
    for value in (STEP(lean, 0, 0, chi, 1), STEP(lean - swing, 0, 0, chi, 1), STEP(lean + swing, 0, 0, chi, 1)):
        assert f"{value:.3g}" in notes[0]
    lo, at = STEP(lean - swing, 0, 0, chi, 1), STEP(lean, 0, 0, chi, 1)
    assert lo < RAMP_BAND[0] * at                                    # why it warns


def test_no_warning_off_the_ramp_with_light_damping():
    """Every lean beyond a 0.01 deg ramp and c = 1e6 N mm s/rad: nothing to warn about, and
    the light damping leaves the first mode where the undamped one is."""
    system, parameters = mast(LIGHT)
    modes = quiet(natural_modes, system, parameters)
    lm = quiet(linear_model, system, parameters)
    assert modes.warnings == [] and lm.warnings == []
    assert modes.damped_natural[0] == pytest.approx(modes.frequencies[0], rel=2e-3)
    assert 0 < modes.damping_ratios[0] < 0.01


def run(*args):
    """The CLI in this process (click's runner; stdout and stderr apart), every warning shown."""
    from click.testing import CliRunner

    from mastsway.cli import main

    with warnings.catch_warnings():
        warnings.simplefilter("always")
        result = CliRunner().invoke(main, list(args))
    return SimpleNamespace(returncode=result.exit_code, stdout=result.stdout, stderr=result.stderr)


def test_modes_and_linearize_print_what_their_numbers_are(tmp_path):
    proc = run("modes", "--height", "11000", "--load", "500", "--params", "table-7.2")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "undamped modes of (K, M)" in out and "f_n [Hz]  f_d [Hz]      zeta" in out
    assert "0.5729" in out and "0.6397" in out and "(+1 overdamped)" in out
    warn = [line for line in proc.stderr.splitlines() if line.startswith("mastsway: warning: modes at")]
    assert len(warn) == 2 and "Traceback" not in proc.stderr and "UserWarning" not in proc.stderr
    data = json.loads(run("modes", "--height", "11000", "--load", "500", "--params", "table-7.2",
                          "--json").stdout)
    assert data["with_damping"]["natural_frequencies"][0] == pytest.approx(0.6397, abs=1e-3)
    assert data["with_damping"]["overdamped"] == 1 and len(data["warnings"]) == 2
    proc = run("linearize", "--height", "11000", "--load", "500", "--params", "table-7.2",
               "--out", str(tmp_path / "m.npz"))
    assert proc.returncode == 0, proc.stderr
    assert "f_n / f_d: 0.6397 / 0.6397 Hz (zeta 0.00434)" in proc.stdout
    assert "undamped (K, M; `mastsway modes`): 0.5729" in proc.stdout
    assert sum(line.startswith("mastsway: warning: linear model at") for line in proc.stderr.splitlines()) == 2
