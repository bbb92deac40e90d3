"""Scenario metrics relative to the floor, the brake dive's pivot, and peaks of negative swings (issue 27).

The reach carriage's frame takes the chassis' pitch out; rack clearance needs the load
relative to the floor (global x less the base's travel, pitch kept).  On the FM2 floor slope
at 11 m / 1000 kg the load's peak is 30.8 mm in the carriage's frame and -47.5 mm relative
to the floor (the slope tilts the truck back by up to 2.2e-3 rad).
"""
import numpy as np
import pytest

from mastsway.model.loader import load_model
from mastsway.model.parameters import resolve_parameters
from mastsway.model.system import MM, build_system
from mastsway.physics import kernel as K
from mastsway.scenarios import load_scenario, run_scenario
from mastsway.scenarios.metrics import sway_metrics
from mastsway.scenarios.results import peak_summary
from mastsway.simulation.simulate import initial_switches

H, M = 11000.0, 1000.0


@pytest.fixture(scope="module")
def floor_slope():
    model = load_model()
    return run_scenario(load_scenario("floor-slope"), build_system(model, H, M),
                        resolve_parameters(model, "table-7.2", H, M))


def test_floor_slope_reports_the_load_relative_to_the_floor(floor_slope):
    res = floor_slope
    t = res.time
    bx, _, phi = res.motions.base_pose(t)
    px, pz = res.motions.base_pivot
    assert np.abs(phi).max() > 2e-3 and np.all(phi <= 1e-15)          # front axle up first: tilts back
    i0 = res.reference_index
    for m, rel in res.relative.items():
        # the floor trace is the carriage-frame point turned by the pitch about the pivot
        x = px + np.cos(phi) * (rel[:, 0] - px) + np.sin(phi) * (rel[:, 1] - pz)
        assert np.abs(res.floor_deflection[m] - (x - x[i0])).max() < 1e-9, m
        glob = res.absolute[m][:, 0] - bx
        assert np.abs(res.floor_deflection[m] - (glob - glob[i0])).max() < 1e-9, m
        v = res.metrics[m]
        during = t >= res.window[0] - 1e-9
        k = int(np.argmax(np.abs(np.where(during, res.floor_deflection[m], 0.0))))
        assert v.peak_floor == res.floor_deflection[m][k] and v.peak_floor_time == t[k]
        # level again after the slope: the two frames agree, so do the residuals
        assert v.residual_floor == pytest.approx(v.residual_amplitude, rel=1e-9)
    load = res.metrics["load"]
    assert load.peak_deflection == pytest.approx(30.8, abs=0.5)
    assert load.peak_floor == pytest.approx(-47.5, abs=0.5)             # tilted back with the truck
    assert res.summary()["metrics"]["load"]["peak_floor"] == load.peak_floor
    text = peak_summary(res.metrics)
    assert "peak floor [mm]" in text.splitlines()[0] and f"{load.peak_floor:.2f}" in text


def test_floor_equals_carriage_without_pitch():
    """Reach out (base x only): the floor trace is the carriage trace (the travel taken out)."""
    model = load_model()
    res = run_scenario(load_scenario("reach-out").with_settings(["travel=100"]), build_system(model, 7000.0, 500.0),
                       resolve_parameters(model, "table-7.2", 7000.0, 500.0))
    for m, d in res.deflection.items():
        assert np.abs(res.floor_deflection[m] - d).max() < 1e-9
        assert res.metrics[m].peak_floor == pytest.approx(res.metrics[m].peak_deflection, abs=1e-9)
    assert abs(res.metrics["load"].peak_deflection) > 5.0


