"""Tests for the areas where planted bugs survived the suite (issue 27, section 5): the motion's
end for expression motions, lift jerk ramps, degenerate STEP arguments, the campaign fit
fingerprint's inputs, and the derived mast classes (model/derive.py).  All cheap: no
integration."""
import tomllib
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from mastsway.errors import MastswayInputError
from mastsway.model.loader import load_model
from mastsway.model.system import build_system
from mastsway.physics.adams import step5_rates, step5_scalar, step_scalar
from mastsway.physics.expressions import Expression
from mastsway.scenarios import load_scenario
from mastsway.scenarios.motions import accelerating_span
from mastsway.scenarios.results import motion_window
from mastsway.scenarios.spec import read_scenario

STEPS = """[script]
steps = ["DEACTIVATE/GFORCE, pull", "SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=7, DTOUT=0.05",
         "DEACTIVATE/MOTION, locks", "SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=20, DTOUT=0.05"]
"""


@pytest.fixture(scope="module")
def system():
    return build_system(load_model(), 9000.0, 1000.0)


def _motions(tmp_path, system, base: str):
    path = tmp_path / "s.toml"
    path.write_text(STEPS + "[base]\n" + base)
    return read_scenario(path).motions(system)


# ------------------------------------------------------ the motion's end --
@pytest.mark.parametrize("base, span", [
    ('x = "STEP5(time, 8, 0, 9.5, 100)"', (8.0, 9.5)),
    ('x = "STEP5(time, 8, 0, 9.5, 100) - STEP(time, 10, 0, 11.25, 20)"', (8.0, 11.25)),
    ('x = "50 + STEP5(time, 9, 0, 10, -100)"\npitch = "STEP5(time, 8.5, 0, 12, 0.001)"', (8.5, 12.0)),
    ('z = "STEP5(time, 8, 0, 9, 3) * STEP5(time, 8.5, 1, 10, 2)"', (8.0, 10.0)),
    ('x = "100 * time"', None),                         # constant speed: nothing accelerates
    ('x = "25"', None),
])
def test_expression_motions_end_where_they_stop_accelerating(tmp_path, system, base, span):
    """The window (and so residual and settling, measured after its end) of an expression
    motion is the span in which it accelerates, not the profile's [0, t_end] pieces."""
    motions = _motions(tmp_path, system, base)
    if span is None:
        assert motions.active is None
        sim = SimpleNamespace(release_time=None, pre_pull_time=None, time=np.array([0.0, 27.0]))
        assert motion_window(motions, sim) == (27.0, 27.0)
        return
    assert motions.active == pytest.approx(span, abs=1e-9)
    assert motion_window(motions, SimpleNamespace(release_time=None)) == pytest.approx(span, abs=1e-9)
    for prof in motions.profiles.values():
        assert prof.t_end == pytest.approx(27.0)        # the pieces run to the script's end


def test_accelerating_span_ignores_held_pieces():
    from mastsway.physics.profiles import Profile

    step = Profile.step5(3.0, 0.0, 4.0, 2.0)
    assert accelerating_span(step) == (3.0, 4.0)
    assert accelerating_span(step.refined([0.0, 1.0, 3.5, 10.0])) == (3.0, 4.0)
    assert accelerating_span(Profile.constant(5.0)) is None


