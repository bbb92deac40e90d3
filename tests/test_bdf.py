"""The compiled BDF/NDF integrator (mastsway.solvers.bdf): order, agreement with scipy, status codes."""
import numba as nb
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from conftest import scipy_rhs

from mastsway.physics import kernel as K
from mastsway.simulation.checkpoint import SwayCheckpoint
from mastsway.solvers import bdf, rosenbrock


@nb.njit(cache=True)
def linear_rhs(t, y, a, out):
    """y' = a y."""
    n = y.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += a[i, j] * y[j]
        out[i] = acc


@pytest.fixture(scope="module")
def linear():
    """(integrate bound to y' = A y, A, y0): two lightly damped oscillators (1 Hz, 5 Hz) and a
    stiff mode (-1e4 1/s) coupled to them, like the mast's sway and its BISTOP damping."""
    a = np.zeros((5, 5))
    for k, (w, z) in enumerate([(2 * np.pi, 0.02), (10 * np.pi, 0.05)]):
        a[2 * k, 2 * k + 1] = 1.0
        a[2 * k + 1, 2 * k] = -w * w
        a[2 * k + 1, 2 * k + 1] = -2 * z * w
    a[4, 4] = -1e4
    a[1, 4] = 50.0
    a[4, 0] = 3e3
    integrate = bdf.with_rhs(linear_rhs)

    def run(*arguments, fixed_order=0):        # one signature: one compilation (not cached)
        return integrate(*arguments, fixed_order)
    return run, a, np.array([1.0, 0.0, 0.5, 0.0, 0.3])


def _exact(a, y0, t):
    return np.array([scipy.linalg.expm(a * ti) @ y0 for ti in t])


def test_global_error_falls_with_the_tolerance(linear):
    integrate, a, y0 = linear
    t = np.linspace(0.0, 3.0, 181)
    exact = _exact(a, y0, t)
    errs = []
    for rtol in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8):
        Y, status, n_steps, n_rej, n_fev, h = integrate(a, y0, 0.0, t, rtol, np.full(5, 1e-9), 0.0, 1.0, 10**6)
        assert status == bdf.STATUS_OK
        errs.append(np.abs(Y - exact).max())
    assert all(e1 < e0 for e0, e1 in zip(errs, errs[1:]))
    assert errs[-1] < 3e-3 * errs[0]           # ~ proportional to the tolerance (measured: 1.2e-3)
    assert errs[-1] < 1e-4


@pytest.mark.parametrize("order", [1, 2])
def test_fixed_steps_of_a_fixed_order_converge_with_that_order(linear, order):
    """Fixed steps h, h/2 at a pinned order q (loose tolerances, h0 = h_max = h): the error
    at t = 1 s falls 2^q times (orders 1 and 2; the start at order 1 would mask higher ones)."""
    integrate, a, y0 = linear
    t = np.array([0.0, 1.0])
    ref = _exact(a, y0, t)[-1]
    loose = np.full(5, 1e6)
    errs = []
    for h in (5e-4, 2.5e-4):
        Y, status, n_steps, *_ = integrate(a, y0, 0.0, t, 1e6, loose, h, h, 10**7, fixed_order=order)
        assert status == bdf.STATUS_OK and n_steps == round(1.0 / h)
        errs.append(np.abs(Y[-1] - ref).max())
    assert 0.85 * 2**order < errs[0] / errs[1] < 1.15 * 2**order


def test_outputs_are_interpolated_not_stepped_onto(linear):
    """Output times do not change the steps (only the last one is stepped onto) and are
    within the tolerance's reach of the exact solution."""
    integrate, a, y0 = linear
    t = np.linspace(0.0, 2.0, 121)
    atol = np.full(5, 1e-9)
    Y, _, n_steps, n_rej, n_fev, _ = integrate(a, y0, 0.0, t, 1e-6, atol, 0.0, 1.0, 10**6)
    Y2, _, n_steps2, n_rej2, n_fev2, _ = integrate(a, y0, 0.0, t[[0, -1]], 1e-6, atol, 0.0, 1.0, 10**6)
    assert (n_steps, n_rej, n_fev) == (n_steps2, n_rej2, n_fev2)
    assert np.array_equal(Y[-1], Y2[-1]) and np.array_equal(Y[0], y0)
    assert np.abs(Y - _exact(a, y0, t)).max() < 1e-3


def test_follows_scipy_bdf(linear):
    """A port of scipy's BDF: on the linear system (scipy given the exact Jacobian) the same
    work and the same trajectory, to well within the tolerance."""
    integrate, a, y0 = linear
    t = np.linspace(0.0, 3.0, 181)
    atol = np.full(5, 1e-9)
    for rtol in (1e-5, 1e-7):
        Y, status, n_steps, n_rej, n_fev, _ = integrate(a, y0, 0.0, t, rtol, atol, 0.0, 1.0, 10**6)
        ref = scipy.integrate.solve_ivp(lambda _, y: a @ y, (0.0, 3.0), y0, method="BDF", t_eval=t,
                                        rtol=rtol, atol=atol, jac=a)
        # ours counts the start's Jacobian (5) and the first-step estimate (2)
        assert abs((n_fev - 7) / ref.nfev - 1.0) < 0.1
        assert np.abs(Y - ref.y.T).max() < 100 * rtol


