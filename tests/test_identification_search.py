"""Grid search, least-squares refinement and identifiability (thesis chapter 7)."""
import numpy as np
import pytest

from mastsway.identification.batch import BatchEvaluator, SimConfig, evaluate_one
from mastsway.identification.store import stored_form
from mastsway.identification.criterion import Criterion
from mastsway.identification.measurement import load_measurement
from mastsway.identification.search import fit, grid_search
from mastsway.identification.spaces import parse_space
from mastsway.identification.synthetic import synthesize_recording
from mastsway.model.parameters import Parameters, resolve_parameters
from mastsway.model.system import build_system
from mastsway.simulation.checkpoint import SwayCheckpoint
from mastsway.trace import SwayTrace

SETS = ("solver.rtol=1e-4",)
#: recovery tests: recordings from the whole script integrated tightly, fits at a
#: tolerance whose error (< 0.003 mm) is far below the 0.1 mm noise (the model's
#: fit_rtol = 1e-2 errs by up to 0.3 mm, which would bias every fit)
SYNTH_SETS = ("solver.rtol=1e-8",)
FIT_SETS = ("solver.rtol=1e-4", "solver.fit_rtol=1e-5")
H, M = 11000.0, 1000.0
ALL_MARKERS = "mast_frame,middle_guide,inner_guide"


def _base():
    model = SimConfig(H, M, 1.0, None, SETS).model()
    return resolve_parameters(model, None, H, M)


def measure(rec):
    """The measured trace of a synthetic recording, through the QTM reader and the
    whole measurement pipeline, the release detected (on the true sample)."""
    meas = load_measurement(rec.path)
    assert meas.meta["release_time"] == pytest.approx(rec.release_time, abs=0.5 / rec.rate)
    return meas


def test_the_exhaustive_grid_returns_the_lowest_J_of_all_candidates_by_brute_force():
    criterion = Criterion.from_options("mast_frame,inner_guide=0.3", 3.0)
    config = SimConfig(H, M, criterion.sim_duration, None, SETS)
    base = _base()
    truth = {**base.as_dict(), "c1": 1.0, "c2": 1.0, "kappa1": 4.1e9, "kappa2": 1.75e9,
             "kappa3": 2.2e9, "c3": 1e9}
    sim = evaluate_one(config, truth).trace
    rng = np.random.default_rng(5)
    meas = SwayTrace(sim.time, {m: v + rng.normal(0, 0.3, v.size) for m, v in sim.deflection.items()},
                     "synthetic")
    space = parse_space({"fixed": {"c1": 1.0, "c2": 1.0},
                         "theta1": {"kappa1": [3.8e9, 4.4e9], "kappa2": [1.6e9, 1.9e9],
                                    "kappa3": [1.8e9, 2.4e9], "c3": [5e8, 2e9]},
                         "theta2": {"kappa1": [4.4e9, 5e9], "kappa2": [1.9e9], "kappa3": [2.4e9],
                                    "c3": [2e9]}}, "small").resolve(base)
    with BatchEvaluator(config, None, workers=2) as ev:
        grid = grid_search(ev, space, criterion.bind(meas), screen=0.0)   # exhaustive
    direct = SwayCheckpoint(build_system(config.model(), H, M))
    brute = []
    for cand in space.candidates():
        # at the store's resolution, as every evaluation is (store.stored_form)
        tr = stored_form(direct.run(Parameters.from_dict(cand, base), duration=config.duration))
        n = int(np.sum(meas.time <= 3.0 + 1e-9))
        brute.append(sum(w * np.sum((tr.deflection[m][:n] - meas.deflection[m][:n]) ** 2)
                         for m, w in (("mast_frame", 1.0), ("inner_guide", 0.3))))
    assert grid.n == len(brute) == 17
    assert np.allclose(grid.J, brute, rtol=1e-10)
    k = int(np.argmin(brute))
    assert grid.best_index == k
    assert grid.best == list(space.candidates())[k]
    assert grid.best_value.J == pytest.approx(min(brute), rel=1e-10)


def _recover(tmp_path, truth_free, c3_values, seed):
    """Synthesise a QTM recording at ``truth_free`` (+ c1 = c2 = 1), fit
    kappa1..3 and c3 by grid+refine on a 16-candidate space around it, the
    reference offset of each marker profiled out of J."""
    base = _base()
    truth = {**base.as_dict(), "c1": 1.0, "c2": 1.0, **truth_free}
    rec = synthesize_recording(tmp_path / "synth.tsv", H, M, truth, SYNTH_SETS, noise=0.1, seed=seed)
    criterion = Criterion.from_options(ALL_MARKERS, 6.0, fit_offset=True)
    objective = criterion.bind(measure(rec))
    space = parse_space({"fixed": {"c1": 1.0, "c2": 1.0},
                         "theta1": {"kappa1": [3.5e9, 5e9], "kappa2": [1.5e9, 2e9],
                                    "kappa3": [1.5e9, 2.5e9], "c3": c3_values}}, "t").resolve(base)
    for name, value in truth_free.items():   # inside the space, off its grid
        lo, hi = space.bounds()[name]
        assert lo < value < hi and value not in space.subspaces[0].values[name].values
    config = SimConfig(H, M, criterion.sim_duration, None, FIT_SETS)
    with BatchEvaluator(config, None, workers=2) as ev:
        result = fit(ev, objective, space, "grid+refine", confidence=0.95)
    assert set(result.offsets) == set(ALL_MARKERS.split(","))
    assert all(abs(b) < 0.1 for b in result.offsets.values())   # mm: 1 s of 0.1 mm noise
    return truth, result


def _check_recovery(truth, result, undetermined):
    assert sorted(result.undetermined) == sorted(undetermined)
    for name in result.free:
        lo, hi = result.identifiability.intervals[name]
        assert lo <= truth[name] <= hi, (name, truth[name], lo, hi)
        if name not in result.undetermined:
            assert result.parameters[name] == pytest.approx(truth[name], rel=0.02), name
            assert hi / lo < 1.1, name
        else:
            assert hi / lo > 4.0, name
    assert result.rms == pytest.approx(0.1, rel=0.15)     # the noise level: nothing left to fit
    assert result.evaluations == result.computed > result.grid.n


@pytest.mark.slow
def test_grid_refine_recovers_stiffness_and_damping_when_c3_matters(tmp_path):
    truth, result = _recover(tmp_path, {"kappa1": 4.3e9, "kappa2": 1.7e9, "kappa3": 2.1e9,
                                        "c3": 9e8}, [3e8, 3e9], seed=3)
    _check_recovery(truth, result, undetermined=[])
    corr = result.identifiability.correlation
    assert corr.shape == (4, 4) and np.allclose(corr, corr.T) and np.allclose(np.diag(corr), 1)


@pytest.mark.slow
def test_grid_refine_flags_c3_undetermined_where_it_has_no_effect(tmp_path):
    truth, result = _recover(tmp_path, {"kappa1": 4.3e9, "kappa2": 1.7e9, "kappa3": 2.1e9,
                                        "c3": 2e5}, [1e4, 1e6], seed=4)
    _check_recovery(truth, result, undetermined=["c3"])
