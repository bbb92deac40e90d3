"""The compiled-kernel cache follows the sources (issue: stale compiled code)."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import mastsway
from mastsway.runtime import kernel_cache

PACKAGE = Path(mastsway.__file__).resolve().parent

# the gravity moment of the 11 m mast through a *solver* kernel (solvers/static.py
# inlines physics/kernel.py): the code path that used to run stale compiled code
PROBE = """
import numpy as np
from mastsway.model.loader import load_model
from mastsway.model.parameters import resolve_parameters
from mastsway.model.system import build_system
from mastsway.solvers.static import stiffness
import numba
model = load_model(None, [])
system = build_system(model, 11000.0, 1000.0)
par = resolve_parameters(model, None, 11000.0, 1000.0).si()
sw = np.ones(64)
q = np.zeros(system.km.f_rot.max() + 2)
print(numba.config.CACHE_DIR)
print(repr(float(stiffness(0.0, q, system.km, par, sw, 1e-6)[0, 0])))
"""


def _probe(root: Path, cache: Path | None) -> tuple[str, float]:
    """(numba's cache folder, K[0,0]) from the package under ``root``; cache None: the session's."""
    env = {**os.environ, "PYTHONPATH": str(root)}
    if cache is not None:
        env["MASTSWAY_CACHE_DIR"] = str(cache)
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True,
                         check=True, cwd=root).stdout.split()
    return out[0], float(out[1])


def test_cache_lives_outside_the_package_and_is_keyed_by_sources():
    import mastsway.physics  # noqa: F401  (configures the cache)
    import numba

    folder = Path(numba.config.CACHE_DIR)
    assert PACKAGE not in folder.parents
    assert folder.name == f"numba-{kernel_cache.source_hash()}"
    names = {p.name for p in kernel_cache.compiled_sources()}
    assert {"kernel.py", "adams.py", "rosenbrock.py", "static.py", "profiles.py"} <= names


@pytest.mark.slow
def test_editing_a_copy_of_the_kernel_changes_the_solver_result(tmp_path):
    """Edit physics/kernel.py of a copied package: the solver that calls it must see the edit.
    (The unedited result comes from the installed package and the session's compiled kernels,
    so that only the edited copy compiles.)"""
    root = tmp_path / "src"
    shutil.copytree(PACKAGE, root / "mastsway", ignore=shutil.ignore_patterns("__pycache__"))
    folder1, k1 = _probe(PACKAGE.parent, None)
    kernel = root / "mastsway" / "physics" / "kernel.py"
    text = kernel.read_text()
    marker = "gx, gz = km.gravity[0], km.gravity[1]"
    assert marker in text
    kernel.write_text(text.replace(marker, "gx, gz = 1.5 * km.gravity[0], 1.5 * km.gravity[1]"))
    folder2, k2 = _probe(root, tmp_path / "cache")
    assert Path(folder2).name != Path(folder1).name      # the edit changed the source hash
    # the gravity (geometric) stiffness part of K[0,0] grew by half: the result changed
    assert abs(k2 - k1) > 1e-6 * abs(k1)
    # and the unedited sources still find their own compiled code
    assert Path(folder1).is_dir() and Path(folder2).is_dir()


def test_kernel_folders_unused_for_a_month_are_removed_and_no_others(tmp_path):
    import time

    current, recent, old = (tmp_path / f"numba-{n}" for n in ("cur", "recent", "old"))
    other = tmp_path / "not-a-kernel-folder"
    for folder in (current, recent, old, other):
        folder.mkdir()
        (folder / "f.nbi").write_bytes(b"x")
    month_ago = time.time() - 40 * 86400
    for folder in (current, old, other):
        os.utime(folder, (month_ago, month_ago))
    os.utime(recent, (time.time() - 10 * 86400,) * 2)
    assert kernel_cache.prune(tmp_path, keep=current) == [old]
    assert current.is_dir() and recent.is_dir() and other.is_dir() and not old.exists()


def test_configure_marks_its_folder_used(tmp_path, monkeypatch):
    import time

    monkeypatch.setenv("MASTSWAY_CACHE_DIR", str(tmp_path))
    import numba

    before, state = numba.config.CACHE_DIR, dict(kernel_cache._state)
    try:
        folder = kernel_cache.configure()
        assert folder.parent == tmp_path and time.time() - folder.stat().st_mtime < 60
    finally:
        numba.config.CACHE_DIR = before
        kernel_cache._state.update(state)


def _hits_and_misses(script: str, env: dict | None = None, cwd: Path | None = None) -> tuple[int, int]:
    """(cache hits, cache misses) that ``script`` prints, run in a fresh interpreter with ``env``
    added to the environment."""
    out = subprocess.run([sys.executable, "-c", script], env={**os.environ, **(env or {})},
                         capture_output=True, text=True, check=True, cwd=cwd).stdout.split()
    return int(out[0]), int(out[1])


# one small kernel, compiled or loaded: prints whether numba found it in the cache
RELOCATED = """
import numpy as np
from mastsway.solvers.rosenbrock import lu_factor
a = np.array([[4.0, 1.0], [1.0, 3.0]])
lu_factor(a, np.empty(2, dtype=np.int64))
print(sum(lu_factor.stats.cache_hits.values()), sum(lu_factor.stats.cache_misses.values()))
"""


def test_a_copy_of_the_package_elsewhere_loads_the_kernels_another_copy_compiled(tmp_path):
    """The README's two installs (``pip install .`` into site-packages, then ``pip install -e .``
    of the checkout) hold the same sources at two paths: the second must load what the first
    compiled, and an edited source must still compile afresh."""
    cache = tmp_path / "cache"
    roots = [tmp_path / "site-packages", tmp_path / "checkout" / "src"]
    for root in roots:
        shutil.copytree(PACKAGE, root / "mastsway", ignore=shutil.ignore_patterns("__pycache__"))

    def run(root):
        return _hits_and_misses(RELOCATED, {"PYTHONPATH": str(root), "MASTSWAY_CACHE_DIR": str(cache)},
                                tmp_path)

    assert run(roots[0]) == (0, 1)            # compiled
    assert run(roots[1]) == (1, 0)            # the other path loads it
    solver = roots[1] / "mastsway" / "solvers" / "rosenbrock.py"
    solver.write_text(solver.read_text() + "\n# edited\n")
    assert run(roots[1]) == (0, 1)            # changed sources compile again


PROFILE = """
from mastsway.physics.profiles import Profile, profile_eval
Profile.trapezoid(0.0, 1.0, 0.5, 1.0).evaluate([0.25, 0.5])
print(sum(profile_eval.stats.cache_hits.values()), sum(profile_eval.stats.cache_misses.values()))
"""


def test_a_kernel_python_calls_is_loaded_from_the_cache_by_the_next_process():
    """A profile evaluated from Python (the scenarios' motions) compiles its kernel at most
    once: the next process loads it.  A NaN default argument had made numba type the call
    ``omitted(default=nan)``, which never equals itself, so every process compiled it again
    (~0.5 s) and added one more copy to the cache's index."""
    _hits_and_misses(PROFILE)                 # compiled here unless an earlier process did
    assert _hits_and_misses(PROFILE) == (1, 0)    # loaded, not compiled
