"""The joint map fitted to simulated recordings: it recovers a known law over (height, load)."""
import dataclasses

import numpy as np
import pytest

from mastsway.campaign.joint import JointMember, joint_fit_task, member_residuals
from mastsway.campaign.maps import FittedPoint, build_map, fixed_values
from mastsway.identification.batch import SimConfig, calibrated, evaluate_one
from mastsway.identification.criterion import Criterion

SETS = ("solver.rtol=1e-4",)
CONFIGS = [(9500.0, 500.0), (9500.0, 1000.0), (11000.0, 500.0), (11000.0, 1000.0)]
NAMES = ("kappa2", "kappa3")
WINDOW = 3.0
NOISE = 0.1     # mm


def law(h: float, m: float) -> dict[str, float]:
    """The generating parameters: log10 kappa2, kappa3 linear in (h, m); the rest fixed."""
    u, v = (h - 9500.0) / 1500.0, (m - 500.0) / 500.0
    return {"kappa1": 4.5e9, "kappa2": 10 ** (9.35 - 0.15 * u + 0.12 * v), "kappa3": 10 ** (9.5 - 0.5 * u + 0.1 * v),
            "kappa4": 5e8, "c1": 1.0, "c2": 1.0, "c3": 1.5e10, "c4": 1.0}


@pytest.fixture(scope="module")
def members():
    """Recordings simulated at the law (tight tolerance) + 0.1 mm noise + a reference offset."""
    criterion = Criterion.from_options("mast_frame", WINDOW, fit_offset=True)
    rng = np.random.default_rng(7)
    out = []
    for h, m in CONFIGS:
        truth = evaluate_one(SimConfig(h, m, criterion.sim_duration, None, (*SETS, "solver.fit_rtol=1e-7")),
                             law(h, m)).trace
        truth.deflection = {k: y + NOISE * rng.standard_normal(len(y)) + 0.05 for k, y in truth.deflection.items()}
        config = calibrated(SimConfig(h, m, criterion.sim_duration, None, SETS), law(h, m))
        out.append(JointMember(f"h{h:g}_m{m:g}", config, criterion.bind(truth)))
    return out


def test_joint_fit_recovers_the_law_from_the_recordings(members):
    start_points = [FittedPoint(h, m, {**law(h, m), "kappa2": law(h, m)["kappa2"] * f2,
                                       "kappa3": law(h, m)["kappa3"] * f3})
                    for (h, m), f2, f3 in zip(CONFIGS, (1.15, 0.9, 1.1, 0.85), (0.8, 1.2, 1.25, 0.9))]
    start = build_map(start_points, "polynomial", NAMES, 1, fixed_values(start_points, NAMES))
    fit = joint_fit_task(start, tuple(members))
    n = sum(mem.objective.n_residuals for mem in members)
    assert fit.criterion < fit.start_criterion / 20
    assert np.sqrt(fit.criterion / n) == pytest.approx(NOISE, rel=0.15)    # down to the noise
    for h, m in [*CONFIGS, (10200.0, 750.0)]:
        got = fit.map.predict(h, m)
        for name in NAMES:
            assert got[name] == pytest.approx(law(h, m)[name], rel=0.01), (h, m, name)
    # at least as good as the law itself, and the per-configuration J are what they claim
    at_law = [member_residuals(mem, law(h, m), NAMES)[0] for mem, (h, m) in zip(members, CONFIGS)]
    assert fit.criterion <= sum(float(r @ r) for r in at_law) * (1 + 1e-3)
    k = 2
    trace = evaluate_one(members[k].config, fit.map.predict(*CONFIGS[k])).trace
    e = np.interp(members[k].objective.time, trace.time, trace.deflection["mast_frame"]) \
        - members[k].objective.targets["mast_frame"]
    assert fit.per_configuration[k] == pytest.approx(float(np.sum((e - e.mean()) ** 2)), rel=1e-6)


def test_member_jacobian_matches_central_differences(members):
    """The forward-difference Jacobian the joint fit steers by, at the member's calibrated
    tolerance, against central differences of a 1000x tighter integration."""
    values = law(*CONFIGS[0])
    r, forward = member_residuals(members[0], values, NAMES)
    tight = dataclasses.replace(members[0], config=dataclasses.replace(
        members[0].config, sets=(*members[0].config.sets, "solver.fit_rtol=1e-7")))
    r_tight, central = member_residuals(tight, values, NAMES, central=True)
    assert np.abs(r - r_tight).max() < 0.03              # the calibrated accuracy (0.02 mm) holds
    for j in range(len(NAMES)):
        assert np.abs(central[:, j]).max() > 1.0         # mm per decade: the sway depends on it
        assert np.linalg.norm(forward[:, j] - central[:, j]) < 0.1 * np.linalg.norm(central[:, j])
