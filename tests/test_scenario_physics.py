"""Sway in operation against what must hold (issue 11): needs the base-motion kernel.

* a slowly applied constant base acceleration a gives the static deflection
  under gravity tilted by atan(a/g) with |g| rescaled;
* a constant small base pitch gives the static deflection under gravity
  rotated by the pitch;
* with damping and clearance off, the work of the base equals the change of
  the mast's (absolute) mechanical energy;
* a lift trapezoid reaches its height at its speed limit with the chains taut;
* every library scenario runs for every built-in mast at its highest height
  and rated load with finite metrics, one sway frequency, and the signs the
  motion gives (first swing against the acceleration, floor pitch tilting back).
"""
import math

import numpy as np
import pytest
from scipy.integrate import simpson

from mastsway.model.library import mast_names
from mastsway.model.loader import load_model
from mastsway.model.parameters import Parameters, resolve_parameters
from mastsway.model.system import MM, build_system
from mastsway.physics import kernel as K
from mastsway.physics.profiles import Profile
from mastsway.scenarios import library, load_scenario, run_scenario
from mastsway.scenarios.motions import Motions
from mastsway.simulation.script import parse_script
from mastsway.simulation.simulate import Simulation, _switch, initial_switches

H, M = 11000.0, 1000.0
G = 9800.0                       # mm/s^2, the model's gravity
SETUP = ["DEACTIVATE/GFORCE, pull", "SIMULATE/STATIC", "SIMULATE/DYNAMIC, DURATION=7, DTOUT=0.05",
         "DEACTIVATE/MOTION, locks", "SIMULATE/STATIC"]
T_MOVE, RAMP = 8.0, 12.0         # s: motions start 1 s after the raise and ramp over ~5 sway periods


def params():
    return resolve_parameters(load_model(), "table-7.2", H, M)


def run(system, parameters, duration, dtout=0.05, rtol=None):
    steps = parse_script(SETUP + [f"SIMULATE/DYNAMIC, DURATION={duration:g}, DTOUT={dtout:g}"], "test", system.model)
    return Simulation(system, parameters, steps, rtol).run()


def carriage_x(res, motions, window):
    """Mean x (mm, reach-carriage coordinates) of every marker and the load over the last ``window`` s."""
    sel = res.time >= res.time[-1] - window
    pts = dict(res.marker_positions) | {"load": res.body_positions["load"][:, :2]}
    return {m: float(motions.to_carriage(res.time[sel], xz[sel])[:, 0].mean()) for m, xz in pts.items()}


def static_x(gravity):
    """Marker and load x (mm) at the equilibrium of the grounded mast under ``gravity`` [x, z] mm/s^2."""
    model = load_model(None, [f"gravity.vector=[{gravity[0]!r}, 0.0, {gravity[1]!r}]"])
    res = run(build_system(model, H, M), params(), 0.05)
    pts = dict(res.marker_positions) | {"load": res.body_positions["load"][:, :2]}
    return {m: float(xz[-1, 0]) for m, xz in pts.items()}


def steady_acceleration(a, t0, ramp, t_end) -> Profile:
    """Base x (mm) whose acceleration rises as a STEP5 from 0 to a (mm/s^2) over [t0, t0 + ramp], then stays."""
    def fun(t):
        d = np.clip((t - t0) / ramp, 0.0, 1.0)
        tau = np.clip(t - t0 - ramp, 0.0, None)
        s = d ** 3 * (10 - 15 * d + 6 * d * d)
        i1 = d ** 4 * (2.5 - 3 * d + d * d)
        i2 = d ** 5 * (0.5 - 0.5 * d + d * d / 7)
        return (a * ramp ** 2 * i2 + a * ramp * i1 * tau + 0.5 * a * tau ** 2,
                a * ramp * i1 + a * tau, a * s)
    return Profile.from_function(fun, [0.0, t0, t0 + ramp, t_end])


@pytest.fixture(scope="module")
def reference_x():
    """Marker and load x (mm) at the equilibrium with the base at rest."""
    return static_x((0.0, -G))