def _free_sway(system, parameters, duration):
    test = SwayCheckpoint(system)
    _, pulled = test.equilibria(parameters)
    sw = test.switches
    sw[system.km.sw_pull] = 0.0
    args = (system.km, parameters.si(), sw, K.make_workspace(system.km))
    return args, pulled, test.t_release + np.linspace(0.0, duration, int(round(60 * duration)) + 1)


def test_agrees_with_scipy_radau_on_the_free_sway(mast_11m):
    """An independent stiff solver on the mast's equations (as test_physics'
    test_integrator_agrees_with_scipy_radau for the Rosenbrock)."""
    system, parameters = mast_11m
    args, pulled, t_eval = _free_sway(system, parameters, 1.5)
    ref = scipy.integrate.solve_ivp(scipy_rhs(args), (t_eval[0], t_eval[-1]), pulled, method="Radau", t_eval=t_eval,
                                    rtol=1e-10, atol=1e-12)
    Y, status, *_ = bdf.integrate(args, pulled, t_eval[0], t_eval, 1e-6, system.atol, 0.0,
                                  system.solver["max_step"], 10**6)
    assert status == bdf.STATUS_OK
    assert np.max(np.abs(Y[:, :4] - ref.y.T[:, :4])) < 1e-4 * np.max(np.abs(pulled[:4]))


def test_max_steps_is_a_status(mast_11m):
    system, parameters = mast_11m
    args, pulled, t_eval = _free_sway(system, parameters, 0.5)
    Y, status, n_steps, *_ = bdf.integrate(args, pulled, t_eval[0], t_eval, 1e-6, system.atol, 0.0,
                                           system.solver["max_step"], 20)
    assert status == bdf.STATUS_MAX_STEPS and n_steps == 20
    assert np.isnan(Y[-1]).all() and np.array_equal(Y[0], pulled)


def test_non_finite_right_hand_side_is_a_status_as_for_the_rosenbrock(mast_11m):
    """A NaN rate makes the right-hand side NaN: a status (the Rosenbrock's), not an exception."""
    system, parameters = mast_11m
    args, pulled, t_eval = _free_sway(system, parameters, 0.5)
    y0 = pulled.copy()
    y0[system.ndof] = np.nan
    run = (args, y0, t_eval[0], t_eval, 1e-6, system.atol, 0.0, system.solver["max_step"], 10**5)
    status = bdf.integrate(*run)[1]
    assert status in (bdf.STATUS_NOT_FINITE, bdf.STATUS_STEP_TOO_SMALL)
    assert status == rosenbrock.integrate(*run)[1]


@pytest.mark.parametrize("load, expected", [(0.0, "bdf"), (1000.0, "rosenbrock")])
def test_calibration_picks_the_cheaper_integrator_and_meets_the_accuracy(load, expected):
    """fit_method = "auto": a light mast's fit integrates with the BDF, a loaded one's with the
    Rosenbrock, each at the loosest tolerance whose sway is within fit_accuracy of an rtol
    1e-8 integration; the other integrator at its own calibrated tolerance costs more."""
    from conftest import mast

    system, parameters = mast(load=load, params="table-6.1")
    accuracy = system.solver["fit_accuracy"]
    test = SwayCheckpoint(system)
    assert test.methods == ("rosenbrock", "bdf")
    test.calibrate(parameters, accuracy, 6.0)
    assert test.method == expected
    chosen = test.run(parameters, 6.0)
    reference = SwayCheckpoint(system, rtol=1e-8, method="rosenbrock").run(parameters, 6.0)
    assert chosen.distance(reference) <= accuracy
    for method in set(test.methods) - {expected}:
        other = SwayCheckpoint(system, method=method)
        other.calibrate(parameters, accuracy, 6.0)
        assert other.run(parameters, 6.0).meta["fev"] > chosen.meta["fev"], method


def test_rodas_on_request_with_longer_steps_is_cheaper_on_a_loaded_mast():
    """fit_method = "rodas", fit_max_step = 20 ms: calibrated, RODAS4 meets the accuracy
    with fewer right-hand sides than the Rosenbrock at its calibration (README, Speed)."""
    from conftest import mast

    system, parameters = mast(load=1000.0, params="table-6.1", sets=("solver.fit_max_step=0.02",))
    accuracy = system.solver["fit_accuracy"]
    rodas = SwayCheckpoint(system, method="rodas")
    assert rodas.methods == ("rodas",) and rodas.max_step == 0.02
    rodas.calibrate(parameters, accuracy, 6.0)
    chosen = rodas.run(parameters, 6.0)
    reference = SwayCheckpoint(system, rtol=1e-8, method="rosenbrock").run(parameters, 6.0)
    assert chosen.distance(reference) <= accuracy
    ros = SwayCheckpoint(mast(load=1000.0, params="table-6.1")[0], method="rosenbrock")   # its 10 ms steps
    ros.calibrate(parameters, accuracy, 6.0)
    assert ros.run(parameters, 6.0).meta["fev"] > 1.2 * chosen.meta["fev"]
