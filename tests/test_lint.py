"""The linter (ruff, its rules in pyproject.toml) passes on the tree, and the type checker (mypy) on
the typed Case and the errors; both come with the test extra."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(*args):
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_ruff_passes():
    res = _run("ruff", "check", "mastsway", "tests", "benchmarks")
    assert res.returncode == 0, res.stdout + res.stderr


def test_mypy_passes_on_the_case_and_the_errors():
    res = _run("mypy")           # files and settings: [tool.mypy] in pyproject.toml
    assert res.returncode == 0, res.stdout + res.stderr
    assert "mastsway/case" in (ROOT / "pyproject.toml").read_text()
