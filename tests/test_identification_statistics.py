"""identify()'s intervals against ordinary least squares on a linear model (scipy's curve_fit).

On a model linear in the log-parameters, the linearisation identify() rests on is exact, so its
standard errors, Student-t intervals, residual sigma and correlation must be those of ordinary
least squares: here computed by scipy.optimize.curve_fit, with the intercept either fitted as a
parameter by curve_fit or profiled out as a nuisance (a reference offset) for identify().
"""
import math

import numpy as np
import pytest
import scipy.optimize
import scipy.stats

from mastsway.identification.search import identify


def linear_problem(seed=3, n=40):
    """y = a + b1 u1 + b2 u2 + noise; returns (u, y)."""
    rng = np.random.default_rng(seed)
    u = rng.normal(0.0, 1.0, (n, 2))
    y = 0.7 + math.log(4e9) * u[:, 0] + math.log(2e9) * u[:, 1] + rng.normal(0.0, 0.5, n)
    return u, y


def ols(u, y, confidence):
    """curve_fit on y = a + b1 u1 + b2 u2: estimates, standard errors, t intervals, sigma, corr."""
    def model(uu, a, b1, b2):
        return a + b1 * uu[:, 0] + b2 * uu[:, 1]
    p, pcov = scipy.optimize.curve_fit(model, u, y, p0=[0.0, 1.0, 1.0])
    dof = y.size - 3
    se = np.sqrt(np.diag(pcov))
    t = scipy.stats.t.ppf(0.5 + confidence / 2, dof)
    sigma = math.sqrt(np.sum((y - model(u, *p)) ** 2) / dof)
    return p, se, [(p[i] - t * se[i], p[i] + t * se[i]) for i in range(3)], sigma, \
        pcov / np.outer(se, se)


def profiled(u, y):
    """Slopes with the intercept profiled out: the projected Jacobian and the residuals at the optimum."""
    n = y.size
    project = np.eye(n) - np.full((n, n), 1.0 / n)
    jac = -project @ u                                  # d r / d b of r = P (y - u b)
    b = np.linalg.lstsq(project @ u, project @ y, rcond=None)[0]
    return jac, project @ (y - u @ b), b


@pytest.mark.parametrize("confidence", [0.95, 0.68])
def test_intervals_equal_ordinary_least_squares(confidence):
    u, y = linear_problem()
    p, se, ci, sigma, corr = ols(u, y, confidence)
    jac, r, b = profiled(u, y)
    np.testing.assert_allclose(b, p[1:], rtol=1e-7)
    stat = identify(jac, r, ["kappa1", "kappa2"], b, ci_factor=1e6, confidence=confidence, nuisance=1)
    assert stat.dof == y.size - 3 and stat.sigma == pytest.approx(sigma, rel=1e-7)
    for i, name in enumerate(["kappa1", "kappa2"]):
        assert stat.std_log[name] == pytest.approx(se[i + 1], rel=1e-6)
        lo, hi = stat.intervals[name]            # in file units: exp of the log-parameter interval
        assert (math.log(lo), math.log(hi)) == pytest.approx(ci[i + 1], rel=1e-7)
    assert stat.correlation[0, 1] == pytest.approx(corr[1, 2], rel=1e-6)
    assert stat.undetermined == []


def test_shift_interval_is_linear_and_undetermined_flags_wide_intervals():
    """The last quantity as a time shift: its interval is not exponentiated; a parameter whose
    OLS interval is wider than ci_factor either way is undetermined and widened to the box."""
    u, y = linear_problem(seed=5)
    _, _, ci, _, _ = ols(u, y, 0.95)
    jac, r, b = profiled(u, y)
    half = 0.5 * (ci[1][1] - ci[1][0])
    factor = math.exp(0.9 * half)                         # just narrower than kappa1's interval
    box = (np.array([b[0] - 10.0, b[1] - 10.0]), np.array([b[0] + 10.0, b[1] + 10.0]))
    stat = identify(jac, r, ["kappa1", "shift"], b, ci_factor=factor, shift=True, nuisance=1, box=box)
    assert stat.intervals["shift"] == pytest.approx(ci[2], rel=1e-7)
    assert stat.undetermined == ["kappa1"]
    assert stat.intervals["kappa1"] == pytest.approx((math.exp(b[0] - 10.0), math.exp(b[0] + 10.0)))
    wider = identify(jac, r, ["kappa1", "shift"], b, ci_factor=math.exp(1.1 * half), shift=True, nuisance=1)
    assert wider.undetermined == []
