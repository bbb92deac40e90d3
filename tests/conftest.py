"""Shared fixtures: the built-in mast in the thesis' main configuration."""
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mastsway.model.loader import load_model
from mastsway.model.parameters import resolve_parameters
from mastsway.model.system import build_system

from paths import REQUIRE_ENV, missing_testdata, testdata_required


def _explicit_dist(config) -> bool:
    """Whether the command line chose the xdist distribution itself."""
    return any(a in ("--dist", "-d", "--distload") or a.startswith("--dist=")
               for a in config.invocation_params.args)


def pytest_configure(config):
    """Under ``MASTSWAY_REQUIRE_TESTDATA=1`` (CI) missing QTM test data fails the run
    instead of skipping the ~50 tests that read the real files.

    With ``-n N`` and no ``--dist``, tests are distributed by ``loadgroup``: those marked
    ``xdist_group(name)`` (the demo campaign's, which share one ~2 min fixture) run on one
    worker, so the fixture is built once, not once per worker.  Set here rather than in
    ``addopts`` (which would break ``-p no:xdist``) on both sides: the controller picks the
    scheduler, each worker (which parses the command line itself) reports the groups.
    """
    if not _explicit_dist(config):
        if hasattr(config, "workerinput"):
            config.option.loadgroup = True
        elif getattr(config.option, "dist", None) == "load":
            config.option.dist = "loadgroup"
    why = missing_testdata()
    if why and testdata_required():
        raise pytest.UsageError(f"{why}; {REQUIRE_ENV}=1 requires it")
    if (not hasattr(config, "workerinput") and (getattr(config.option, "numprocesses", None) or 0) >= 2
            and _whole_suite(config)):
        warm_kernels()


def _whole_suite(config) -> bool:
    """Whether pytest was given no test paths (the README's command), so that it runs every
    test: a chosen few need not wait for every kernel to compile."""
    source = getattr(config, "args_source", None)       # pytest >= 7.2
    return source is None or source.name != "ARGS"


WARM_KERNELS = Path(__file__).with_name("warm_kernels.py")


def warm_kernels() -> None:
    """Before the xdist workers start (``-n 2``, the whole suite): compile (or load) the kernels
    the suite uses, the two parts of ``warm_kernels.py`` in two processes at once (see there
    why).  A part that fails only costs its head start: the tests that need its kernels
    compile them."""
    if not WARM_KERNELS.exists():          # a partial copy of tests/ (test_test_setup)
        return
    start = time.perf_counter()
    print("compiling or loading the suite's numba kernels before the workers start "
          "(tests/warm_kernels.py: minutes the first time, seconds once cached) ...",
          file=sys.stderr, flush=True)
    parts = [subprocess.Popen([sys.executable, str(WARM_KERNELS), part], stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True) for part in ("fits", "checks")]
    for part in parts:
        _, err = part.communicate()
        if part.returncode:
            print(f"warm_kernels.py {part.args[-1]} failed: {(err.strip().splitlines() or ['?'])[-1]}",
                  file=sys.stderr)
    print(f"kernels compiled or loaded in {time.perf_counter() - start:.0f} s (tests/warm_kernels.py)",
          file=sys.stderr)


def mast(sets=(), height=11000.0, load=1000.0, params="table-7.2"):
    """(system, parameters) for the built-in mast with --set overrides."""
    model = load_model(None, list(sets))
    return build_system(model, height, load), resolve_parameters(model, params, height, load)


def scipy_rhs(args):
    """The mast's state equation y' = f(t, y) for scipy's integrators, with args = (km, par,
    sw, workspace) as the compiled integrators get them.  Radau also passes column views:
    a contiguous copy keeps the kernel's one compiled array layout (a view would compile
    the right-hand side again)."""
    from mastsway.physics import kernel as K

    out = np.empty(2 * args[0].ndof)

    def f(t, y):
        K.state_derivative_args(t, np.ascontiguousarray(y), args, out)
        return out.copy()
    return f


@pytest.fixture(scope="session")
def mast_11m():
    return mast()


@pytest.fixture
def rng():
    return np.random.default_rng(7)
