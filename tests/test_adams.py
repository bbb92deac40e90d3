"""STEP, STEP5 and BISTOP against values worked out by hand from the Adams definitions."""
import numpy as np
import pytest

from mastsway.physics.adams import BISTOP, STEP, STEP5, step5_rates


def test_step_hand_values():
    # D = 0.25: 0.0625 * (3 - 0.5) = 0.15625 of the rise
    assert STEP(0.25, 0.0, 1.0, 1.0, 3.0) == pytest.approx(1.0 + 2.0 * 0.15625)
    assert STEP(-1.0, 0.0, 1.0, 1.0, 3.0) == 1.0
    assert STEP(2.0, 0.0, 1.0, 1.0, 3.0) == 3.0
    assert STEP(0.5, 0.0, 0.0, 1.0, 1.0) == pytest.approx(0.5)


def test_step5_hand_values():
    # D = 0.25: D^3 (10 - 15 D + 6 D^2) = 0.015625 * 6.625 = 0.103515625
    assert STEP5(0.25, 0.0, 0.0, 1.0, 2.0) == pytest.approx(2 * 0.103515625)
    x = np.array([-1.0, 0.5, 2.0])
    assert np.allclose(STEP5(x, 0.0, 0.0, 1.0, 4.0), [0.0, 2.0, 4.0])


def test_step_functions_continuous_with_continuous_slopes():
    x = np.linspace(-0.5, 1.5, 20001)
    for f in (STEP, STEP5):
        y = f(x, 0.0, 0.0, 1.0, 1.0)
        assert np.max(np.abs(np.diff(y))) < 1e-3           # no jumps
        slope = np.gradient(y, x)
        assert np.max(np.abs(np.diff(slope))) < 1e-2      # no kinks
        assert np.all(np.diff(y) >= -1e-15)                # monotone rise


def test_step5_rates_match_finite_differences():
    h = 1e-6
    for x in (0.1, 0.37, 0.8):
        v, r, a = step5_rates(x, 0.0, 1.0, 2.0, 5.0)
        assert v == pytest.approx(STEP5(x, 0.0, 1.0, 2.0, 5.0))
        assert r == pytest.approx((STEP5(x + h, 0, 1, 2, 5) - STEP5(x - h, 0, 1, 2, 5)) / (2 * h), rel=1e-6)
        assert a == pytest.approx((STEP5(x + h, 0, 1, 2, 5) - 2 * v + STEP5(x - h, 0, 1, 2, 5)) / h**2, rel=1e-3)


def test_bistop_hand_values_and_signs():
    # inside the gap: nothing, whatever the velocity
    assert BISTOP(0.05, 10.0, -0.1, 0.1, 10.0, 1.0, 5.0, 0.5) == 0.0
    # above x2 by 0.1 moving outwards: -k*0.1 - STEP(0.2, 0.1, 0, 0.6, 5)*1 = -1 - 0.52
    assert BISTOP(0.2, 1.0, -0.1, 0.1, 10.0, 1.0, 5.0, 0.5) == pytest.approx(-1.52)
    # below x1 by 0.1 moving outwards (negative velocity): +1 + 0.52
    assert BISTOP(-0.2, -1.0, -0.1, 0.1, 10.0, 1.0, 5.0, 0.5) == pytest.approx(1.52)
    # full damping beyond the penetration d, exponent 2: -k*pen^2 - cmax*v
    assert BISTOP(1.1, 2.0, -0.1, 0.1, 10.0, 2.0, 5.0, 0.5) == pytest.approx(-10.0 - 10.0)


def test_bistop_one_sided():
    # moving back into the gap fast: damping would pull, the contact cannot
    assert BISTOP(0.11, -1e6, -0.1, 0.1, 10.0, 1.0, 5.0, 0.5) == 0.0
    assert BISTOP(-0.11, 1e6, -0.1, 0.1, 10.0, 1.0, 5.0, 0.5) == 0.0
    x = np.linspace(-1, 1, 1001)
    f = BISTOP(x, 0.0, -0.1, 0.1, 10.0, 1.0, 5.0, 0.5)
    assert np.all(f[x > 0.1] < 0) and np.all(f[x < -0.1] > 0)
    assert np.max(np.abs(np.diff(f))) < 0.05          # continuous at the boundaries


def test_ufuncs_are_built_on_first_use_only():
    """Importing the simulator builds no ufunc (numba's ufunc set-up costs start-up time
    of every command); the first access builds it and keeps it."""
    import subprocess
    import sys

    code = ("import mastsway.simulation.simulate, mastsway.physics.adams as a\n"
            "assert 'STEP5' not in vars(a)\n"
            "assert a.STEP5(0.5, 0.0, 0.0, 1.0, 2.0) == 1.0 and a.STEP5 is vars(a)['STEP5']\n"
            "assert 'STEP' not in vars(a) and 'BISTOP' not in vars(a)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
