"""Physics of the generic frame tree against hand-derived models, and of every built-in mast.

* A one-stage mast (the mast frame on j1; stage and carriage made rigid and
  weightless) is a compound pendulum standing on a torsion spring:
  f = sqrt((kappa - m g l) / I_pivot) / 2 pi.
* A two-stage mast at its lowest height is an inverted double pendulum whose
  2x2 M and K are written out here from the bodies' numbers.
* Every built-in mast: energy is conserved in free sway with damping and
  clearance off; the first mode of ``modes`` is the frequency of a small free
  oscillation; while the stages extend the stage chains keep their length,
  the pivots stay midway between the rollers and the fork height follows the
  lift scheme.
"""
import math

import numpy as np
import pytest

from mastsway.model.library import catalogue, mast_names
from mastsway.model.lift import LiftScheme
from mastsway.model.loader import load_model
from mastsway.model.parameters import resolve_parameters
from mastsway.model.system import MM, build_system
from mastsway.physics import kernel as K
from mastsway.simulation.modes import natural_modes
from mastsway.simulation.simulate import Simulation
from mastsway.simulation.checkpoint import SwayCheckpoint

G = 9800.0          # mm/s^2
TINY = 1e-6         # kg: the weightless bodies
FORKS, FORKS_I = 100.0, 1.0e6    # kg, kg mm^2: the carriage, held by its (stiff) chain
RIGID = 1e16        # N mm/rad: the rigid joints


def _tree_model(tmp_path, stage_mass: float, stage_inertia: float, kappa: list[float]):
    """Ground, mast frame on j1, one stage on j2 (at x_m = 0), the carriage on j3.

    The carriage chain is anchored on the stage itself, so its tension is internal to the
    stage-carriage pair and adds no geometric stiffness between the stages (a Tele chain
    anchored on the mast frame would: the hand models below leave that out)."""
    text = f"""
[mast]
name = "test-tree"
type = "duplex-tele"
default_parameters = "table_6_1"
[units]
length = "mm"
mass = "kg"
force = "N"
time = "s"
[gravity]
vector = [0.0, 0.0, -{G}]
[bodies.reach_carriage]
mass = 100.0
cm = [0.0, 0.0, 0.0]
grounded = true
[bodies.mast_frame]
mass = 500.0
cm = [0.0, 0.0, 2500.0]
inertia_y = 8.0e8
[bodies.stage]
mass = {stage_mass}
cm = [0.0, 0.0, 3500.0]
inertia_y = {stage_inertia}
[bodies.forks]
mass = {FORKS}
cm = [0.0, 0.0, 500.0]
inertia_y = {FORKS_I}
[bodies.load]
mass = 0.0
cm = [0.0, 0.0, 500.0]
inertia_y_per_kg = 1.0
attached_to = "forks"
[joints.j1]
type = "revolute"
parent = "reach_carriage"
child = "mast_frame"
location = [0.0, 0.0, 400.0]
[joints.j2]
type = "revolute_prismatic"
slide = "stage"
rollers = [4400.0, 100.0]
parent = "mast_frame"
child = "stage"
location = [0.0, 0.0, 2200.0]
[joints.j3]
type = "revolute_prismatic"
slide = "free"
parent = "stage"
child = "forks"
location = [0.0, 0.0, 400.0]
[clearance]
alpha = 0.0
penetration_full_damping_deg = 1.0
exponent = 1.0
[lift]
scheme = "tele"
h_min = 0.0
h_max = 6000.0
[chains.carriage]
EA = 2.0e7
L0 = 7699.0
segments = [[["stage", 0.0, 0.0, 400.0], ["stage", 0.0, 0.0, 4300.0]],
            [["stage", 10.0, 0.0, 4300.0], ["forks", 10.0, 0.0, 500.0]]]
[motions]
main = "STEP5(time, 3, 0, 7, x_m/2)"
locks = ["j1", "j2", "j3"]
[pull]
body = "load"
point = [0.0, 0.0, 500.0]
direction = [1.0, 0.0, 0.0]
magnitude = 0.0
profile = "STEP5(time, 7.5, 0, 10, F)"
[script]
steps = ["SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=7, DTOUT=0.01", "DEACTIVATE/MOTION, locks",
         "SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=1, DTOUT=0.01", "SIMULATE/STATIC",
         "DEACTIVATE/GFORCE, pull", "SIMULATE/DYNAMIC, DURATION=5, DTOUT=0.01"]
[markers]
mast_frame = ["mast_frame", 0.0, 0.0, 4400.0]
stage = ["stage", 0.0, 0.0, 4400.0]
[parameters.table_6_1]
kappa = {kappa}
c = [0.0, 0.0, 0.0]
[solver]
rtol = 1.0e-4
fit_rtol = 1.0e-2
fit_accuracy = 0.02
atol_angle = 1.0e-8
atol_slide = 1.0e-3
atol_rate = 1.0e-5
max_step = 0.01
static_tol = 1.0e-10
"""
    path = tmp_path / "tree.toml"
    path.write_text(text)
    model = load_model(path)
    system = build_system(model, 0.0, 0.0)
    return system, resolve_parameters(model, None, 0.0, 0.0)


