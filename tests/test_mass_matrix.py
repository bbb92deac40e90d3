"""The assembled mass matrix against an independent assembly from the bodies (issue: halving
every body's rotational inertia passed every other test).

The kernel assembles M = sum_b m_b J_b^T J_b + I_b w_b^T w_b from its propagated partial
velocities.  Here the same sum is built from the model file's masses, centres and inertias
(kg, mm, kg mm^2, converted here) and from finite-difference Jacobians of each body's centre
position and angle, both read off the kernel's *position* kinematics only (two material points
per body: its centre and a point 1 m along its initial x axis).
"""
import numpy as np
import pytest

from conftest import mast
from mastsway.physics import kernel as K
from mastsway.simulation.simulate import initial_switches

MM = 1e-3          # m per mm, stated here rather than imported
STEP = 1e-6        # rad or m, central differences


def file_bodies(system):
    """(mass kg, centre [x, z] m, inertia kg m^2) of every moving body, from the model file."""
    out = []
    for name, body in system.model.data["bodies"].items():
        if body.get("grounded"):
            continue
        mass = system.load if name == "load" else body["mass"]
        inertia = body["inertia_y_per_kg"] * mass if "inertia_y_per_kg" in body else body["inertia_y"]
        out.append((float(mass), body["cm"][0] * MM, body["cm"][2] * MM, inertia * MM * MM))
    return sorted(out)


def n_coordinates(system) -> int:
    return system.atol.size // 2


def body_poses(system, q, slides):
    """(n_bodies, 3) [x m, z m, angle rad] of each kernel body's centre from two material points."""
    km = system.km
    nb = km.b_frame.size
    xyz = np.zeros((2 * nb, 3))
    xyz[0::2, 0], xyz[0::2, 2] = km.b_cm[:, 0], km.b_cm[:, 1]
    xyz[1::2, 0], xyz[1::2, 2] = km.b_cm[:, 0] + 1.0, km.b_cm[:, 1]
    probe = km._replace(p_frame=np.repeat(km.b_frame, 2), p_xyz=xyz)
    pos = K.point_positions(q, slides, probe)
    centre, along = pos[0::2], pos[1::2] - pos[0::2]
    # a body turned by phi (positive: tilting forward, about +y) carries its x axis to (cos, -sin)
    return np.column_stack([centre, np.arctan2(-along[:, 1], along[:, 0])])


def independent_mass_matrix(system, q, slides, bodies):
    n = q.size
    jac = np.empty((n,) + body_poses(system, q, slides).shape)
    for k in range(n):
        dq = np.zeros(n)
        dq[k] = STEP
        jac[k] = (body_poses(system, q + dq, slides) - body_poses(system, q - dq, slides)) / (2 * STEP)
    M = np.zeros((n, n))
    for b, (mass, inertia) in enumerate(bodies):
        jx, jz, jphi = jac[:, b, 0], jac[:, b, 1], jac[:, b, 2]
        M += mass * (np.outer(jx, jx) + np.outer(jz, jz)) + inertia * np.outer(jphi, jphi)
    return M


def test_kernel_bodies_are_the_model_files_bodies():
    """Masses, centres and inertias reach the kernel in SI, none dropped or scaled."""
    for load, params in ((0.0, "table-6.1"), (1000.0, "table-7.2")):
        system, _ = mast(load=load, params=params)
        km = system.km
        kernel = sorted(zip(km.b_mass.tolist(), km.b_cm[:, 0].tolist(), km.b_cm[:, 1].tolist(),
                            km.b_inertia.tolist()))
        assert np.allclose(kernel, file_bodies(system), rtol=1e-12, atol=0.0)


@pytest.mark.parametrize("height, load, t", [(11000.0, 1000.0, 4.9), (11000.0, 1000.0, 8.0),
                                             (7000.0, 500.0, 1.7)])
def test_mass_matrix_equals_the_sum_over_bodies(height, load, t, rng):
    system, parameters = mast(height=height, load=load)
    km = system.km
    n = n_coordinates(system)
    sw = initial_switches(system)
    sw[:4] = 0.0
    slides = K.motion_values(t, km, sw)
    q = rng.normal(0.0, 0.02, n)
    q[-1] = 2 * system.strokes.x_f * MM + 0.01       # s4: the forks near where the free lift puts them
    M, rhs = np.empty((n, n)), np.empty(n)
    K.mass_and_forces(t, q, np.zeros(n), km, parameters.si(), sw, M, rhs)
    bodies = [(m, i) for m, i in zip(km.b_mass, km.b_inertia)]
    expected = independent_mass_matrix(system, q, slides, bodies)
    np.testing.assert_allclose(M, expected, rtol=1e-6, atol=1e-7 * np.abs(expected).max())
    # the rotational inertias matter here: without them the sum misses by more than 1 %
    no_inertia = independent_mass_matrix(system, q, slides, [(m, 0.0) for m, _ in bodies])
    assert np.abs(M - no_inertia).max() > 0.01 * np.abs(M).max()
