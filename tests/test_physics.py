"""Physics that must hold: energy, linear statics, frequencies, convergence, kinematics."""
import numpy as np
import pytest
import scipy.integrate
import scipy.optimize

from conftest import mast, scipy_rhs
from mastsway.model.system import MM, clearance_angle, roller_overlap
from mastsway.physics import kernel as K
from mastsway.simulation.simulate import Simulation, initial_switches
from mastsway.simulation.checkpoint import SwayCheckpoint
from mastsway.simulation.modes import natural_modes
from mastsway.solvers.linear import linearize, marker_jacobian

UNDAMPED = ["c1=0", "c2=0", "c3=0", "c4=0", "clearance.alpha=0"]
TIGHT = ["solver.atol_angle=1e-13", "solver.atol_slide=1e-10", "solver.atol_rate=1e-12"]


def _free_sway_start(system, parameters, kick):
    """Pre-pull equilibrium at the raised height, pull off, with velocity kick (SI)."""
    test = SwayCheckpoint(system)
    pre, _ = test.equilibria(parameters)
    sw = test.switches
    sw[system.km.sw_pull] = 0.0
    y0 = pre.copy()
    y0[system.ndof:] = kick
    return test, y0, sw


def _released(system, parameters):
    """The start of the free sway: release time (s), full-pull equilibrium (SI), the switches
    with the pull off, and the integrator's arguments."""
    test = SwayCheckpoint(system)
    _, pulled = test.equilibria(parameters)
    sw = test.switches
    sw[system.km.sw_pull] = 0.0
    return test.t_release, pulled, sw, (system.km, parameters.si(), sw, K.make_workspace(system.km))


def _fixed_step_errors(integrate, t_out, steps, rows=slice(None), **kw):
    """Largest state error at t_out[rows] of fixed steps h (exact Jacobian every step)
    against a tight run of the same integrator, for each h of ``steps``."""
    system, parameters = mast(UNDAMPED)
    test, y0, sw = _free_sway_start(system, parameters, [0.002, -0.003, 0.004, 0.001, 0.0])
    args = (system.km, parameters.si(), sw, K.make_workspace(system.km))
    t_out = test.t_unlock + np.asarray(t_out)
    loose = np.full(10, 1e6)
    ref = integrate(args, y0, test.t_unlock, t_out, 1e-11, np.full(10, 1e-14), 0.0, 1e-4, 10**7, True)[0]
    return [np.abs(integrate(args, y0, test.t_unlock, t_out, 1e6, loose, h, h, 10**7, True, **kw)[0]
                   - ref)[rows].max() for h in steps]


def test_body_accelerations_match_second_differences_of_positions(mast_11m, rng):
    """The propagated accelerations (moving pivots, Coriolis, prescribed slides) equal
    the second time derivative of the position-level kinematics."""
    system, _ = mast_11m
    km = system.km
    sw = initial_switches(system)
    sw[:4] = 0.0
    for t in (1.7, 4.9):        # free lift running, then mast extension running
        q, qd, qdd = rng.normal(0, 0.01, 5), rng.normal(0, 0.2, 5), rng.normal(0, 1.0, 5)
        q[4] += 2.0
        def pos(tau):
            return K.point_positions(q + qd * tau + 0.5 * qdd * tau**2, K.motion_values(t + tau, km, sw), km)
        h = 1e-4
        acc_fd = (pos(h) - 2 * pos(0.0) + pos(-h)) / h**2
        o, phi, cs, v, w, a, al = K.frame_arrays(system.km)
        K.propagate(q, qd, qdd, K.motion_values(t, km, sw), km, o, phi, cs, v, w, a, al)
        for i in range(km.p_frame.size):
            f = km.p_frame[i]
            dx, dz = K.point_offset(km, f, km.p_xyz[i, 0], km.p_xyz[i, 2], cs)
            acc = a[f] + al[f] * np.array([dz, -dx]) - w[f] ** 2 * np.array([dx, dz])
            assert np.allclose(acc, acc_fd[i], rtol=1e-4, atol=1e-5), (t, i)