# ----------------------------------------------------------- jerk ramps --
def test_lift_jerk_time_ramps_the_lift_acceleration(system):
    """[lift] jerk_time (lift-stop: 0.2 s): the acceleration ramps as a STEP5 (peak jerk
    1.875 a / tj), the lift starts at `start`, ends 1000 mm up; jerk_time = 0 jumps."""
    t = np.linspace(7.0, 12.0, 50001)
    dt = t[1] - t[0]
    smooth = load_scenario("lift-stop").motions(system).lift
    sharp = load_scenario("lift-stop").with_settings(["jerk_time=0"]).motions(system).lift
    slow = load_scenario("lift-stop").with_settings(["jerk_time=0.4"]).motions(system).lift
    for prof, tj in ((smooth, 0.2), (slow, 0.4)):
        v, r, a = prof.evaluate(t)
        jerk = np.abs(np.diff(a)).max() / dt
        assert jerk == pytest.approx(1.875 * 1000.0 / tj, rel=0.02)
        assert np.abs(a).max() == pytest.approx(1000.0, rel=1e-5)
        assert t[np.flatnonzero(np.abs(r) > 1e-9)[0]] == pytest.approx(8.0, abs=1e-3)
        assert prof.evaluate(27.0)[0][0] == pytest.approx(1000.0, abs=1e-8)
        # the ramps delay the motion by tj/2: it ends later than the sharp one by that
        assert accelerating_span(prof)[1] == pytest.approx(accelerating_span(sharp)[1] + tj, abs=1e-9)
    _, _, a = sharp.evaluate(t)
    assert np.abs(np.diff(a)).max() == pytest.approx(1000.0)              # a jump of the full limit
    with pytest.raises(MastswayInputError, match=r"lift\.jerk_time = 'jerk_time' = -0\.1: must be >= 0 s"):
        load_scenario("lift-stop").with_settings(["jerk_time=-0.1"]).motions(system)


# ------------------------------------------------- degenerate STEP args --
@pytest.mark.parametrize("text", ["STEP5(time, 2, 0, 2, 1)", "STEP(time, 2, 0, 2, 1)",
                                  "STEP5(time, 2, 0, 1.999, 1)", "STEP(time, 0, 0, nan, 1)",
                                  "STEP5(time, inf, 0, inf, 1)"])
def test_zero_width_and_reversed_steps_are_refused(text):
    with pytest.raises(MastswayInputError, match=r"needs x0 < x1|not allowed|not finite"):
        Expression.parse(text, "base.x", {"nan": float("nan"), "inf": float("inf")})


def test_steps_with_equal_ends_are_constant_and_scalar_steps_do_not_divide_by_zero():
    e = Expression.parse("STEP5(time, 1, 4, 3, 4) + STEP(time, 2, -1, 5, -1)")
    v, r, a = e.evaluate(np.linspace(0.0, 6.0, 61))
    assert np.all(v == 3.0) and not r.any() and not a.any()
    assert accelerating_span(e.to_profile(10.0)) is None
    # the compiled Adams functions at a zero-width step: h0 up to x0, h1 after, no NaN
    for fun in (step_scalar.py_func if hasattr(step_scalar, "py_func") else step_scalar, step5_scalar):
        assert fun(1.0, 1.0, 2.0, 1.0, 5.0) == 2.0 and fun(1.0 + 1e-12, 1.0, 2.0, 1.0, 5.0) == 5.0
    assert step5_rates(1.0 + 1e-12, 1.0, 2.0, 1.0, 5.0) == (5.0, 0.0, 0.0)


@pytest.mark.parametrize("field, text", [
    ("motions.main", "STEP5(time, 3, 0, 3, x_m/2)"),
    ("motions.main", "STEP5(time, 4, 0, 3, x_m/2)"),
    ("motions.free_lift", "STEP5(time, 0.5, 0, 0.5, x_f)"),
])
def test_model_file_motion_steps_need_t1_after_t0(field, text):
    with pytest.raises(MastswayInputError, match=f"{field}.*t1 > t0"):
        load_model(None, [f'{field}="{text}"'])


