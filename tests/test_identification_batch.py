"""Batch evaluation and the crash-safe store."""
import dataclasses
import json
import os

import numpy as np
import pytest

from mastsway.identification import batch
from mastsway.identification.batch import (BatchEvaluator, SimConfig, candidate_key,
                                           evaluate_batch)
from mastsway.identification import store as store_module
from mastsway.identification.store import EvaluationStore, stored_form
from mastsway.model.parameters import Parameters, resolve_parameters
from mastsway.model.system import build_system
from mastsway.simulation.checkpoint import SwayCheckpoint
from mastsway.trace import SwayTrace

SETS = ("solver.rtol=1e-4",)


@pytest.fixture(scope="module")
def config():
    return SimConfig(11000.0, 1000.0, 2.0, None, SETS)


@pytest.fixture(scope="module")
def base(config):
    return resolve_parameters(config.model(), "table-7.2", 11000.0, 1000.0).as_dict()


def test_batch_reports_failures_and_matches_direct_runs(config, base, tmp_path):
    cands = [{**base, "kappa3": k} for k in (1.5e9, 100.0, 2.5e9, 3e9)]
    with EvaluationStore(tmp_path / "e.sqlite") as store:
        evs = evaluate_batch(config, cands, store, workers=2)
        assert [e.ok for e in evs] == [True, False, True, True]
        assert "tips over" in evs[1].message and evs[1].trace is None
        assert store.count() == 4            # the failure is stored with its reason
    direct = SwayCheckpoint(build_system(config.model(), 11000.0, 1000.0))
    for cand, ev in zip(cands, evs):
        if ev.ok:
            tr = direct.run(Parameters.from_dict(cand, Parameters((1,) * 4, (1,) * 4)), duration=2.0)
            # the evaluation is the direct run at the store's resolution
            assert np.max(np.abs(tr.deflection["inner_guide"] - ev.trace.deflection["inner_guide"])) \
                <= store_module.QUANTUM / 2
            assert np.array_equal(stored_form(tr).deflection["inner_guide"],
                                  ev.trace.deflection["inner_guide"])


def test_store_resumes_without_recomputing(config, base, tmp_path):
    path = tmp_path / "e.sqlite"
    first = [{**base, "kappa2": k} for k in (1.6e9, 1.8e9)]
    with EvaluationStore(path) as store, BatchEvaluator(config, store, workers=1) as ev:
        a = ev.evaluate(first)
        assert ev.computed == 2
    with EvaluationStore(path) as store, BatchEvaluator(config, store, workers=1) as ev:
        b = ev.evaluate(first + [{**base, "kappa2": 2.0e9}] + first)
        assert (ev.computed, ev.cached, ev.evaluations) == (1, 2, 3)
        assert [e.cached for e in b] == [True, True, False, True, True]
        assert np.array_equal(a[0].trace.deflection["mast_frame"], b[0].trace.deflection["mast_frame"])
        assert np.array_equal(a[1].trace.time, b[1].trace.time)
        assert store.count() == 3


def test_keys_depend_on_configuration_and_exact_values(config, base):
    other = SimConfig(11000.0, 1000.0, 3.0, None, SETS)
    assert config.fingerprint != other.fingerprint
    assert config.fingerprint == SimConfig(11000.0, 1000.0, 2.0, None, SETS).fingerprint
    k = candidate_key(config.fingerprint, base)
    assert k != candidate_key(other.fingerprint, base)
    assert k != candidate_key(config.fingerprint, {**base, "c3": base["c3"] * (1 + 1e-15)})


class _DyingTest:
    """Stands in for a SwayCheckpoint: kills its process for kappa3 == 123."""

    def run(self, parameters, duration):
        if parameters.kappa[2] == 123.0:
            os._exit(3)
        t = np.arange(5) / 60.0
        return SwayTrace(t, {"mast_frame": np.full(5, parameters.kappa[0])})


def test_a_dying_worker_fails_only_its_candidate_and_is_retried_later(config, base, tmp_path,
                                                                      monkeypatch):
    monkeypatch.setattr(batch, "checkpoint_for", lambda cfg: _DyingTest())
    cands = [{**base, "kappa1": float(i + 1), "kappa3": 123.0 if i == 3 else 1.0} for i in range(8)]
    with EvaluationStore(tmp_path / "e.sqlite") as store:
        evs = evaluate_batch(config, cands, store, workers=2)
        assert [e.ok for e in evs] == [i != 3 for i in range(8)]
        assert "worker process died" in evs[3].message
        assert [e.trace.deflection["mast_frame"][0] for e in evs if e.ok] == [1, 2, 3, 5, 6, 7, 8]
        assert store.count() == 7            # the crash is not stored: a rerun tries again
        with BatchEvaluator(config, store, workers=1) as ev:
            monkeypatch.setattr(batch, "checkpoint_for", lambda cfg: _SafeTest())
            again = ev.evaluate(cands)
            assert ev.computed == 1 and again[3].ok