def test_quasi_static_base_acceleration_equals_tilted_and_rescaled_gravity(reference_x):
    a = 600.0                                                    # mm/s^2, the truck accelerates forward
    duration = T_MOVE - 7.0 + RAMP + 9.0
    motions = Motions(base_x=steady_acceleration(a, T_MOVE, RAMP, 7.0 + duration))
    res = run(build_system(load_model(), H, M).with_motions(**motions.kwargs()), params(), duration)
    got = carriage_x(res, motions, 2.0 / 0.47)                   # two sway periods
    want = static_x((-a, -G))                                    # |g'| = sqrt(g^2 + a^2), tilted by atan(a/g)
    for m in want:
        d_dyn, d_static = got[m] - reference_x[m], want[m] - reference_x[m]
        assert d_static < -5.0                                   # the mast leans back, away from the load
        assert d_dyn == pytest.approx(d_static, rel=5e-3), m


def test_constant_small_pitch_equals_rotated_gravity(reference_x):
    phi = 0.01                                                   # rad, tilting forward
    duration = T_MOVE - 7.0 + RAMP + 9.0
    motions = Motions(base_pitch=Profile.step5(T_MOVE, 0.0, T_MOVE + RAMP, phi), base_pivot=(-200.0, 0.0))
    res = run(build_system(load_model(), H, M).with_motions(**motions.kwargs()), params(), duration)
    got = carriage_x(res, motions, 2.0 / 0.47)
    want = static_x((G * math.sin(phi), -G * math.cos(phi)))    # gravity as seen from the pitched carriage
    for m in want:
        d_dyn, d_static = got[m] - reference_x[m], want[m] - reference_x[m]
        assert d_static > 1.0                                    # tilted forward, it leans forward
        assert d_dyn == pytest.approx(d_static, rel=5e-3), m


