"""The test set-up itself: the real QTM files are found beside the checkout, CI
(MASTSWAY_REQUIRE_TESTDATA=1) fails without them, and `-n 2` keeps an xdist_group on one worker."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from paths import QTM_DATA, REPO, REQUIRE_ENV

PROBE = '''from paths import needs_qtm_data


@needs_qtm_data
def test_reads_the_data():
    pass
'''


def test_qtm_data_is_found_relative_to_the_checkout():
    assert QTM_DATA == Path(__file__).resolve().parents[2] / "shared" / "testdata" / "qtm"
    assert REPO == Path(__file__).resolve().parents[1]


GROUPED = '''import os

import pytest


@pytest.mark.xdist_group("probe")
@pytest.mark.parametrize("k", range(6))
def test_grouped(k):
    with open(os.path.join(os.environ["PROBE_OUT"], f"ran-{k}"), "w") as fh:
        fh.write(os.environ["PYTEST_XDIST_WORKER"])
'''


def _pytest_in_a_checkout(tmp_path, probe: str, *args: str, require: bool = False, shared: bool = False):
    """pytest on a copy of tests/ (paths.py, conftest.py and a probe) in a checkout beside no ../shared."""
    tests = tmp_path / "checkout" / "tests"
    tests.mkdir(parents=True)
    for name in ("paths.py", "conftest.py"):
        shutil.copy(Path(__file__).with_name(name), tests / name)
    (tests / "test_probe.py").write_text(probe)
    env = {k: v for k, v in os.environ.items() if k != REQUIRE_ENV}
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    env["PROBE_OUT"] = str(tmp_path)
    if require:
        env[REQUIRE_ENV] = "1"
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args, str(tests)],
                          capture_output=True, text=True, cwd=tests.parent, env=env, timeout=120)


def _pytest_in_a_checkout_without_shared(tmp_path, require: bool):
    return _pytest_in_a_checkout(tmp_path, PROBE, "-p", "no:xdist", require=require)


@pytest.mark.slow
def test_missing_data_skips_here_but_fails_under_ci(tmp_path):
    plain = _pytest_in_a_checkout_without_shared(tmp_path / "a", require=False)
    assert plain.returncode == 0 and "1 skipped" in plain.stdout, plain.stdout + plain.stderr
    ci = _pytest_in_a_checkout_without_shared(tmp_path / "b", require=True)
    assert ci.returncode != 0 and "passed" not in ci.stdout and "skipped" not in ci.stdout
    assert "QTM test data not found" in ci.stdout + ci.stderr and REQUIRE_ENV in ci.stdout + ci.stderr


@pytest.mark.slow
def test_an_xdist_group_runs_on_one_worker(tmp_path):
    """`-n 2` without --dist distributes by loadgroup (conftest): the six grouped probes, which
    stand for the demo tests sharing one fixture, all run on the same worker."""
    proc = _pytest_in_a_checkout(tmp_path, GROUPED, "-n", "2")
    assert proc.returncode == 0 and "6 passed" in proc.stdout, proc.stdout + proc.stderr
    workers = {f.read_text() for f in tmp_path.glob("ran-*")}
    assert len(list(tmp_path.glob("ran-*"))) == 6 and len(workers) == 1, workers
