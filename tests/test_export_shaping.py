"""Input shapers: exact command sums, cancellation in the linear model, sensitivity, bad input."""
import numpy as np
import pytest

from conftest import mast
from mastsway.errors import MastswayInputError
from mastsway.export.commands import Command, study
from mastsway.export.response import linear_response
from mastsway.export.shaping import design, vibration_ratio
from mastsway.export.statespace import linear_model
from mastsway.physics.profiles import Profile

REACH = dict(t0=0.5, distance=500.0, v_max=300.0, a_max=500.0)      # mm, mm/s, mm/s^2


def test_shaped_command_is_the_exact_sum_of_shifted_commands():
    cmd = Profile.trapezoid(**REACH)
    zvd = design("zvd", 0.47, 0.02)
    shaped = zvd.shape(cmd)
    t = np.linspace(0.0, shaped.t_end + 1.0, 4001)
    for k in range(3):                       # value, rate, acceleration (which jumps)
        want = sum(a * cmd.shifted(ti).evaluate(t)[k] for a, ti in zip(zvd.amplitudes, zvd.times))
        assert np.abs(shaped.evaluate(t)[k] - want).max() < 1e-9 * REACH["distance"]
    assert shaped.evaluate([shaped.t_end])[0][0] == pytest.approx(REACH["distance"])
    assert shaped.t_end - cmd.t_end == pytest.approx(zvd.duration)
    assert zvd.amplitudes.sum() == pytest.approx(1.0)


def _modal_amplitudes(lm, x):
    lam, vec = np.linalg.eig(lm.A)
    return lam, np.abs(np.linalg.solve(vec, x))


@pytest.mark.parametrize("name", ["zv", "zvd"])
def test_shaper_on_the_first_mode_cancels_its_residual_in_the_linear_model(name):
    """Reach command through the linear model (base acceleration input): after the shaped command,
    the first mode's modal coordinate is < 1e-6 of the unshaped one; a shaper 10 % off in
    frequency leaves far more, and the other modes are not cancelled."""
    system, parameters = mast()
    lm = linear_model(system, parameters, ["base_x"], ["markers"])
    cmd = Profile.trapezoid(**REACH)
    good = design(name, lm.frequencies[0], lm.damping_ratios[0])
    off = design(name, 1.1 * lm.frequencies[0], lm.damping_ratios[0])
    t_after = good.shape(cmd).t_end + 0.2
    n = lm.A.shape[0]

    def state(profile):
        return linear_response(lm.A, lm.B, np.eye(n), np.zeros((n, 1)), [(profile, 2)], 0.0, [t_after])[-1]

    lam, plain = _modal_amplitudes(lm, state(cmd))
    first = int(np.argmin(np.abs(lam - lm.frequencies[0] * 2j * np.pi * np.sqrt(1 - lm.damping_ratios[0] ** 2)
                                 + lm.damping_ratios[0] * 2 * np.pi * lm.frequencies[0])))
    _, shaped = _modal_amplitudes(lm, state(good.shape(cmd)))
    _, detuned = _modal_amplitudes(lm, state(off.shape(cmd)))
    assert plain[first] > 1e-3
    assert shaped[first] < 1e-6 * plain[first]
    assert detuned[first] > 1e-3 * plain[first]
    others = [i for i in range(n) if abs(lam[i].imag) > 1.5 * abs(lam[first].imag)]
    assert max(shaped[i] / plain[i] for i in others) > 0.05


def test_sensitivity_curves_zv_first_order_zvd_second_order():
    """V(omega) = 0 at the design frequency; ZV grows linearly with a frequency error, ZVD quadratically."""
    zv, zvd = design("zv", 0.5, 0.03), design("zvd", 0.5, 0.03)
    assert vibration_ratio(zv, 0.5, 0.03)[0] < 1e-12 and vibration_ratio(zvd, 0.5, 0.03)[0] < 1e-12
    small, big = vibration_ratio(zv, [0.505, 0.51], 0.03)
    assert big / small == pytest.approx(2.0, rel=0.05)
    small, big = vibration_ratio(zvd, [0.505, 0.51], 0.03)
    assert big / small == pytest.approx(4.0, rel=0.1)
    assert vibration_ratio(zvd, 0.6, 0.03)[0] < vibration_ratio(zv, 0.6, 0.03)[0]
    assert zvd.duration == pytest.approx(2 * zv.duration)


@pytest.mark.parametrize("f, zeta", [(0.0, 0.05), (0.5, 1.0), (0.5, 1.7), (float("nan"), 0.1)])
def test_shaper_for_a_configuration_that_does_not_oscillate_is_refused(f, zeta):
    with pytest.raises(MastswayInputError, match="does not oscillate"):
        design("zv", f, zeta)