def test_base_work_equals_the_change_of_mechanical_energy():
    """Damping and clearance off, pull off: W_base = E(t) - E(t0), E absolute (relative error < 1e-6)."""
    model = load_model(None, ["clearance.alpha=0"])
    p = resolve_parameters(model, "table-7.2", H, M)
    undamped = Parameters(p.kappa, tuple(0.0 for _ in p.c))
    motions = Motions(base_x=Profile.step5(T_MOVE, 0.0, T_MOVE + 1.5, 400.0),
                      base_z=Profile.step5(T_MOVE + 0.5, 0.0, T_MOVE + 2.0, 60.0),
                      base_pitch=Profile.step5(T_MOVE, 0.0, T_MOVE + 1.0, 0.004), base_pivot=(300.0, 0.0))
    system = build_system(model, H, M).with_motions(**motions.kwargs())
    steps = parse_script(SETUP, "test", model)
    sim = Simulation(system, undamped, steps, rtol=1e-10)
    start = sim.run().statics[-1]
    sw = initial_switches(system)
    for step in steps:
        if step.kind in ("activate", "deactivate"):
            _switch(system, sw, step)
    y0 = np.concatenate([start.q, np.zeros_like(start.q)])
    t, Y, _ = sim.dynamic(start.time, y0, sw, T_MOVE + 3.0 - start.time, 5e-4)
    par = undamped.si()
    energy = np.array([K.energy(ti, yi, system.km, par, sw) for ti, yi in zip(t, Y)])
    power = np.empty(t.size)
    _, vx, _ = motions.base_x.evaluate(t)
    _, vz, _ = motions.base_z.evaluate(t)
    _, w, _ = motions.base_pitch.evaluate(t)
    for i, (ti, yi) in enumerate(zip(t, Y)):
        fx, fz, my = K.base_reaction(ti, yi, system.km, par, sw)
        power[i] = fx * vx[i] * MM + fz * vz[i] * MM + my * w[i]
    scale = np.abs(energy - energy[0]).max()
    assert scale > 500.0                                          # J: the base lifts the mast by 60 mm
    for k in (t.size // 3, 2 * t.size // 3 + 1, t.size):           # during and after the motion
        k -= 1 - k % 2                                            # an odd number of samples for Simpson
        work = simpson(power[:k], x=t[:k])
        assert abs(work - (energy[k - 1] - energy[0])) < 1e-6 * scale


@pytest.mark.parametrize("h0, target", [(9000.0, 10500.0), (1000.0, 3000.0),
                                        (4000.0, 2000.0)])
def test_lift_trapezoid_reaches_the_height_at_the_speed_limit_with_chains_taut(h0, target):
    """Extension (main stroke), free lift, and lowering across the free-lift height h_f = 3400 mm
    (the hand-over's strict bounds: tests/test_lift_handover.py)."""
    speed, accel = 500.0, 1000.0
    lift = Profile.trapezoid(T_MOVE, target - h0, speed, accel)
    system = build_system(load_model(), h0, M)
    motions = Motions(lift=lift)
    res = run(system.with_motions(**motions.kwargs()), params(), 8.0, dtout=1 / 60)
    t = res.time
    load_z = motions.to_carriage(t, res.body_positions["load"][:, :2])[:, 1]
    i0 = np.searchsorted(t, T_MOVE) - 1
    # mm; within the chains' elastic stretch (below h_f the main chains pick up the inner guide:
    # ~4 kN each over ~4 m of EA = 2e7 N is ~1 mm per chain, doubled by the pulleys)
    assert load_z[-1] - load_z[i0] == pytest.approx(target - h0, abs=4.0)
    cruise = (t > T_MOVE + speed / accel + 0.2) & (t < lift.t_end - speed / accel - 0.2)
    tc = t[cruise]
    mean_speed = (load_z[cruise][-1] - load_z[cruise][0]) / (tc[-1] - tc[0])
    assert abs(mean_speed) == pytest.approx(speed, rel=1e-2)
    # every chain that carries load before the lift stays taut during and after it (above free
    # lift the thesis geometry leaves the main chains slack: the stage strokes are prescribed)
    taut = {c: v for c, v in res.chain_tensions.items() if v[i0] > 100.0}
    assert "free_lift" in taut
    for name, tension in taut.items():
        assert tension[i0:].min() > 0.3 * tension[i0], name                   # N


@pytest.mark.parametrize("mast", mast_names())
@pytest.mark.parametrize("name", sorted(library()))
def test_every_library_scenario_runs_for_every_mast_at_its_highest_height_and_rated_load(mast, name):
    """h_max and the load its capacity chart allows there (the rated load derated, docs/catalogue.md),
    the mast's default parameters; lift-stop cannot rise from h_max, so it starts `rise` lower
    (the highest height it can run at)."""
    from mastsway.model.catalogue import allowed_load

    model = load_model(f"mast:{mast}")
    h_max = model.data["lift"]["h_max"]
    rated = allowed_load(model.data["capacity"]["chart"], h_max)
    assert rated < model.data["mast"]["rated_load"]
    scenario = load_scenario(name)
    height = h_max - (scenario.constants(build_system(model, h_max, rated))["rise"] if name == "lift-stop" else 0.0)
    system = build_system(model, height, rated)
    res = run_scenario(scenario, system, resolve_parameters(model, None, height, rated))
    assert set(res.metrics) == {*model.data["markers"], "load"}
    for m, v in res.metrics.items():
        assert math.isfinite(v.peak_deflection) and abs(v.peak_deflection) > 0.0, (name, m)
        assert v.residual_amplitude is not None and math.isfinite(v.residual_amplitude), (name, m)
        assert v.oscillation == (v.frequency is not None) == (v.damping_ratio is not None)
        if v.oscillation:
            assert 0.05 < v.frequency < 20.0 and 0.0 <= v.damping_ratio < 1.0
        # the floor frame differs only where the chassis pitches; a pitch back tilts it back
        if name in ("floor-slope", "floor-step"):
            assert v.peak_floor <= v.peak_deflection + 1e-9, (name, m)
        else:
            assert v.peak_floor == pytest.approx(v.peak_deflection, abs=1e-9), (name, m)
    assert np.isfinite(res.trace_table()[1]).all()
    # one sway mode: every oscillating channel at the same frequency
    freqs = [v.frequency for v in res.metrics.values() if v.oscillation]
    assert freqs and max(freqs) < 1.02 * min(freqs), (name, freqs)
    # signs (measured on every mast): the load's first swing lags the base's acceleration
    load = res.metrics["load"]
    t, d = res.time, res.deflection["load"]
    early = d[(t > res.window[0]) & (t < res.window[0] + 0.6)]
    first = float(early[np.argmax(np.abs(early))]) if early.size else 0.0
    want = {"reach-out": -1, "reach-in": +1, "brake": +1}.get(name)
    if want is not None:
        assert want * first > 1.0, (name, first)                  # mm, not noise
    if name in ("sway-test", "brake", "lift-stop"):               # pulled forward / braking / more g
        assert load.peak_deflection > 0.0
    if name == "lower-stop":                                      # less g: the forward lean eases
        assert load.peak_deflection < 0.0
    if name in ("floor-slope", "floor-step"):                     # front axle up: tilted back
        assert load.peak_floor < 0.0
