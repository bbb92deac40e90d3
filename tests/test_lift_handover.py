"""HiLo lift across the free-lift height h_f (issue 27): a smooth hand-over, the forks on the command.

The fork-height command keeps its profile; around h_f the split between the
free-lift stroke x_f and the stage stroke x_m is blended over ``[lift]
handover_band`` (mm), so no stroke's rate jumps.  Kinematics (cheap, no
integration) and one run up and one down with the strict bounds:

* the free-lift chain never goes slack: its tension stays within 20 % of its
  value at the start of the lift (the lift's own 1000 mm/s^2 is 10 % of g; the
  sharp split took it 12 kN -> 0 -> 26 kN);
* the load follows the commanded height within 8 mm and the commanded speed
  within 50 mm/s (10 % of the 500 mm/s cruise) at every 60 Hz sample (the sharp
  split: 778 mm/s with 500 mm/s commanded).  Lifts inside one regime show the
  same 3-5 mm and 35-45 mm/s (the undamped ~10 Hz chain mode the lift excites).
"""
import numpy as np
import pytest

from mastsway.errors import MastswayInputError
from mastsway.model.lift import LiftScheme
from mastsway.model.loader import load_model
from mastsway.model.parameters import resolve_parameters
from mastsway.model.system import MM, build_system
from mastsway.physics import kernel as K
from mastsway.physics.profiles import Profile
from mastsway.scenarios.motions import Motions, trapezoid_profile
from mastsway.simulation.script import parse_script
from mastsway.simulation.simulate import Simulation

M = 1000.0
T_MOVE = 8.0
SPEED, ACCEL = 500.0, 1000.0
SETUP = ["DEACTIVATE/GFORCE, pull", "SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=7, DTOUT=0.05",
         "DEACTIVATE/MOTION, locks", "SIMULATE/STATIC"]
A_MAX = 0.5 * ACCEL + 1200.0       # mm/s^2, bound of either stroke's acceleration
ACROSS = [(2500.0, 3500.0), (4000.0, 3000.0)]      # up and down across h_f = 3400 mm


def strokes_along(system, t):
    """(x_f, x_m) mm and their rates mm/s and accelerations mm/s^2 of the bound system at times t."""
    half_m = system.profiles[K.MOT_MAIN].evaluate(t)          # the pivot stroke x_m / 2, m
    free = system.profiles[K.MOT_FREE_LIFT].evaluate(t)
    return [v / MM for v in free], [2.0 * v / MM for v in half_m]


@pytest.mark.parametrize("h0, target", ACROSS)
@pytest.mark.parametrize("jerk_time", [0.0, 0.2])
def test_handover_keeps_the_fork_height_and_no_stroke_rate_jumps(h0, target, jerk_time):
    model = load_model()
    scheme = LiftScheme.from_data(model.data)
    lift = trapezoid_profile(T_MOVE, target - h0, SPEED, ACCEL, 20.0, jerk_time)
    system = build_system(model, h0, M).with_motions(lift=lift)
    t = np.linspace(T_MOVE - 0.5, lift.t_end + 0.5, 40001)
    dt = t[1] - t[0]
    (xf, vf, af), (xm, vm, am) = strokes_along(system, t)
    h, rate, _ = lift.evaluate(t)
    h = h0 + h
    # the forks are where the command puts them (eqs. 3.6, 3.7: h = h_min + 2 x_f + S x_m)
    assert np.abs(scheme.h_min + 2 * xf + scheme.stages * xm - h).max() < 1e-8
    # rates follow the fork speed, continuously (the sharp split jumps x_f' by 250 mm/s)
    assert np.abs(2 * vf + scheme.stages * vm - rate).max() < 1e-6
    # the blend's extra acceleration s'(h) v^2 / 2 is bounded (quintic smoothstep over 200 mm:
    # 1.875 / 200 * 500^2 / 2 = 1172 mm/s^2), so a rate changes by at most A_MAX dt a sample
    for v, a in ((vf, af), (vm, am)):
        assert np.abs(a).max() < A_MAX
        assert np.abs(np.diff(v)).max() < A_MAX * dt
        if jerk_time:                      # and with a C2 command the acceleration is continuous
            assert np.abs(np.diff(a)).max() < 0.02 * ACCEL
    # outside the band the split is the thesis' (eqs. 3.6, 3.7; to 1e-6 mm: Hermite pieces) ...
    below, above = h <= scheme.h_f - 100.0, h >= scheme.h_f + 100.0
    assert below.any() and above.any()
    assert np.abs(xf[below] - (h[below] - scheme.h_min) / 2).max() < 1e-6 and np.abs(xm[below]).max() < 1e-6
    assert np.abs(xf[above] - (scheme.h_f - scheme.h_min) / 2).max() < 1e-6
    assert np.abs(xm[above] - (h[above] - scheme.h_f) / scheme.stages).max() < 1e-6
    # ... and inside it both strokes move (the hand-over: neither waits for the other)
    band = np.abs(h - scheme.h_f) < 50.0
    assert (np.abs(vf[band]) > 1.0).all() and (np.abs(vm[band]) > 1.0).all()
    # the motion ends where the static configuration of the target height is
    end = system.profiles[K.MOT_FREE_LIFT].t_end + 1.0
    (xf_end, _, _), (xm_end, _, _) = strokes_along(system, [end])
    want = scheme.strokes(target)
    assert xf_end[0] == pytest.approx(want.x_f, abs=1e-9) and xm_end[0] == pytest.approx(want.x_m, abs=1e-9)