def test_brake_dive_pitches_about_the_front_wheel_contact():
    """The brake scenario's pivot is [front_axle_x, contact_z] (default [1300, 0] mm), and the
    kernel turns every point of the reach carriage's frame tree about it: a point p0 of the
    mast (joints at 0) is at pivot + (x, z) + R(pitch) (p0 - pivot)."""
    model = load_model()
    system = build_system(model, H, M)
    scenario = load_scenario("brake").with_settings(["dive=0.004"])
    motions = scenario.motions(system)
    assert motions.base_pivot == (1300.0, 0.0)
    assert load_scenario("brake").with_settings(["front_axle_x=1450"]).motions(system).base_pivot == (1450.0, 0.0)
    bound = motions.bind(system)
    assert bound.km.f_loc[0] == pytest.approx(np.array([1300.0, 0.0]) * MM)
    sw = initial_switches(bound)
    t = 8.0 + 0.5                                 # braking, the dive fully ramped in
    bx, bz, phi = motions.base_pose([t])
    assert phi[0] == pytest.approx(0.004)
    pos = K.point_positions(np.zeros(bound.ndof), K.motion_values(t, bound.km, sw), bound.km) / MM
    p0 = bound.km.p_xyz[:, [0, 2]] / MM
    d = p0 - np.array([1300.0, 0.0])
    c, s = np.cos(phi[0]), np.sin(phi[0])
    want = np.column_stack([1300.0 + bx[0] + c * d[:, 0] + s * d[:, 1], bz[0] - s * d[:, 0] + c * d[:, 1]])
    # the mast frame's points (frame 1, on j1 at theta1 = 0, no slide) exactly; the stages'
    # points also carry the raise's strokes
    assert bound.km.f_parent[1] == 0 and bound.km.f_psrc[1] == 0 and bound.km.f_csrc[1] == 0
    on_carriage = bound.km.p_frame == 1
    assert on_carriage.sum() >= 2
    assert np.abs(pos[on_carriage] - want[on_carriage]).max() < 1e-9
    # the top of the mast moves forward by ~pitch * height (the contact point stays put)
    top = int(np.argmax(pos[:, 1]))
    assert pos[top, 0] - bx[0] - p0[top, 0] == pytest.approx(0.004 * pos[top, 1], rel=0.05)


def test_metrics_of_a_trace_whose_first_swing_is_negative():
    """A pull backwards: the peak is the signed most negative value, rest and residual as for a
    positive swing (mirror of test_metrics_of_a_damped_residual_sway), and a later, smaller
    positive swing does not replace it."""
    t = np.arange(0.0, 30.0, 1 / 60)
    t_end = 10.0
    tau = np.clip(t - t_end, 0.0, None)
    f, zeta = 0.8, 0.03
    wn = 2 * np.pi * f / np.sqrt(1 - zeta ** 2)
    x = np.where(t < t_end, -60.0 * t / t_end, -20.0 - 40.0 * np.exp(-zeta * wn * tau) * np.cos(2 * np.pi * f * tau))
    m = sway_metrics("load", t, x, 5.0, t_end, band=10.0)
    assert m.peak_deflection == pytest.approx(-60.0, abs=0.1) and m.peak_time == pytest.approx(t_end, abs=0.02)
    assert m.rest_value == pytest.approx(-20.0, abs=0.01)
    assert m.residual_amplitude == pytest.approx(40.0, abs=0.05)
    assert m.oscillation and m.frequency == pytest.approx(f, rel=1e-3)
    mirror = sway_metrics("load", t, -x, 5.0, t_end, band=10.0)
    assert mirror.peak_deflection == pytest.approx(-m.peak_deflection, abs=1e-12)
    assert mirror.residual_amplitude == pytest.approx(m.residual_amplitude, rel=1e-6)
    assert mirror.settling_time == pytest.approx(m.settling_time, abs=1e-9)
    # a first swing to -30 mm, then +20 mm: the peak is -30 (largest |x|, signed)
    y = np.where(t < 12.0, -30.0 * np.sin(np.pi * np.clip(t - 10.0, 0, None) / 2.0), 0.0)
    y = y + np.where((t > 12.0) & (t < 14.0), 20.0 * np.sin(np.pi * (t - 12.0) / 2.0), 0.0)
    p = sway_metrics("load", t, y, 9.0, 10.0)
    assert p.peak_deflection == pytest.approx(-30.0, abs=1e-3) and p.peak_time == pytest.approx(11.0, abs=0.02)
    assert p.residual_amplitude == pytest.approx(np.abs(y[t >= 10.0 - 1e-9] - p.rest_value).max(), abs=1e-12)
    assert p.residual_amplitude > 29.0 and abs(p.rest_value) < 1.0
