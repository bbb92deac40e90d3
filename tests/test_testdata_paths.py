"""The real QTM files are found beside the checkout; CI (MASTSWAY_REQUIRE_TESTDATA=1) fails without them."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

from paths import QTM_DATA, REPO, REQUIRE_ENV

PROBE = '''from paths import needs_qtm_data


@needs_qtm_data
def test_reads_the_data():
    pass
'''


def test_qtm_data_is_found_relative_to_the_checkout():
    assert QTM_DATA == Path(__file__).resolve().parents[2] / "shared" / "testdata" / "qtm"
    assert REPO == Path(__file__).resolve().parents[1]


def _pytest_in_a_checkout_without_shared(tmp_path, require: bool):
    """pytest on a copy of tests/ (paths.py, conftest.py and a probe) in a checkout with no ../shared."""
    tests = tmp_path / "checkout" / "tests"
    tests.mkdir(parents=True)
    for name in ("paths.py", "conftest.py"):
        shutil.copy(Path(__file__).with_name(name), tests / name)
    (tests / "test_probe.py").write_text(PROBE)
    env = {k: v for k, v in os.environ.items() if k != REQUIRE_ENV}
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    if require:
        env[REQUIRE_ENV] = "1"
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:xdist", "-p", "no:cacheprovider",
                           str(tests)], capture_output=True, text=True, cwd=tests.parent, env=env, timeout=120)


def test_missing_data_skips_here_but_fails_under_ci(tmp_path):
    plain = _pytest_in_a_checkout_without_shared(tmp_path / "a", require=False)
    assert plain.returncode == 0 and "1 skipped" in plain.stdout, plain.stdout + plain.stderr
    ci = _pytest_in_a_checkout_without_shared(tmp_path / "b", require=True)
    assert ci.returncode != 0 and "passed" not in ci.stdout and "skipped" not in ci.stdout
    assert "QTM test data not found" in ci.stdout + ci.stderr and REQUIRE_ENV in ci.stdout + ci.stderr