@pytest.mark.parametrize("args, words", [
    (["--frequency", "0.45", "--damping", "1.3"], "does not oscillate"),
    (["--shapers", "zv,ei"], "--shapers zv,ei: unknown name 'ei'"),
    (["--frequency", "0.45"], "--frequency and --damping together"),
])
def test_shape_cli_bad_input_is_one_line_exit_2(tmp_path, args, words):
    from click.testing import CliRunner

    from mastsway.cli import main
    result = CliRunner().invoke(main, ["shape", "--height", "11000", "--load", "1000", "--distance", "500",
                                       "--v-max", "300", "--a-max", "500", "--out", str(tmp_path / "s"), *args])
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == 2 and len(lines) == 1, result.output
    assert words in lines[0] and lines[0].startswith("mastsway: error:")


def test_zv_cuts_the_nonlinear_residual_to_half_a_percent_at_the_design_point():
    """The full nonlinear mast (clearance as in the model): ZV and ZVD designed on the linear model's
    first mode leave 0.5 % and 0.1 % of the unshaped reach command's residual sway (the README's
    example: 129 mm unshaped, 0.6 mm ZV, 0.1 mm ZVD), at a time cost of half a period (ZV) and
    one period (ZVD)."""
    system, parameters = mast()
    told = []
    res = study(system, parameters, Command("reach", **{k: v for k, v in REACH.items() if k != "t0"}),
                progress=told.append)
    assert told == ["1 of 3: unshaped", "2 of 3: ZV", "3 of 3: ZVD"]       # shape's progress lines
    m = res.marker
    plain, zv, zvd = res.runs
    assert plain.residual[m] == pytest.approx(129.0, abs=1.0)     # mm: the unshaped reach leaves sway
    assert zv.residual[m] <= 0.006 * plain.residual[m]           # measured 0.48 %
    assert zvd.residual[m] <= 0.0015 * plain.residual[m]         # measured 0.09 %
    assert zv.residual[m] == pytest.approx(0.6, abs=0.1) and zvd.residual[m] == pytest.approx(0.1, abs=0.05)
    period = 1.0 / (res.frequency * np.sqrt(1 - res.damping_ratio ** 2))
    assert zv.duration - plain.duration == pytest.approx(period / 2)
    assert zvd.duration - plain.duration == pytest.approx(period)


@pytest.mark.filterwarnings("ignore::mastsway.model.catalogue.CapacityWarning")       # 1300 kg at 11 m
@pytest.mark.filterwarnings("ignore::mastsway.simulation.modes.LinearValidityWarning")
def test_robustness_rows_match_independent_runs_at_each_off_design_point():
    """`shape --vary load`: each off-design row's residuals are the off-design mast's own
    unshaped and ZV runs (run_command there, the marker of the design point), its ratios are
    theirs, its frequency is the off-design linear model's first mode (a lighter load sways
    faster, a heavier one slower) and its linear ratio is V(f_off) of the design's shaper."""
    from mastsway.export.commands import run_command
    from mastsway.model.loader import load_model
    from mastsway.model.system import build_system
    system, parameters = mast()
    cmd = Command("reach", distance=300.0, v_max=300.0, a_max=500.0)
    window = 1.5
    off = [("load", load, build_system(load_model(None, []), system.height, load), parameters) for load in (700.0, 1300.0)]
    res = study(system, parameters, cmd, names=("zv",), window=window, off_design=off)
    m = res.marker
    zv = design("zv", res.frequency, res.damping_ratio)
    assert [r["value"] for r in res.robustness] == [700.0, 1300.0]
    for row, (_, load, sys_v, par_v) in zip(res.robustness, off):
        plain = run_command(sys_v, par_v, cmd, cmd.profile(), "unshaped", window).residual[m]
        shaped = run_command(sys_v, par_v, cmd, zv.shape(cmd.profile()), "ZV", window).residual[m]
        assert row["residual_mm_unshaped"] == pytest.approx(plain, rel=1e-9), load
        assert row["residual_mm_ZV"] == pytest.approx(shaped, rel=1e-9), load
        assert row["ratio_unshaped"] == 1.0
        assert row["ratio_ZV"] == pytest.approx(shaped / plain, rel=1e-9)
        assert 0.0 < row["ratio_ZV"] < 1.0                 # off design ZV still helps, not perfectly
        f_v = linear_model(sys_v, par_v, ["base_x"], ["markers"]).frequencies[0]
        assert row["frequency_hz"] == pytest.approx(f_v, rel=1e-9)
        assert row["frequency_ratio"] == pytest.approx(f_v / res.frequency, rel=1e-9)
        assert (row["frequency_ratio"] > 1.0) == (load < system.load)
        assert row["linear_ratio_ZV"] == pytest.approx(vibration_ratio(zv, f_v, res.damping_ratio)[0], rel=1e-9)
        assert row["linear_ratio_ZV"] > 1e-3