def test_partial_velocities_match_unit_rate_propagation(mast_11m, rng):
    system, _ = mast_11m
    sw = initial_switches(system)
    for t in (1.7, 4.9, 8.0):
        q = rng.normal(0, 0.01, 5)
        q[4] += 2.0
        slides = K.motion_values(t, system.km, sw)
        o, phi, cs, v, w, a, al = K.frame_arrays(system.km)
        K.propagate(q, np.zeros(5), np.zeros(5), slides, system.km, o, phi, cs, v, w, a, al)
        jv, jw = np.empty((5, 6, 2)), np.empty((5, 6))
        K.frame_jacobians(o, cs, slides, system.km, jv, jw)
        jv2, jw2 = np.empty((5, 6, 2)), np.empty((5, 6))
        K.frame_jacobians_by_propagation(q, slides, system.km, jv2, jw2)
        assert np.allclose(jv, jv2, atol=1e-12) and np.allclose(jw, jw2)


def test_energy_conserved_without_damping_clearance_and_pull():
    system, parameters = mast(UNDAMPED + TIGHT)
    test, y0, sw = _free_sway_start(system, parameters, [0.002, -0.003, 0.004, 0.001, 0.0])
    sim = Simulation(system, parameters, [], rtol=1e-9)
    t_out, Y, _ = sim.dynamic(test.t_unlock, y0, sw, 10.0, 1 / 60)
    par = parameters.si()
    e = np.array([K.energy(t, y, system.km, par, sw) for t, y in zip(t_out, Y)])
    kinetic0 = 0.5 * y0[5:] @ linearize(system, parameters, y0[:5], test.t_unlock, sw)[0] @ y0[5:]
    assert np.ptp(Y[:, 0]) > 1e-4                      # it really swings
    assert np.max(np.abs(e - e[0])) / abs(e[0]) < 1e-6
    assert np.max(np.abs(e - e[0])) / kinetic0 < 1e-4   # also small against the sway energy


def test_energy_drifts_when_damping_is_on():
    system, parameters = mast(["clearance.alpha=0"])
    test, y0, sw = _free_sway_start(system, parameters, [0.002, -0.003, 0.004, 0.001, 0.0])
    sim = Simulation(system, parameters, [], rtol=1e-8)
    t_out, Y, _ = sim.dynamic(test.t_unlock, y0, sw, 3.0, 1 / 60)
    par = parameters.si()
    e = [K.energy(t, y, system.km, par, sw) for t, y in zip(t_out, Y)]
    assert e[-1] < e[0] and np.all(np.diff(e) <= 1e-9 * abs(e[0]))


def test_small_pull_deflection_equals_linear_compliance():
    """Clearance off: static deflection under 1 N equals J K^-1 Q of the stiffness matrix."""
    system, parameters = mast(["clearance.alpha=0", "pull.magnitude=1.0"])
    test = SwayCheckpoint(system)
    pre, pulled = test.equilibria(parameters)
    sw = test.switches
    sw_off = sw.copy()
    sw_off[system.km.sw_pull] = 0.0
    M, Kmat = linearize(system, parameters, pre[:5], test.t_unlock, sw_off)
    q_pull = np.zeros(5)
    load_force = K.static_residual(test.t_release, pre[:5], system.km, parameters.si(), sw) \
        - K.static_residual(test.t_unlock, pre[:5], system.km, parameters.si(), sw_off)
    q_pull = np.linalg.solve(Kmat, load_force)
    jac = marker_jacobian(system, pre[:5], test.t_unlock, sw_off)
    linear = jac @ q_pull / MM
    slides = K.motion_values(test.t_unlock, system.km, sw)
    rows = list(system.markers.values())
    static = (K.point_positions(pulled[:5], slides, system.km)[rows, 0]
              - K.point_positions(pre[:5], slides, system.km)[rows, 0]) / MM
    assert np.all(np.abs(linear) > 1e-3)
    assert np.allclose(static, linear, rtol=2e-3)