def test_one_stage_mast_is_a_compound_pendulum(tmp_path):
    """The stage weightless and rigid: f = sqrt((kappa - m g l) / I) / 2 pi, I about the pivot.

    The carriage (on a stiff vertical chain, joints rigid) moves with the mast frame: it adds
    its mass at its height above the pivot."""
    kappa = 2.0e7                       # N mm/rad: about twice the gravity moment's stiffness m g l
    system, params = _tree_model(tmp_path, TINY, TINY, [kappa, RIGID, RIGID])
    m, l, i_cm = 500.0, 2500.0 - 400.0, 8.0e8      # kg, mm, kg mm^2
    lf = 500.0 - 400.0
    mgl = (m * l + FORKS * lf) * G * 1e-6                   # N m (kg * m/s^2 * m)
    inertia = (i_cm + m * l * l + FORKS_I + FORKS * lf * lf) * 1e-6
    expected = math.sqrt((kappa * 1e-3 - mgl) / inertia) / (2 * math.pi)
    f = natural_modes(system, params).frequencies[0]
    assert f == pytest.approx(expected, rel=1e-3)
    # and gravity matters here: without the m g l term the frequency would be ~40 % higher
    assert abs(math.sqrt(kappa * 1e-3 / inertia) / (2 * math.pi) - f) > 0.05 * f


def test_two_stage_mast_modes_match_the_hand_written_matrices(tmp_path):
    """Inverted double pendulum: absolute angles phi1 = theta1, phi2 = theta1 + theta2."""
    m1, i1, m2, i2 = 500.0, 8.0e8, 300.0, 5.0e8     # kg, kg mm^2
    k1, k2 = 6.0e7, 2.0e7                           # N mm/rad: gravity is a third of the stiffness
    system, params = _tree_model(tmp_path, m2, i2, [k1, k2, RIGID])
    z1, zc1, z2, zc2 = 400.0, 2500.0, 2200.0, 3500.0   # pivots and centres, mm
    l1, a, b, bf = zc1 - z1, z2 - z1, zc2 - z2, 500.0 - z2
    mm2 = 1e-6                                       # kg mm^2 -> kg m^2
    # the stage carries the carriage (rigid joint, stiff vertical chain): body 2 = stage + carriage
    m2t, s2 = m2 + FORKS, m2 * b + FORKS * bf        # kg, first moment about the stage pivot kg mm
    i2p = i2 + m2 * b ** 2 + FORKS_I + FORKS * bf ** 2
    m_phi = np.array([[i1 + m1 * l1 ** 2 + m2t * a ** 2, a * s2],
                      [a * s2, i2p]]) * mm2
    k_phi = -np.array([[(m1 * l1 + m2t * a) * G, 0.0], [0.0, s2 * G]]) * 1e-6   # gravity, N m
    t = np.array([[1.0, 0.0], [1.0, 1.0]])           # phi = T theta
    mass = t.T @ m_phi @ t
    stiff = t.T @ k_phi @ t + np.diag([k1, k2]) * 1e-3
    lam = np.sort(np.linalg.eigvals(np.linalg.solve(mass, stiff)).real)
    expected = np.sqrt(lam) / (2 * np.pi)
    modes = natural_modes(system, params)
    assert modes.frequencies[:2] == pytest.approx(expected, rel=1e-3)
    # the mass matrix of the two angles is the hand-written one
    assert modes.mass[:2, :2] == pytest.approx(mass, rel=1e-3)


def _free_start(system, params, kick):
    test = SwayCheckpoint(system)
    pre, _ = test.equilibria(params)
    sw = test.switches
    sw[system.km.sw_pull] = 0.0
    y0 = pre.copy()
    y0[system.ndof:system.ndof + len(kick)] = kick
    return test, y0, sw


def _undamped(name):
    model = load_model(None, [], mast=name)
    sets = [f"c{i + 1}=0" for i in range(len(model.joint_names))] + ["clearance.alpha=0"] + [
        "solver.atol_angle=1e-13", "solver.atol_slide=1e-10", "solver.atol_rate=1e-12"]
    return load_model(None, sets, mast=name)


