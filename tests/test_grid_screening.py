"""The grid's screening: a candidate whose J over its first second exceeds the lowest J found
is not simulated further (search.evaluate_grid); the arg-min and every exact J must be the
exhaustive grid's."""
import dataclasses

import numpy as np
import pytest

from mastsway.errors import MastswayInputError
from mastsway.identification.batch import BatchEvaluator, SimConfig, evaluate_one
from mastsway.identification.criterion import Criterion
from mastsway.identification.search import grid_search, screen_duration
from mastsway.identification.spaces import parse_space
from mastsway.model.parameters import resolve_parameters
from mastsway.trace import SwayTrace

H, M = 11000.0, 1000.0
SETS = ("solver.fit_method=rosenbrock", "solver.fit_rtol=0.0316")
#: a coarse grid, as Table 7.1's: most candidates are far from the measured sway
FREE = {"kappa1": [3e9, 4.1e9, 6e9], "kappa2": [1e9, 1.75e9, 2.5e9],
        "kappa3": [1e9, 2.1e9, 4e9], "c3": [1e8, 1e9, 1e10]}


def _problem(rng, fit_offset=True, max_shift=0.0, window=6.0):
    criterion = Criterion.from_options("mast_frame,inner_guide=0.5", window, max_shift, fit_offset)
    config = SimConfig(H, M, criterion.sim_duration, None, SETS)
    base = resolve_parameters(config.model(), None, H, M)
    truth = {**base.as_dict(), "c1": 1.0, "c2": 1.0, "kappa1": 4.05e9, "kappa2": 1.72e9,
             "kappa3": 2.15e9, "c3": 1.1e9}           # off the grid
    sim = evaluate_one(config, truth).trace
    meas = SwayTrace(sim.time, {m: v + 0.3 + rng.normal(0, 0.1, v.size) for m, v in sim.deflection.items()})
    space = parse_space({"fixed": {"c1": 1.0, "c2": 1.0}, "theta": FREE}, "t").resolve(base)
    return config, criterion.bind(meas), space


def _grids(config, objective, space, workers=2):
    with BatchEvaluator(config, None, workers=workers) as ev:
        return grid_search(ev, space, objective), grid_search(ev, space, objective, screen=0.0)


def test_a_screened_grid_finds_the_exhaustive_grids_best_and_bounds_every_other_J(rng):
    config, objective, space = _problem(rng)
    screened, every = _grids(config, objective, space)
    assert screened.n == every.n == 81 and every.screened is None and screened.screen == 1.0
    stopped = screened.screened
    assert 81 // 3 <= stopped.sum() < 81                # it stopped many (38), not every one
    assert screened.best_index == every.best_index and screened.best == every.best
    assert screened.best_value.J == every.best_value.J and screened.best_value.offsets == every.best_value.offsets
    assert np.array_equal(screened.J[~stopped], every.J[~stopped])          # exact where simulated in full
    assert np.all(screened.J[stopped] <= every.J[stopped])                  # a bound where stopped ...
    assert np.all(screened.J[stopped] > every.best_value.J)                 # ... above the best
    assert screened.screening["computed"] == 81 and screened.simulated == 81 - stopped.sum()
    # the stored bound is the criterion's lower bound of that candidate over the screening window
    short = dataclasses.replace(config, duration=screen_duration(screened.screen))
    cands = list(space.candidates())
    for i in np.flatnonzero(stopped)[[0, -1]]:
        bound = objective.lower_bound(evaluate_one(short, cands[i]).trace, screened.screen)
        assert screened.J[i] == pytest.approx(bound, rel=1e-12) and bound < every.J[i]
        assert screened.values[i].tolist() == [cands[i][k] for k in screened.names]


def test_the_screening_sway_is_the_full_sways_first_samples_bit_for_bit():
    for load, method in ((1000.0, "rosenbrock"), (0.0, "bdf"), (1000.0, "rodas")):
        config = SimConfig(H, load, 6.0 + 1 / 60, None, (f"solver.fit_method={method}", "solver.fit_rtol=1e-3"))
        p = resolve_parameters(config.model(), "table-7.2", H, max(load, 500.0)).as_dict()
        full = evaluate_one(config, p).trace
        short = evaluate_one(dataclasses.replace(config, duration=screen_duration(1.0)), p).trace
        assert short.time[-1] >= 1.1 - 1e-9
        for m, x in full.deflection.items():
            assert np.array_equal(short.deflection[m][:61], x[:61]), (method, m)   # 0..1 s


@pytest.mark.parametrize("fit_offset", [False, True])
def test_the_lower_bound_never_exceeds_J_and_grows_to_it(rng, fit_offset):
    t = np.arange(0, 6.0 + 1e-9, 1 / 60)
    sim = SwayTrace(t, {"mast_frame": 10 * np.exp(-0.3 * t) * np.cos(3 * t)})
    objective = Criterion.from_options("mast_frame", 6.0, fit_offset=fit_offset).bind(
        SwayTrace(t, {"mast_frame": 10.5 * np.exp(-0.32 * t) * np.cos(3.02 * t) + 0.2
                      + rng.normal(0, 0.1, t.size)}))
    J = objective.value(sim).J
    bounds = [objective.lower_bound(sim, u) for u in (0.25, 0.5, 1.0, 2.0, 4.0, 5.9)]
    assert all(0 < b <= J for b in bounds) and bounds == sorted(bounds)
    assert objective.lower_bound(sim, 6.0) == pytest.approx(J, rel=1e-12)


def test_a_criterion_with_a_time_shift_is_not_screened(rng):
    """J at a shift found by a local search is no minimum a bound could bound."""
    config, objective, space = _problem(rng, max_shift=0.02, window=2.0)
    assert not objective.screens
    with BatchEvaluator(config, None, workers=2) as ev:
        grid = grid_search(ev, space, objective)
    assert grid.screen == 0.0 and grid.screened is None and grid.simulated == grid.n


@pytest.mark.slow
def test_the_screened_grid_does_not_depend_on_the_workers(rng):
    config, objective, space = _problem(rng, fit_offset=False)
    with BatchEvaluator(config, None, workers=1) as ev:
        serial = grid_search(ev, space, objective)
    with BatchEvaluator(config, None, workers=2) as ev:
        parallel = grid_search(ev, space, objective)
    assert np.array_equal(serial.J, parallel.J) and np.array_equal(serial.screened, parallel.screened)
    assert serial.best == parallel.best


@pytest.mark.parametrize("screen", [1.0, 0.0])
def test_a_grid_whose_every_candidate_fails_says_so_in_one_error(rng, screen):
    config, objective, space = _problem(rng)
    soft = parse_space({"fixed": {"c1": 1.0, "c2": 1.0},
                        "theta": {"kappa1": [1e3, 2e3], "kappa2": [1e3], "kappa3": [1e3], "c3": [1e9]}},
                       "soft").resolve(resolve_parameters(config.model(), None, H, M))
    with BatchEvaluator(config, None, workers=1) as ev, \
            pytest.raises(MastswayInputError, match="soft: every one of the 2 candidates failed"):
        grid_search(ev, soft, objective, screen=screen)