def test_free_oscillation_frequency_matches_modes():
    system, parameters = mast(UNDAMPED)
    modes = natural_modes(system, parameters)
    # start at the equilibrium, moving along mode 1: a pure first-mode oscillation
    shape = modes.shapes[0].copy()
    shape[4] *= MM
    test, y0, sw = _free_sway_start(system.without_clearance(), parameters, 0.01 * shape)
    sim = Simulation(test.system, parameters, [], rtol=1e-9)
    t_out, Y, _ = sim.dynamic(test.t_unlock, y0, sw, 12.0, 1 / 60)
    x = Y[:, 2] - y0[2]
    f0 = modes.frequencies[0]
    fit, _ = scipy.optimize.curve_fit(lambda t, a, f, p: a * np.sin(2 * np.pi * f * t + p),
                                      t_out - t_out[0], x, p0=[np.abs(x).max(), f0, 0.0])
    assert fit[1] == pytest.approx(f0, rel=5e-3)
    assert modes.frequencies[0] < modes.frequencies[1]


def test_modes_include_geometric_stiffness():
    """Without the gravity/chain-preload part of K the first mode comes out too high."""
    import scipy.linalg
    system, parameters = mast(UNDAMPED)
    modes = natural_modes(system, parameters)
    weightless, _ = mast(UNDAMPED + ["gravity.vector=[0.0, 0.0, 0.0]"])
    test = SwayCheckpoint(weightless)
    sw = initial_switches(weightless)
    sw[:4] = 0.0
    sw[system.km.sw_pull] = 0.0
    _, k_no_gravity = linearize(weightless, parameters, modes.equilibrium, test.t_unlock, sw)
    f_no_gravity = np.sqrt(scipy.linalg.eigh(k_no_gravity, modes.mass, eigvals_only=True)) / (2 * np.pi)
    assert f_no_gravity[0] > 1.05 * modes.frequencies[0]
    assert np.all(np.linalg.eigvalsh(modes.stiffness - k_no_gravity)[:1] < 0)   # gravity softens


@pytest.mark.parametrize("which", ["rtol", "fit_rtol"])
@pytest.mark.parametrize("height, load", [(11000.0, 1000.0), (7000.0, 500.0)])
def test_halving_tolerance_moves_trace_less_than_0_1_percent(which, height, load):
    """At the default tolerances (simulate's and the fit's), also with the stiff c3 = 2.06e11."""
    system, parameters = mast(height=height, load=load)
    rtol = system.solver[which]
    a = SwayCheckpoint(system, rtol=rtol).run(parameters, 6.0)
    b = SwayCheckpoint(system, rtol=rtol / 2).run(parameters, 6.0)
    for m in a.markers:
        peak = np.abs(a.deflection[m]).max()
        assert np.max(np.abs(a.deflection[m] - b.deflection[m])) < 1e-3 * peak


@pytest.mark.parametrize("method", ["rosenbrock", "rodas"])
def test_integrator_agrees_with_scipy_radau(mast_11m, method):
    """An independent stiff solver on the same equations gives the same sway (RODAS4: its
    outputs are interpolated, not stepped onto)."""
    system, parameters = mast_11m
    t0, pulled, sw, args = _released(system, parameters)
    t_eval = t0 + np.linspace(0, 1.5, 91)
    ref = scipy.integrate.solve_ivp(scipy_rhs(args), (t0, t_eval[-1]), pulled, method="Radau", t_eval=t_eval,
                                    rtol=1e-10, atol=1e-12)
    Y, *_ = Simulation(system, parameters, [], rtol=1e-6, method=method).dynamic(t0, pulled, sw, 1.5,
                                                                                1 / 60)[1:]
    assert np.max(np.abs(Y[:, :4] - ref.y.T[:, :4])) < 1e-4 * np.max(np.abs(pulled[:4]))


@pytest.mark.parametrize("zero_jacobian", [False, True])
def test_rosenbrock_w_is_third_order_with_any_jacobian(zero_jacobian):
    """Fixed steps h, h/2: the error falls ~8 times, also with J = 0 (the W-property
    that lets the integrator reuse a lagged Jacobian)."""
    from mastsway.solvers.rosenbrock import integrate

    errs = _fixed_step_errors(integrate, [0.0, 0.5], (0.004, 0.002), rows=-1, zero_jacobian=zero_jacobian)
    assert 6 < errs[0] / errs[1] < 10