class _SafeTest(_DyingTest):
    def run(self, parameters, duration):
        t = np.arange(5) / 60.0
        return SwayTrace(t, {"mast_frame": np.full(5, parameters.kappa[0])})


def test_calibrated_config_tightens_for_a_light_mast_and_still_loads():
    """The light 11 m mast needs a tighter fit tolerance than the model's fit_rtol: the
    calibrated configuration carries it as a --set string the model file accepts."""
    light = SimConfig(11000.0, 0.0, 2.0, None, SETS)
    values = {**resolve_parameters(light.model(), "table-6.1", 11000.0, 0.0).as_dict(),
              "kappa1": 6.2e9, "kappa2": 1.6e9, "kappa3": 6.4e8, "c3": 1.8e10}
    tight = batch.calibrated(light, values)
    rtol = tight.model().data["solver"]["fit_rtol"]
    assert type(rtol) is float and rtol < light.model().data["solver"]["fit_rtol"]
    assert batch.evaluate_one(tight, values).ok


def _trace(n=362, scale=80.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 60.0
    return SwayTrace(t, {m: scale * np.exp(-0.1 * t) * np.cos(3 * t + rng.uniform(0, 6))
                         + rng.normal(0, 1e-3, n) for m in ("mast_frame", "middle_guide", "inner_guide")})


def test_stored_form_is_a_fixed_point_of_the_store_encoding():
    """Format 2 round trip: what comes back is exactly the stored form, which is within
    half a quantum of the simulation; it stays put when stored again."""
    raw = _trace()
    kept = stored_form(raw)
    back = store_module.decode_trace(kept.markers, len(kept.time), store_module.encode_trace(kept))
    assert np.array_equal(back.time, kept.time) and np.max(np.abs(back.time - raw.time)) < 1e-12
    for m in raw.markers:
        assert np.array_equal(back.deflection[m], kept.deflection[m])
        assert 0 < np.max(np.abs(kept.deflection[m] - raw.deflection[m])) <= store_module.QUANTUM / 2
        assert np.array_equal(stored_form(back).deflection[m], back.deflection[m])
    # a diverging trace (beyond the fixed-point range) and uneven times are kept as float64
    wild = SwayTrace(raw.time ** 1.5, {"mast_frame": raw.deflection["mast_frame"] * 1e9})
    back = store_module.decode_trace(["mast_frame"], len(raw.time), store_module.encode_trace(wild))
    assert np.array_equal(back.time, wild.time)
    assert np.array_equal(back.deflection["mast_frame"], wild.deflection["mast_frame"])


def test_store_is_compact_and_recognises_the_first_format(tmp_path):
    """A row of a 6 s, 3-marker trace takes a fifth of its float64 size; a file written in
    the first layout (user_version 0, raw float64) is read and extended in that layout."""
    import sqlite3

    def params(i):
        return {**{f"kappa{j}": float(i + j) for j in range(1, 5)}, **{f"c{j}": 1.0 for j in range(1, 5)}}

    evs = [batch.Evaluation(batch.candidate_key("cfg", params(i)), "cfg", params(i), True, "",
                            stored_form(_trace(seed=i))) for i in range(40)]
    old_key, k1 = batch.candidate_key("cfg", params(0)), evs[1].key
    with EvaluationStore(tmp_path / "new.sqlite") as st:
        assert st.format == store_module.FORMAT
        for ev in evs:
            st.put(ev)
        blobs = [len(r[0]) for r in st.db.execute("SELECT data FROM evaluations")]
    assert np.mean(blobs) < 0.3 * 4 * 362 * 8
    old = tmp_path / "old.sqlite"
    con = sqlite3.connect(old)
    con.executescript(store_module.SCHEMA)
    tr = evs[0].trace
    con.execute("INSERT INTO evaluations VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (old_key, "cfg", json.dumps(params(0)), 1, "", 0.0, 0.0,
                 '["mast_frame", "middle_guide", "inner_guide"]',
                 len(tr.time), np.vstack([tr.time, *tr.deflection.values()]).astype("<f8").tobytes()))
    con.commit()
    con.close()
    with EvaluationStore(old) as st:
        assert st.format == store_module.FORMAT_RAW
        st.put(evs[1])
        got = st.get_many([old_key, k1])
    for key, ev in ((old_key, evs[0]), (k1, evs[1])):
        assert np.array_equal(got[key].trace.deflection["inner_guide"], ev.trace.deflection["inner_guide"])
    with sqlite3.connect(old) as con:
        assert con.execute("PRAGMA user_version").fetchone()[0] == 0
        assert len(con.execute("SELECT data FROM evaluations WHERE key=?", (k1,)).fetchone()[0]) == 4 * 362 * 8
        con.execute(f"PRAGMA user_version={store_module.FORMAT + 1}")
    with pytest.raises(batch.MastswayInputError, match="newer mastsway"):
        EvaluationStore(old)


