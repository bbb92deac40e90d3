"""Campaign files and parameter maps on synthetic tables (no simulation)."""
import itertools

import numpy as np
import pytest

from mastsway.campaign.maps import (FittedPoint, build_map, fit_joint, fixed_values, leave_one_out, load_map,
                                    polynomial_terms)
from mastsway.campaign.spec import load_campaign
from mastsway.errors import MastswayInputError

NAMES = ("kappa1", "kappa3", "c3")


def truth(h: float, m: float) -> dict[str, float]:
    """A known log-linear law (log10 p linear in h and m) plus unmapped parameters."""
    u, v = (h - 7000.0) / 4000.0, m / 1000.0
    return {"kappa1": 10 ** (9.6 + 0.1 * u - 0.05 * v), "kappa3": 10 ** (9.9 - 0.8 * u + 0.2 * v),
            "c3": 10 ** (11.0 - 2.0 * u - 0.5 * v), "c1": 1.0, "c2": 1.0, "kappa2": 2e9, "kappa4": 5e8, "c4": 1.0}


def grid(heights=(7000.0, 9500.0, 11000.0), loads=(0.0, 500.0, 1000.0)) -> list[FittedPoint]:
    return [FittedPoint(h, m, truth(h, m)) for h, m in itertools.product(heights, loads)]


@pytest.mark.parametrize("form", ["interpolation", "polynomial"])
def test_map_reproduces_a_log_linear_law_and_its_loo(form):
    pts = grid()
    mapped = build_map(pts, form, NAMES, 1, fixed_values(pts, NAMES))
    for h, m in [(8000.0, 250.0), (10500.0, 800.0)]:
        got, want = mapped.predict(h, m), truth(h, m)
        assert set(got) == set(want)
        for n in want:
            assert got[n] == pytest.approx(want[n], rel=1e-6), n
    loo = leave_one_out(pts, lambda rest: build_map(rest, form, NAMES, 1), form)
    assert len(loo.predictions) == len(pts) and not loo.skipped
    assert max(loo.rms_log_error().values()) < 1e-6


def test_loo_errors_show_which_map_to_trust():
    """Quadratic truth in h: the degree-2 polynomial has (near) zero LOO error, degree 1 does not."""
    pts = [FittedPoint(h, m, {"kappa3": 10 ** (9.0 + 0.5 * ((h - 9000) / 2000) ** 2 + 0.1 * m / 1000)})
           for h, m in itertools.product((7000.0, 8000.0, 9500.0, 11000.0), (0.0, 500.0, 1000.0))]
    errs = {d: leave_one_out(pts, lambda r, d=d: build_map(r, "polynomial", ["kappa3"], d)).rms_log_error()["kappa3"]
            for d in (1, 2)}
    assert errs[2] < 1e-9 < 0.05 < errs[1]


def test_map_file_round_trip(tmp_path):
    pts = grid(loads=(500.0, 1000.0))
    for form in ("interpolation", "polynomial"):
        mapped = build_map(pts, form, NAMES, 1, fixed_values(pts, NAMES))
        mapped.save(tmp_path / f"{form}.json")
        again = load_map(tmp_path / f"{form}.json")
        assert again.predict(9000.0, 700.0) == mapped.predict(9000.0, 700.0)
    assert len(polynomial_terms(2)) == 6


def test_outside_the_measured_range():
    mapped = build_map(grid(loads=(500.0, 1000.0)), "polynomial", NAMES)
    assert mapped.outside(9000.0, 700.0) is None
    assert "height 12000 mm is outside the measured 7000-11000 mm" in mapped.outside(12000.0, 700.0)
    assert "load 0 kg" in mapped.outside(9000.0, 0.0)
    tri = build_map([FittedPoint(7000, 0, truth(7000, 0)), FittedPoint(11000, 0, truth(11000, 0)),
                     FittedPoint(7000, 1000, truth(7000, 1000))], "interpolation", NAMES)
    assert "hull" in tri.outside(10500.0, 900.0)


def test_points_that_do_not_span_a_surface():
    one_load = grid(loads=(1000.0,))
    with pytest.raises(MastswayInputError, match=r"needs configurations at >= 2 loads; have 1000 kg"):
        build_map(one_load, "interpolation", NAMES)
    with pytest.raises(MastswayInputError, match=r"degree 2 needs configurations at >= 3 loads; have 500, 1000 kg"):
        build_map(grid(loads=(500.0, 1000.0)), "polynomial", NAMES, 2)
    diagonal = [FittedPoint(h, m, truth(h, m)) for h, m in [(7000, 0), (9000, 500), (11000, 1000)]]
    with pytest.raises(MastswayInputError, match="lie on one line"):
        build_map(diagonal, "polynomial", NAMES)
    with pytest.raises(MastswayInputError, match="kappa1 = 0.0 at h = 7000 mm"):
        build_map([FittedPoint(7000, 0, {**truth(7000, 0), "kappa1": 0.0})] + grid()[1:], "polynomial", NAMES)
    loo = leave_one_out(grid(heights=(7000.0, 11000.0), loads=(0.0, 1000.0)),
                        lambda r: build_map(r, "polynomial", NAMES, 1))
    assert len(loo.predictions) == 4   # 3 corners of a rectangle still span a plane