def test_rodas_is_fourth_order_and_its_dense_output_third():
    """RODAS4 with fixed steps h, h/2: at a step the error falls ~16 times (order 4); at
    outputs between steps, interpolated, it falls as fast (the order-3 dense output has a
    local error of order h^4) -- a linear or cubic-Hermite interpolation would give 4 or
    less there."""
    from mastsway.solvers.rosenbrock import integrate_rodas

    at_steps = _fixed_step_errors(integrate_rodas, [0.5], (0.01, 0.005))
    assert 12 < at_steps[0] / at_steps[1] < 20
    between = _fixed_step_errors(integrate_rodas, [0.0137, 0.1013, 0.2571, 0.3339, 0.4463, 0.5],
                                 (0.01, 0.005), rows=slice(0, -1))     # not the last: stepped onto
    assert 10 < between[0] / between[1] < 20


def test_hilo_raise_kinematics(mast_11m):
    """Free lift first (forks up the inner guide), then extension; final height H."""
    system, parameters = mast_11m
    sim = Simulation(system, parameters, None)
    result = sim.run()
    t = result.time
    raise_ = result.step == 1
    fork_z = result.body_positions["forks"][:, 1] - result.body_positions["forks"][0, 1]
    inner_z = result.body_positions["inner_guide"][:, 1] - result.body_positions["inner_guide"][0, 1]
    free = raise_ & (t > 0.5) & (t < 3.0)
    ext = raise_ & (t > 3.0)
    assert np.all(np.abs(inner_z[free]) < 1e-9)                       # no extension during free lift
    climb = np.diff(result.fork_slide[free])
    assert np.all(climb > -0.05) and climb.sum() > 0.99 * 2 * system.strokes.x_f   # forks climb (chain bounce < 0.05 mm)
    assert np.ptp(result.fork_slide[ext]) < 5.0     # then ride along, bouncing on the elastic chain (mm)
    assert np.all(np.diff(inner_z[ext & (t < 6.99)]) > 0)
    x_f, x_m = system.strokes.x_f, system.strokes.x_m
    assert inner_z[raise_][-1] == pytest.approx(2 * x_m, abs=1e-6)     # inner guide rises 2 x_m
    mid_z = result.body_positions["middle_guide"][:, 1] - result.body_positions["middle_guide"][0, 1]
    assert mid_z[raise_][-1] == pytest.approx(x_m, abs=1e-6)           # middle guide x_m
    # fork height gained = 2 x_f + 2 x_m (eqs. 3.6, 3.7) up to the chain's change of stretch
    assert fork_z[raise_][-1] == pytest.approx(2 * x_f + 2 * x_m, abs=1.0)
    assert system.height == pytest.approx(2 * x_f + 2 * x_m)


def test_locks_hold_until_released(mast_11m):
    system, parameters = mast_11m
    result = Simulation(system, parameters, None).run()
    locked = result.step == 1
    assert np.all(np.abs(result.joint_angles[locked]) < 1e-12)      # held at 0 (round-off only)
    assert np.all(np.abs(result.joint_angles[result.step == 4]).max(axis=0) > 1e-4)


def test_main_chain_length_constant_during_extension(mast_11m):
    system, _ = mast_11m
    sw = initial_switches(system)
    q = np.zeros(5)
    q[4] = 2 * system.strokes.x_f * MM
    lengths = np.array([K.chain_lengths(K.point_positions(q, K.motion_values(t, system.km, sw), system.km),
                                        system.km) for t in np.linspace(3.0, 7.0, 41)])
    main = [system.chains.index("main_left"), system.chains.index("main_right")]
    # the chain's vertical run is exactly constant (x_m added over the pulley, x_m taken
    # from the run to the inner guide); the horizontal offsets of the points make the
    # 3-D length change by about a millimetre over the full 3.8 m stroke
    assert np.ptp(lengths[:, main], axis=0).max() < 2e-3
    assert lengths[0, main[0]] == pytest.approx(system.km.ch_l0[main[0]], abs=1e-5)  # L0 as printed
    vertical = []
    for t in np.linspace(3.0, 7.0, 41):
        pos = K.point_positions(q, K.motion_values(t, system.km, sw), system.km)
        segs = [i for i in range(system.km.s_a.size) if system.km.s_chain[i] == main[0]]
        vertical.append(sum(abs(pos[system.km.s_b[i], 1] - pos[system.km.s_a[i], 1]) for i in segs))
    assert np.ptp(vertical) < 1e-9