# ------------------------------------------------- campaign fingerprint --
def test_fit_fingerprint_follows_marker_map_release_time_and_base_parameters(tmp_path):
    from mastsway.campaign.runner import fit_fingerprint
    from mastsway.campaign.spec import Campaign, Configuration, FitSettings, MapSettings

    rec = tmp_path / "h11000_m1000.tsv"
    rec.write_text("recording\n")
    conf = Configuration(11000.0, 1000.0, rec, {"mast_frame": "M1", "inner_guide": "M3"}, 12.5)
    camp = Campaign(tmp_path / "campaign.toml", "c", (conf,), FitSettings(), MapSettings())
    data = {"model": 1}
    base = fit_fingerprint(camp, conf, data)
    assert fit_fingerprint(camp, conf, data) == base                        # deterministic
    changed = {
        "marker map": fit_fingerprint(camp, replace(conf, markers={"mast_frame": "M2", "inner_guide": "M3"}), data),
        "marker map keys": fit_fingerprint(camp, replace(conf, markers={"mast_frame": "M1"}), data),
        "release time": fit_fingerprint(camp, replace(conf, release_time=12.6), data),
        "no release time": fit_fingerprint(camp, replace(conf, release_time=None), data),
        "base parameters": fit_fingerprint(replace(camp, base_parameters="table-7.2"), conf, data),
        "model": fit_fingerprint(camp, conf, {"model": 2}),
        "fit window": fit_fingerprint(replace(camp, fit=replace(camp.fit, window=5.0)), conf, data),
    }
    for what, print_ in changed.items():
        assert print_ != base, what
    assert len(set(changed.values())) == len(changed)
    rec.write_text("another recording\n")
    assert fit_fingerprint(camp, conf, data) != base                        # the recording's content
    rec.write_text("recording\n")
    # the screening window changes only the cost, not the result: same fingerprint
    assert fit_fingerprint(replace(camp, fit=replace(camp.fit, screen=0.0)), conf, data) == base


# ------------------------------------------------------- model/derive.py --
MASTS = Path(__file__).resolve().parents[1] / "mastsway" / "data" / "masts"


@pytest.mark.parametrize("name", ["triplex-hilo-2.0t", "triplex-hilo-2.0t-hd", "triplex-hilo-2.5t"])
def test_derived_library_files_are_what_the_rules_give(name):
    """The shipped files are derive()'s output (values, parsed), and the rules hold: sections'
    masses x mass ratio, inertias x mass ratio z^2, z (not x, y) stretched, chains' L0 with their
    geometry, stiffness x stiffness ratio, and a roller overlap of >= 491 mm at h_max."""
    from mastsway.model import derive as D
    from mastsway.model.lift import LiftScheme

    base = tomllib.loads((MASTS / f"{D.BASE}.toml").read_text())
    klass, rated, mass_ratio, stiff, z, heights = D.CLASSES[name]
    data = D.derive(base, klass, rated, mass_ratio, stiff, z, heights, name)
    shipped = (MASTS / f"{name}.toml").read_text()
    assert tomllib.loads(shipped) == data
    assert shipped.startswith(D.header(name)) and "ASSUMPTION" in D.header(name)
    assert tomllib.loads(D.dumps(data)) == data                             # dumps round-trips
    for b in D.SECTIONS:
        assert data["bodies"][b]["mass"] == pytest.approx(base["bodies"][b]["mass"] * mass_ratio, abs=1e-3)
        assert data["bodies"][b]["inertia_y"] == pytest.approx(base["bodies"][b]["inertia_y"] * mass_ratio * z * z,
                                                               rel=1e-3)
    assert data["bodies"]["load"].get("mass") == base["bodies"]["load"].get("mass")
    for j, joint in data["joints"].items():
        old = base["joints"][j]["location"]
        assert joint["location"][:2] == old[:2] and joint["location"][2] == pytest.approx(old[2] * z)
    for c, chain in data["chains"].items():
        old = base["chains"][c]
        assert chain["L0"] / D._length(chain["segments"]) == pytest.approx(old["L0"] / D._length(old["segments"]),
                                                                            rel=1e-6)
    assert data["parameters"]["table_6_1"]["kappa"] == pytest.approx(
        [k * stiff for k in base["parameters"]["table_6_1"]["kappa"]])
    assert data["lift"]["h_f"] == pytest.approx(base["lift"]["h_f"] * z) and data["lift"]["h_max"] == max(heights)
    assert data["mast"]["rated_load"] == rated and data["mast"]["heights"] == heights
    overlaps = LiftScheme.from_data(load_model(f"mast:{name}").data).minimum_overlaps()
    assert min(overlaps.values()) >= 491.0 - 1e-6