def test_handover_band_narrows_to_start_outside_it():
    """From 3350 mm (inside h_f +- 100) up: the band is h_f +- 50, so the start's strokes are the
    configuration's own (no jump when the lift starts) and rates stay continuous."""
    model = load_model()
    scheme = LiftScheme.from_data(model.data)
    assert scheme.handover_half_width(3350.0) == 50.0 and scheme.handover_half_width(2000.0) == 100.0
    lift = trapezoid_profile(T_MOVE, 400.0, SPEED, ACCEL, 20.0, 0.2)
    system = build_system(model, 3350.0, M).with_motions(lift=lift)
    t = np.linspace(T_MOVE - 1.0, lift.t_end, 20001)
    (xf, vf, _), (xm, vm, _) = strokes_along(system, t)
    assert xf[0] == pytest.approx(system.strokes.x_f, abs=1e-9) and xm[0] == pytest.approx(0.0, abs=1e-9)
    for v in (vf, vm):
        assert np.abs(np.diff(v)).max() < 2 * A_MAX * (t[1] - t[0])     # the band is half as wide


def test_lift_inside_one_regime_is_split_exactly_as_before():
    """A lift that does not cross h_f keeps the exact affine split (its pieces are the command's)."""
    model = load_model()
    for h0, target in ((1000.0, 3000.0), (3400.0, 2400.0), (9000.0, 10000.0)):
        lift = Profile.trapezoid(T_MOVE, target - h0, SPEED, ACCEL)
        system = build_system(model, h0, M).with_motions(lift=lift)
        free = system.profiles[K.MOT_FREE_LIFT]
        assert set(lift.breaks) <= set(free.breaks) and free.breaks.size <= lift.breaks.size + 6
        (xf, _, _), (xm, _, _) = strokes_along(system, [lift.t_end + 1.0])
        want = LiftScheme.from_data(model.data).strokes(target)
        assert xf[0] == pytest.approx(want.x_f, abs=1e-9) and xm[0] == pytest.approx(want.x_m, abs=1e-9)


@pytest.mark.parametrize("band, ok", [(150.0, True), (0.0, False), (-5.0, False), (6801.0, False),
                                      ('"wide"', False)])
def test_handover_band_is_validated(tmp_path, band, ok):
    from mastsway.model.library import builtin_mast_text

    text, _ = builtin_mast_text(None)
    path = tmp_path / "mast.toml"
    path.write_text(text.replace("\nh_f = 3400.0", f"\nh_f = 3400.0\nhandover_band = {band}", 1))
    if ok:
        assert LiftScheme.from_data(load_model(path).data).handover_half_width(1000.0) == band / 2
        return
    with pytest.raises(MastswayInputError, match=r"mast\.toml.*lift\.handover_band"):
        load_model(path)


@pytest.mark.parametrize("h0, target", ACROSS)
def test_lifting_and_lowering_across_h_f_keeps_the_chain_taut_and_the_forks_on_the_command(h0, target):
    model = load_model()
    lift = trapezoid_profile(T_MOVE, target - h0, SPEED, ACCEL, 20.0, 0.2)
    motions = Motions(lift=lift)
    system = build_system(model, h0, M).with_motions(**motions.kwargs())
    steps = parse_script(SETUP + ["SIMULATE/DYNAMIC, DURATION=5, DTOUT=0.016666667"], "test", model)
    res = Simulation(system, resolve_parameters(model, None, h0, M), steps).run()
    keep = np.r_[np.diff(res.time) > 1e-12, True]           # block boundaries repeat a time
    t = res.time[keep]
    z = motions.to_carriage(t, res.body_positions["load"][keep, :2])[:, 1]
    tension = res.chain_tensions["free_lift"][keep]
    i0 = int(np.searchsorted(t, T_MOVE)) - 1
    cmd, rate, _ = lift.evaluate(t)
    during = t >= t[i0]
    assert tension[i0] > 10e3                                           # N: carries load and forks
    assert 0.8 * tension[i0] < tension[during].min() and tension[during].max() < 1.2 * tension[i0]
    # mm: below h_f the main chains take up the inner guide (~1 mm each, doubled by the pulleys)
    assert np.abs((z - z[i0]) - cmd)[during].max() < 8.0
    speed = np.gradient(z, t)
    assert np.abs(speed - rate)[during].max() < 50.0                    # mm/s
    assert np.abs(rate).max() == pytest.approx(SPEED)                   # it did cruise across h_f