def test_roller_overlap_and_clearance_angle(mast_11m):
    system, _ = mast_11m
    model = system.model
    lift = model.data["lift"]
    d_min = lift["d_max"] - (lift["h_max"] - lift["h_f"]) / 2
    assert roller_overlap(model, 2000.0) == lift["d_max"]
    assert roller_overlap(model, lift["h_f"]) == lift["d_max"]
    assert roller_overlap(model, lift["h_max"]) == pytest.approx(d_min)
    assert roller_overlap(model, 9500.0) == pytest.approx(d_min + 750.0)
    assert clearance_angle(model, 11000.0) == pytest.approx(np.arctan(0.2 / 491.0))
    # the kernel's theta_c follows the same d(h) during the extension
    sw = initial_switches(system)
    for t, h in ((2.0, 2000.0), (7.0, 11000.0)):
        tc = K.theta_c(system.km, K.motion_values(t, system.km, sw))
        assert tc[1] == pytest.approx(clearance_angle(model, h)) and tc[2] == tc[1]
        assert tc[0] == 0.0 and tc[3] == 0.0


def test_landing_steps_share_each_output_interval_evenly(mast_11m):
    """The Rosenbrock ends a step on every output time, so with outputs at 60 Hz and max_step
    10 ms it takes two steps per interval whatever it is allowed: equal ones (8.3 ms), which
    keep one LU factorisation and are no less accurate than 10 ms followed by 6.7 ms (here 5 %
    closer to the exact sway; the worst of 12 Table 7.1 candidates 16 %)."""
    from mastsway.simulation.simulate import landing_step
    from mastsway.solvers.rosenbrock import integrate

    assert landing_step(0.01, 1 / 60) == pytest.approx(1 / 120, rel=1e-15)
    assert landing_step(1 / 120, 1 / 60) == pytest.approx(1 / 120, rel=1e-15)  # a share stays a share
    assert landing_step(0.02, 1 / 60) == pytest.approx(1 / 60, rel=1e-15)
    assert landing_step(0.005, 1 / 60) == pytest.approx(1 / 240, rel=1e-15)
    system, parameters = mast_11m
    t0, pulled, sw, args = _released(system, parameters)
    steps, rejected, _, h_last = Simulation(system, parameters, [], rtol=0.1, max_step=0.01).dynamic(
        t0, pulled, sw, 3.0, 1 / 60)[2]
    assert h_last == pytest.approx(1 / 120, rel=1e-12) and rejected == 0
    assert 360 <= steps <= 363            # two per interval, and the first one's start from 1 ms
    t_out = t0 + np.linspace(0.0, 6.0, 361)
    exact = integrate(args, pulled, t0, t_out, 1e-9, system.atol, 0.0, 0.01, 10**7)[0]
    uneven, even = (np.abs(integrate(args, pulled, t0, t_out, 0.1, system.atol, 0.0, h, 10**7)[0]
                           - exact)[:, :4].max() for h in (0.01, 1 / 120))
    assert even < uneven


def test_fast_sway_test_equals_full_script(mast_11m):
    system, parameters = mast_11m
    full = Simulation(system, parameters, None).run().sway()
    fast = SwayCheckpoint(system, rtol=system.solver["rtol"]).run(parameters)
    for m in full.markers:
        assert np.max(np.abs(full.deflection[m] - fast.deflection[m])) < 1e-4 * np.abs(full.deflection[m]).max()