def test_joint_fit_recovers_coefficients_from_residuals():
    """Residuals of a toy 'sway' depending nonlinearly on log10 parameters, with their Jacobian;
    the joint fit finds the law from a start 30 % off, J falls to zero and is reported per point."""
    pts = grid(loads=(500.0, 1000.0))
    t = np.linspace(0.0, 3.0, 50)

    def sway(values: dict) -> tuple[np.ndarray, np.ndarray]:
        x = np.array([np.log10(values[n]) - 9.5 for n in NAMES])
        cols = [np.sin((k + 1) * t) * (1.0 + 0.2 * x[k]) for k in range(len(NAMES))]
        y = sum(c * x[k] for k, c in enumerate(cols))
        return y, np.column_stack([np.sin((k + 1) * t) * (1.0 + 0.4 * x[k]) for k in range(len(NAMES))])

    calls = []

    def evaluate(batch, jacobian):
        calls.append(len(batch))
        out = []
        for p, values in batch:
            y, jac = sway(values)
            out.append((y - sway(truth(p.height, p.load))[0], jac))
        return out

    perturbed = [FittedPoint(p.height, p.load, {n: v * 1.3 for n, v in p.values.items()}) for p in pts]
    start = build_map(perturbed, "polynomial", NAMES, 1, fixed_values(pts, NAMES))
    joint = fit_joint(start, evaluate)
    assert joint.map.source == "joint" and set(calls) == {len(pts)}
    assert joint.start_criterion > 1.0 and joint.criterion < 1e-12
    assert len(joint.per_configuration) == len(pts) and sum(joint.per_configuration) == pytest.approx(joint.criterion)
    for n in NAMES:
        assert joint.map.predict(10000.0, 700.0)[n] == pytest.approx(truth(10000.0, 700.0)[n], rel=1e-5)
    assert type(joint).from_json(joint.as_json()) == joint


def test_joint_fit_rejects_steps_into_failing_simulations():
    """A configuration whose 'simulation' fails beyond a limit: the fit stays where all succeed."""
    pts = grid(loads=(500.0, 1000.0))

    def evaluate(batch, jacobian):
        out = []
        for p, values in batch:
            x = np.log10(values["kappa1"]) - np.log10(truth(p.height, p.load)["kappa1"])
            out.append(None if x < -0.01 else (np.array([x + 0.02]), np.array([[1.0, 0.0, 0.0]])))
        return out

    start = build_map(pts, "polynomial", NAMES, 1, fixed_values(pts, NAMES))
    joint = fit_joint(start, evaluate)
    assert joint.criterion < joint.start_criterion
    for p in pts:   # the optimum (x = -0.02) lies in the failing region: it stops at its edge
        x = np.log10(joint.map.predict(p.height, p.load)["kappa1"] / p.values["kappa1"])
        assert -0.0101 <= x < 0.0


CAMPAIGN = """
[campaign]
name = "t"
[fit]
method = "grid"
window = 4.0
[maps]
parameters = ["kappa1", "c3"]
{configs}
"""


def _campaign(tmp_path, configs: str, files=("a.tsv", "b.tsv")):
    for f in files:
        (tmp_path / f).write_text("x")
    path = tmp_path / "c.toml"
    path.write_text(CAMPAIGN.format(configs=configs))
    return path


def test_campaign_file_is_read(tmp_path):
    c = load_campaign(_campaign(tmp_path, """
[[configuration]]
height = 7000
load = 0
measurement = "a.tsv"
markers = { mast_frame = "MF" }
[[configuration]]
height = 11000.0
load = 1000.0
measurement = "b.tsv"
"""))
    assert [cf.key for cf in c.configurations] == ["h7000_m0", "h11000_m1000"]
    assert c.configurations[0].measurement == (tmp_path / "a.tsv").resolve()
    assert c.configurations[0].markers == {"mast_frame": "MF"}
    assert (c.fit.method, c.fit.window, c.maps.parameters) == ("grid", 4.0, ("kappa1", "c3"))


@pytest.mark.parametrize("configs, message", [
    ('[[configuration]]\nheight = 7000\nload = 0\nmeasurement = "missing.tsv"',
     r"configuration\[0\].measurement = 'missing.tsv': file .* does not exist"),
    ('[[configuration]]\nheight = 7000\nload = 0\nmeasurement = "a.tsv"\n'
     '[[configuration]]\nheight = 7000.0\nload = 0\nmeasurement = "b.tsv"',
     r"configuration\[1\]: height = 7000 mm, load = 0 kg duplicates configuration\[0\]"),
    ('[[configuration]]\nheight = 7000\nload = -5\nmeasurement = "a.tsv"', r"load = -5: must be >= 0"),
    ('[[configuration]]\nheight = 7000\nload = 0\nmeasurement = "a.tsv"\nmarkers = { top = "x" }',
     "unknown model marker 'top'"),
    ("", r"no \[\[configuration\]\] entries"),
])
def test_bad_campaign_files(tmp_path, configs, message):
    with pytest.raises(MastswayInputError, match=message) as err:
        load_campaign(_campaign(tmp_path, configs))
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("value, message", [
    ("-1.0", r"c\.toml: fit\.screen = -1\.0: must be >= 0"),
    ("nan", r"c\.toml: fit\.screen = nan: must be a number"),
    ('"1 s"', r"c\.toml: fit\.screen = '1 s': must be a number"),
])
def test_bad_screening_window_is_one_line_naming_file_and_field(tmp_path, value, message):
    path = _campaign(tmp_path, '[[configuration]]\nheight = 7000\nload = 0\nmeasurement = "a.tsv"')
    path.write_text(path.read_text().replace("window = 4.0", f"window = 4.0\nscreen = {value}"))
    with pytest.raises(MastswayInputError, match=message) as err:
        load_campaign(path)
    assert "\n" not in str(err.value)