def test_derive_dumps_writes_every_value_type():
    from mastsway.model import derive as D

    data = {"a": True, "b": 2, "c": 'say "x" \\ y', "d": [1.5, [2, 3]], "e": {"torsion": {"ramp_deg": 1.0}},
            "f": [{"g": 1.0}, {"g": 2.0}], "with space": {"h": False}}
    assert tomllib.loads(D.dumps(data)) == data
    with pytest.raises(TypeError):
        D._value(None)


# ------------------------------------------------ LPV interpolation (B, C, D) --
def _family(heights, loads, rng):
    from mastsway.export.lpv import LinearFamily
    from mastsway.export.modal import ModalForm
    from mastsway.export.statespace import LinearModel

    n, nu, ny = 4, 2, 3

    def form():
        lam = np.array([-0.1 + 3j, -0.2 + 20j])
        return ModalForm(np.eye(n), rng.normal(size=(n, n)), rng.normal(size=(n, nu)), rng.normal(size=(ny, n)),
                         rng.normal(size=(ny, nu)), ["oscillating"] * 2, lam, np.eye(n, 2, dtype=complex), [0, 1])

    modal = [[form() for _ in loads] for _ in heights]
    base = LinearModel(np.eye(n), np.zeros((n, nu)), np.zeros((ny, n)), np.zeros((ny, nu)), [f"x{i}" for i in range(n)],
                       ["-"] * n, ["pull", "base_x"], ["N", "mm/s^2"], ["a", "b", "c"], ["mm"] * 3, 0.0, 0.0, {}, {})
    models = [[base for _ in loads] for _ in heights]
    outside = [[None for _ in loads] for _ in heights]
    return LinearFamily(np.array(heights), np.array(loads), models, modal, outside)


def test_lpv_interpolation_blends_every_matrix_bilinearly():
    """A, B, C and D of an interpolated model: the grid's modal matrices at a grid point, their
    bilinear blend between (weights by hand); names and units from the family."""
    rng = np.random.default_rng(3)
    fam = _family([1000.0, 2000.0], [10.0, 20.0, 40.0], rng)
    at = fam.interpolate(2000.0, 20.0)
    for name in ("A", "B", "C", "D"):
        assert np.array_equal(getattr(at, name), getattr(fam.modal[1][1], name)), name
    h, m = 1250.0, 30.0                                   # 1/4 of the way in h, 1/2 between 20 and 40 kg
    wh, wm = 0.25, 0.5
    got = fam.interpolate(h, m)
    for name in ("A", "B", "C", "D"):
        g = [[getattr(fam.modal[i][k], name) for k in range(3)] for i in range(2)]
        want = ((1 - wh) * ((1 - wm) * g[0][1] + wm * g[0][2]) + wh * ((1 - wm) * g[1][1] + wm * g[1][2]))
        assert getattr(got, name) == pytest.approx(want, rel=1e-12, abs=1e-12), name
    assert got.inputs == ["pull", "base_x"] and got.outputs == ["a", "b", "c"] and got.height == h
    assert got.damped_frequencies == pytest.approx(got.frequencies * np.sqrt(1 - got.damping_ratios ** 2))
    # one load only: interpolated along the heights alone
    line = _family([1000.0, 3000.0], [500.0], rng)
    mid = line.interpolate(1500.0, 500.0)
    for name in ("B", "C", "D"):
        want = 0.75 * getattr(line.modal[0][0], name) + 0.25 * getattr(line.modal[1][0], name)
        assert getattr(mid, name) == pytest.approx(want, rel=1e-12, abs=1e-12), name
    with pytest.raises(MastswayInputError, match="height 3500 is outside"):
        line.interpolate(3500.0, 500.0)