def test_shared_equilibria_are_those_of_a_fresh_solve(mast_11m):
    """SwayCheckpoint keeps the equilibria per kappa: damping cannot move a static equilibrium,
    so a parameter set with other c gets exactly what a fresh SwayCheckpoint solves, and
    another kappa gets its own."""
    from mastsway.model.parameters import Parameters

    system, parameters = mast_11m
    shared = SwayCheckpoint(system)
    shared.equilibria(parameters)
    other_c = Parameters(parameters.kappa, tuple(10.0 * c for c in parameters.c))
    for got, fresh in zip(shared.equilibria(other_c), SwayCheckpoint(system).equilibria(other_c)):
        assert np.array_equal(got, fresh)
    softer = Parameters((parameters.kappa[0], 0.8 * parameters.kappa[1], *parameters.kappa[2:]),
                        parameters.c)
    assert not np.allclose(shared.equilibria(softer)[1], shared.equilibria(parameters)[1])


def test_fit_tolerance_calibration_meets_its_accuracy_per_configuration():
    """The light 11 m mast needs a tighter tolerance than the loaded one; both then meet the
    accuracy against an rtol 1e-8 reference."""
    from mastsway.model.parameters import Parameters

    light = {"kappa1": 6.2e9, "kappa2": 1.6e9, "kappa3": 6.4e8, "c3": 1.8e10}
    tolerances = []
    for load, values in ((0.0, light), (1000.0, {})):
        system, base = mast(load=load, params="table-6.1" if load == 0 else "table-7.2")
        parameters = Parameters.from_dict(values, base)
        test = SwayCheckpoint(system)
        rtol = test.calibrate(parameters, 0.02, 6.0)
        reference = SwayCheckpoint(system, rtol=1e-8).run(parameters, 6.0)
        trace = test.run(parameters, 6.0)
        error = max(np.abs(trace.deflection[m] - reference.deflection[m]).max() for m in trace.markers)
        assert error < 0.03, (load, rtol, error)
        tolerances.append(rtol)
    assert tolerances[0] < tolerances[1] == system.solver["fit_rtol"]


@pytest.mark.parametrize("kappa3", [1e9, 4.66e10, 1e12])
def test_static_equilibrium_with_a_stiff_joint_inside_its_clearance(kappa3):
    """7 m / 0 kg: after the locks are released j3 rests inside its clearance (theta_c 8e-5 rad)
    carrying a gravity moment; Newton must cross the dead zone to contact however stiff the
    joint (borrowing kappa3 = 4.66e10 alone moved it by 1.4e-5 rad and gave up).  The
    equilibrium balances the moment on the contact side, and stiffer contact penetrates less."""
    from mastsway.model.parameters import Parameters

    system, base = mast(height=7000.0, load=0.0, params="table-6.1")
    test = SwayCheckpoint(system)
    pre, _ = test.equilibria(Parameters.from_dict({"kappa3": kappa3}, base))
    sw = test.switches
    q = pre[:system.ndof]
    tc = K.theta_c(system.km, K.motion_values(test.t_unlock, system.km, sw))
    g = K.static_residual(test.t_unlock, q, system.km, Parameters.from_dict({"kappa3": kappa3}, base).si(), sw)
    scale = sum(system.km.b_mass) * 9.81
    assert np.abs(g).max() < 1e-8 * scale
    assert abs(q[2]) > tc[2]                             # in contact, beyond the clearance
    assert abs(q[2]) - tc[2] < 2e3 / (kappa3 * 1e-3)    # penetration ~ moment / kappa (N m, N m/rad)


def test_static_from_a_slack_chain_start_is_no_equilibrium_not_a_crash():
    """Newton started with the forks lifted off their chain (a coordinate nothing holds: the
    tangent is singular) reports that there is no equilibrium from there (a
    NoEquilibriumError, which the CLI and the fits report), not numpy's LinAlgError as it
    did; from the raised state itself it finds the equilibrium."""
    from mastsway.errors import NoEquilibriumError

    system, parameters = mast(load=0.0, params="table-6.1")
    test = SwayCheckpoint(system)
    test.equilibria(parameters)
    y, sw = test._raised
    sim = Simulation(system, parameters, [])
    sim.static(test.t_unlock, y, sw)                      # the raised state: an equilibrium
    lifted = y.copy()
    lifted[system.coordinate_names.index("s_j4")] += 0.01  # forks 10 mm up, chain slack
    with pytest.raises(NoEquilibriumError, match="singular"):
        sim.static(test.t_unlock, lifted, sw)