@pytest.mark.parametrize("name", mast_names())
def test_energy_conserved_in_free_sway(name):
    entry = next(e for e in catalogue() if e["name"] == name)
    model = _undamped(name)
    h, m = entry["heights"][-1], entry["rated_load"] / 2
    system = build_system(model, h, m)
    params = resolve_parameters(model, None, h, m)
    test, y0, sw = _free_start(system, params, [0.002, -0.002, 0.002])
    t_out, Y, _ = Simulation(system, params, [], rtol=1e-9).dynamic(test.t_unlock, y0, sw, 4.0, 1 / 60)
    par = params.si()
    e = np.array([K.energy(t, y, system.km, par, sw) for t, y in zip(t_out, Y)])
    kinetic = e[0] - K.energy(t_out[0], np.concatenate([y0[:system.ndof], np.zeros(system.ndof)]),
                              system.km, par, sw)
    assert np.ptp(Y[:, 0]) > 1e-4
    assert np.max(np.abs(e - e[0])) < 1e-4 * kinetic


@pytest.mark.parametrize("name", mast_names())
def test_first_mode_is_the_small_free_oscillation(name):
    entry = next(e for e in catalogue() if e["name"] == name)
    model = load_model(None, ["clearance.alpha=0"], mast=name)
    h, m = entry["heights"][-1], entry["rated_load"] / 2
    system = build_system(model, h, m).without_clearance()
    params = resolve_parameters(model, None, h, m)
    params = type(params)(params.kappa, tuple(0.0 for _ in params.c))
    modes = natural_modes(system, params)
    kick = 1e-3 * modes.shapes[0][:system.n_rot] * 2 * np.pi * modes.frequencies[0] / np.abs(
        modes.shapes[0][:system.n_rot]).max()
    test, y0, sw = _free_start(system, params, kick)
    t_out, Y, _ = Simulation(system, params, [], rtol=1e-8).dynamic(test.t_unlock, y0, sw, 12.0, 1 / 200)
    x = Y[:, 0] - Y[:, 0].mean()
    crossings = t_out[1:][(x[:-1] < 0) & (x[1:] >= 0)]
    f = (len(crossings) - 1) / (crossings[-1] - crossings[0])
    assert f == pytest.approx(modes.frequencies[0], rel=5e-3)


@pytest.mark.parametrize("name", mast_names())
def test_lift_kinematics_pivots_midway_and_stage_chains_constant(name):
    """During the locked raise: fork height of the lift scheme; stage pivots midway between the
    rollers; chains that run between stages only (not the carriage's) keep their length."""
    model = load_model(None, [], mast=name)
    lift = LiftScheme.from_data(model.data)
    system = build_system(model, lift.h_max, 0.0)
    km = system.km
    sim = Simulation(system, resolve_parameters(model, None, lift.h_max, 0.0))
    result = sim.run()
    i_end = np.searchsorted(result.time, 7.0)
    forks = result.body_positions["forks"][:, 1]
    assert forks[i_end] - forks[0] == pytest.approx(lift.h_max - lift.h_min, abs=3.0)
    # each stage rises x_m over its parent; its pivot rides half of that on the parent, so it
    # stays midway between the parent's upper and the stage's lower rollers (section 3.1)
    x_m = lift.strokes(lift.h_max).x_m * MM
    mv = K.motion_values(7.0, km, system.initial_switches())
    arrays = K.frame_arrays(km)
    zero = np.zeros(system.ndof)
    K.propagate(zero, zero, zero, mv, km, *arrays)
    origins = arrays[0]
    stages = [f for f in range(1, km.f_parent.size) if km.f_psrc[f] == K.SRC_MAIN]
    assert len(stages) == lift.stages
    for f in stages:
        p = km.f_parent[f]
        relative_rise = (origins[f, 1] - km.f_loc[f, 1]) - (origins[p, 1] - km.f_loc[p, 1])
        assert relative_rise == pytest.approx(x_m, rel=1e-12)
        assert km.f_pfac[f] * mv[K.SRC_MAIN, 0] == pytest.approx(x_m / 2, rel=1e-12)
    lengths = []
    stage_chains = [i for i, c in enumerate(system.chains) if c.startswith("main")]
    for t in np.linspace(3.0, 7.0, 5):
        mv = K.motion_values(t, km, system.initial_switches())
        pos = K.point_positions(np.zeros(system.ndof), mv, km)
        lengths.append(K.chain_lengths(pos, km)[stage_chains])
    if stage_chains:
        lengths = np.array(lengths)
        # constant to 2 mm over a 3.8 m stroke (0.05 %): the segments are not exactly vertical
        # (anchors and pulleys differ by up to 10 mm in x), so their length is not exactly linear
        # in the stroke; a wrong stroke ratio would change it by metres
        assert np.ptp(lengths, axis=0).max() < 2.0 * MM