def test_stream_hands_out_in_order_across_blocks(config, base, tmp_path):
    """The streamed grid path: results in input order across blocks, a repeat in a later
    block simulated once, stored ones read back, counters as for evaluate()."""
    values = [1.5e9, 1.6e9, 1.7e9, 1.8e9, 1.6e9, 1.9e9, 2.0e9]
    cands = [{**base, "kappa3": k} for k in values]
    with EvaluationStore(tmp_path / "e.sqlite") as store:
        with BatchEvaluator(config, store, workers=1) as ev:
            ev.evaluate(cands[:1])
        with BatchEvaluator(config, store, workers=2) as ev:
            out = list(ev.stream(iter(cands), block=2))
            assert [e.parameters["kappa3"] for e in out] == values
            assert (ev.computed, ev.cached, ev.evaluations) == (5, 1, 6)
            assert out[0].cached and np.array_equal(out[1].trace.time, out[4].trace.time)
            assert np.array_equal(out[1].trace.deflection["mast_frame"], out[4].trace.deflection["mast_frame"])
            again = ev.evaluate(cands[2:4])       # the pool outlives the stream
            assert [e.key for e in again] == [out[2].key, out[3].key] and ev.computed == 5
        assert store.count() == 6


def test_the_reference_sway_is_an_independent_tight_integration(config, base):
    """reference_sway, the integration check's yardstick, is the rtol 1e-8 Rosenbrock on the
    process's shared raise: an evaluation is as far from it as from a separately built tight
    SwayCheckpoint, and the shared SwayCheckpoint keeps its own integrator and tolerance afterwards."""
    loose = SimConfig(11000.0, 1000.0, 2.0, None, (*SETS, "solver.fit_method=rosenbrock", "solver.fit_rtol=0.1"))
    point = {**base, "kappa3": 3.5e9, "c3": 3e6}
    ev = batch.evaluate_one(loose, point)
    error = ev.trace.distance(batch.reference_sway(loose, point))
    system = build_system(loose.model(), 11000.0, 1000.0)
    tight = SwayCheckpoint(system, rtol=1e-8, method="rosenbrock").run(
        Parameters.from_dict(point, Parameters((1,) * 4, (1,) * 4)), duration=2.0)
    assert error == pytest.approx(ev.trace.distance(tight), rel=1e-6, abs=store_module.QUANTUM)
    assert error > 0.02                          # rtol 0.1 is far from the fits' 0.02 mm
    test = batch.checkpoint_for(loose)
    assert (test.method, test.rtol) == ("rosenbrock", 0.1)
    again = batch.evaluate_one(loose, point)
    assert np.array_equal(again.trace.deflection["mast_frame"], ev.trace.deflection["mast_frame"])


def test_a_sway_test_gives_the_same_numbers_whichever_run_comes_first(config, base):
    """The shared raise is integrated at the tolerance the SwayCheckpoint was built with, so a
    reference (rtol 1e-8) or a calibration run first does not change what later runs give:
    a campaign fitted on Dask workers, which meet their configurations in any order, equals
    the serial run bit for bit."""
    system = build_system(config.model(), 11000.0, 1000.0)
    params = Parameters.from_dict({**base, "c3": 3e8}, Parameters((1,) * 4, (1,) * 4))
    first, second = SwayCheckpoint(system), SwayCheckpoint(system)
    run_a, ref_a = first.run(params, 2.0), first.reference(params, 2.0)
    ref_b, run_b = second.reference(params, 2.0), second.run(params, 2.0)
    for m in run_a.deflection:
        assert np.array_equal(run_a.deflection[m], run_b.deflection[m])
        assert np.array_equal(ref_a.deflection[m], ref_b.deflection[m])
    assert run_a.distance(ref_a) > 0.0


def test_a_task_copy_of_the_configuration_carries_its_keys(config):
    """Each pool task pickles the configuration: its fingerprint and simulator key go with it,
    computed once in the evaluator, so that a worker does not load the model and hash it again
    for every task (~2.5 ms, ~0.16 ms a candidate)."""
    import pickle

    fresh = dataclasses.replace(config, duration=1.1)
    assert "simulator_key" not in fresh.__dict__
    with BatchEvaluator(fresh, None, workers=1) as ev:
        copy = pickle.loads(pickle.dumps(ev.config))
    assert copy.__dict__["simulator_key"] == fresh.simulator_key
    assert copy.__dict__["fingerprint"] == fresh.fingerprint
