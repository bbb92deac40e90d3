"""Release detection on simulated recordings (issue: one sample, never a traceback).

Every configuration of thesis table 5.1 (7000, 9500, 11000 mm x 0, 500, 1000 kg),
simulated with the table 7.2 parameters (table 6.1 with stiffer torsion for 0 kg,
which table 7.2 does not cover) and the softer table 6.1 set, written as a QTM
recording with noise, read back and extracted: the detected release must be
within one sample of the truth.  ``MASTSWAY_RELEASE_SEEDS=n`` sweeps n seeds
and both noise levels (slow); the default run takes one of each per configuration.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

import mastsway.simulation as simulation
from mastsway.errors import MastswayInputError
from mastsway.measurements.io import read_recording
from mastsway.measurements.preprocess import extract_sway
from mastsway.measurements.synth import analytic_sway_result, write_synthetic_recording


HEIGHTS = (7000.0, 9500.0, 11000.0)
LOADS = (0.0, 500.0, 1000.0)
#: plausible stiffer torsion for the empty mast (table 7.2 has no 0 kg column)
EMPTY = ["kappa1=4.5e9", "kappa2=3e9", "kappa3=3e9", "c3=1e9"]
SEEDS = int(os.environ.get("MASTSWAY_RELEASE_SEEDS", "1"))
_cache: dict = {}


def simulate(height: float, load: float, params: str, rate: float):
    """The sway test of one configuration, output at ``rate`` Hz (cached)."""
    key = (height, load, params, rate)
    if key not in _cache:
        model = None
        if rate != 60.0:
            src = Path(simulation.__file__).parents[1] / "data" / "masts" / "triplex-hilo-1.6t.toml"
            model = Path(os.environ.get("TMPDIR", "/tmp")) / f"mastsway_{rate:g}hz.toml"
            model.write_text(src.read_text().replace("DTOUT=0.016666667",
                                                     f"DTOUT={1 / rate:.9g}"))
        overrides = EMPTY if load == 0 else []
        table = "table-6.1" if load == 0 else params
        _cache[key] = simulation.run_sway_test(height, load, params=table,
                                               overrides=overrides, model_file=model)
    return _cache[key]


def release_error(result, tmp_path: Path, noise: float, seed: int) -> float:
    """Detected minus true release time, in samples of the recording."""
    info = write_synthetic_recording(result, tmp_path / "rec.tsv", noise=noise, seed=seed)
    ex = extract_sway(read_recording(info.path), axis="auto", window=None)
    assert ex.events.detected and ex.events.method == "kink"
    return (ex.events.release_time - info.release_time) * info.rate


def noise_cases(key: int) -> list[tuple[float, int]]:
    """(noise mm, seed) pairs: both ends of 0.05-0.3 mm for ``SEEDS`` seeds, or by
    default one of them with a seed that varies with the configuration ``key``."""
    if SEEDS > 1:
        return [(n, s) for n in (0.05, 0.3) for s in range(SEEDS)]
    return [(0.3 if key % 1000 == 0 else 0.05, key % 7)]


#: every configuration with both parameter sets, except table-6.1 at 0 kg: that is the
#: table-7.2 case at 0 kg already (table 7.2 has no 0 kg column, see simulate)
CASES = [(load, height, params) for params in ("table-7.2", "table-6.1") for height in HEIGHTS
         for load in LOADS if not (params == "table-6.1" and load == 0)]


@pytest.mark.parametrize("load, height, params", CASES)
def test_release_within_one_sample(tmp_path, params, height, load):
    result = simulate(height, load, params, 60.0)
    for noise, seed in noise_cases(int(height + load)):
        err = release_error(result, tmp_path, noise, seed)
        assert abs(err) <= 1.0, (noise, seed, err)


@pytest.mark.parametrize("height,load", [(7000.0, 0.0), (9500.0, 1000.0), (11000.0, 500.0)])
def test_release_within_one_sample_at_100_hz(tmp_path, height, load):
    """A 100 Hz recording (resampled to 60 Hz for the trace): one 100 Hz sample."""
    result = simulate(height, load, "table-7.2", 100.0)
    for noise, seed in noise_cases(int(height + load)):
        assert abs(release_error(result, tmp_path, noise, seed)) <= 1.0


def test_pull_never_released_is_a_clean_error(tmp_path):
    """A recording that ends during the hold: a one-line error naming the file, the
    marker and --release-time, not a traceback."""
    res = analytic_sway_result(sway_duration=0.0)
    keep = res.time < res.release_time - 0.2
    res.time = res.time[keep]
    res.marker_positions = {m: p[keep] for m, p in res.marker_positions.items()}
    path = tmp_path / "held.tsv"
    write_synthetic_recording(res, path, n_gaps=0)
    with pytest.raises(MastswayInputError) as err:
        extract_sway(read_recording(path))
    text = str(err.value)
    assert "\n" not in text and str(path) in text
    assert "Inner guide" in text and "--release-time" in text
