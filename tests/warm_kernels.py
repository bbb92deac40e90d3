"""Compile (or load) the numba kernels the test suite uses, before its workers start.

    python tests/warm_kernels.py fits|checks

With ``-n 2`` and a cold kernel cache (CI: only the main job's kernels are
compiled), each xdist worker and every subprocess a test starts (CLI runs,
Dask workers, the tuner's server) compiled whatever it needed first, often
the same kernel at the same time in several processes.  ``conftest.py`` therefore runs the
two parts below in two processes at once (each compiles different kernels)
and starts the workers when both are done; with a warm cache the two
processes only load the kernels (a few seconds).  Each workload calls the
kernels as the package and the tests do, so that numba compiles the
signatures they use; one it misses is compiled by the test that needs it, as
before.  Measured (2026-12-21, 2 cores, a fresh cache and the main job first, runs
in the order before/after/after/before): 343, 313, 336, 338 s, about 5 % saved.
"""
from __future__ import annotations

import sys

import numpy as np

from conftest import mast
from mastsway.physics import kernel as K
from mastsway.simulation.simulate import Simulation
from mastsway.simulation.checkpoint import SwayCheckpoint


def fits() -> None:
    """The fit evaluations of every integrator (BDF, RODAS4, ROS34PW2 and the sway's
    marker series), as the campaign, fit and tuner tests run them."""
    system, parameters = mast()
    for method in ("bdf", "rodas", "rosenbrock"):
        SwayCheckpoint(system, method=method).run(parameters, 0.2)


def checks() -> None:
    """The scripted run (statics, outputs) and the kernels the physics tests call directly."""
    from mastsway.physics.adams import BISTOP, STEP, STEP5, step5_rates
    from mastsway.physics.profiles import Profile
    from mastsway.solvers.rosenbrock import integrate, integrate_rodas

    system, parameters = mast()
    Simulation(system, parameters).run()
    km, par = system.km, parameters.si()
    test = SwayCheckpoint(system)
    pre, _ = test.equilibria(parameters)
    sw = test.switches
    t, q, y = test.t_unlock, pre[:system.ndof], pre
    zero = np.zeros(system.ndof)
    slides = K.motion_values(t, km, sw)
    o, phi, cs, v, w, a, al = K.frame_arrays(km)
    K.propagate(q, zero, zero, slides, km, o, phi, cs, v, w, a, al)
    K.point_offset(km, 1, km.p_xyz[0, 0], km.p_xyz[0, 2], cs)
    jv, jw = np.empty((system.ndof, km.n_frames, 2)), np.empty((system.ndof, km.n_frames))
    K.frame_jacobians(o, cs, slides, km, jv, jw)
    K.frame_jacobians_by_propagation(q, slides, km, jv, jw)
    K.chain_lengths(K.point_positions(q, slides, km), km)
    K.theta_c(km, slides)
    K.static_residual(t, q, km, par, sw)
    K.mass_and_forces(t, q, zero, km, par, sw, np.empty((system.ndof, system.ndof)), np.empty(system.ndof))
    K.energy(t, y, km, par, sw)
    K.base_reaction(t, y, km, par, sw)
    args = (km, par, sw, K.make_workspace(km))
    t_out = t + np.array([0.0, 0.01])
    loose = np.full(y.size, 1e6)
    for run in (integrate, integrate_rodas):          # the order tests' signatures
        run(args, y, t, t_out, 1e6, loose, 0.005, 0.005, 10**7, True)
    integrate(args, y, t, t_out, 1e6, loose, 0.005, 0.005, 10**7, True, zero_jacobian=True)
    for ufunc in (STEP, STEP5):
        ufunc(0.5, 0.0, 0.0, 1.0, 1.0)
    BISTOP(0.5, 0.0, -1.0, 1.0, 1.0, 1.0, 1.0, 0.1)
    step5_rates(0.5, 0.0, 0.0, 1.0, 1.0)
    Profile.trapezoid(0.0, 1.0, 0.5, 1.0).evaluate([0.5])


PARTS = {"fits": fits, "checks": checks}

if __name__ == "__main__":
    PARTS[sys.argv[1]]()
