"""The nonlinear mast with a discrete sway controller in the loop.

A scenario (:mod:`mastsway.scenarios`) runs as usual up to its last dynamic
step (the raise, the statics); that step -- the motion and the sway after it
-- is run sample by sample at the controller's rate f_s = 1/T:

1. at t_k the controller's output u_k = C x_k passes the limits
   (:func:`limit_correction`: sampled jerk, acceleration, travel); the applied
   correction u_k is held over [t_k, t_k + T) (zero-order hold): the reach
   carriage follows x_cmd(t) + p(t), p the exact double integral of the held
   corrections (piecewise quadratic, C1: no impulse);
2. the sensor reads y_k at t_k (with a_k in effect, so an accelerometer sees
   it), plus white noise of the sensor's density (a seeded generator), and
   delivers it ``delay_samples`` samples later;
3. x_{k+1} = A x_k + B [y_delayed, a_cmd,k, u_k]: the observer is fed the
   *applied* correction (anti-windup);
4. the mast is integrated over [t_k, t_k + T) by mastsway's own integrator
   (:meth:`Simulation.dynamic`), cut at every break of the prescribed motions,
   each stretch with the polynomial piece it lies in (as
   :class:`mastsway.export.driven.DrivenRun` does), the step size carried on.

Without a controller (``controller=None``) the same loop runs with u = 0: the
open loop through the same sampling, which a zero-gain controller reproduces to
the last digit.  The metrics are those of the scenario
(:func:`mastsway.scenarios.metrics.sway_metrics`), over the command's motion
window.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from mastsway.control.controller_file import ControllerFile, SchedulePoint
from mastsway.control.plant import Limits, Sensor
from mastsway.errors import MastswayInputError
from mastsway.model.system import MM
from mastsway.physics import kernel as K
from mastsway.physics.profiles import NCOEF, Profile
from mastsway.scenarios.metrics import DEFAULT_BAND
from mastsway.scenarios.motions import Motions
from mastsway.scenarios.results import ScenarioResult
from mastsway.simulation.simulate import Simulation

#: s: the time step of the accelerometer's second difference along the trajectory
ACCEL_STEP = 1e-3


@dataclass
class Actuator:
    """The correction over the closed-loop step: time (N+1,) s script time of the samples; u (N,)
    applied correction mm/s^2 on [t_k, t_k+1); position, velocity (N+1,) mm, mm/s at the samples;
    y (N,) the sensor's noisy samples (its unit); u_raw (N,) the controller's output before the limits."""

    time: np.ndarray
    u: np.ndarray
    u_raw: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    y: np.ndarray

    @property
    def sample_time(self) -> float:
        return float(self.time[1] - self.time[0]) if self.time.size > 1 else 0.0

    @property
    def jerk(self) -> np.ndarray:
        """(N,) sampled jerk (u_k - u_k-1) / T, mm/s^3 (u_-1 = 0)."""
        return np.diff(np.concatenate([[0.0], self.u])) / self.sample_time

    def travel(self) -> float:
        """Largest |p(t)| over the run, mm (the extremum inside a sample interval included)."""
        T, p, v, u = self.sample_time, self.position[:-1], self.velocity[:-1], self.u
        peak = float(np.abs(self.position).max())
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = np.where(u != 0, -v / u, -1.0)
        inside = (tau > 0) & (tau < T)
        if inside.any():
            ti = tau[inside]
            peak = max(peak, float(np.abs(p[inside] + v[inside] * ti + 0.5 * u[inside] * ti * ti).max()))
        return peak

    def summary(self) -> dict:
        """peak_acceleration mm/s^2, peak_jerk mm/s^3, travel mm, final_position_error mm."""
        return {"peak_acceleration": float(np.abs(self.u).max(initial=0.0)),
                "peak_jerk": float(np.abs(self.jerk).max(initial=0.0)),
                "travel": self.travel(), "final_position_error": float(abs(self.position[-1]))}


@dataclass
class LoopRun:
    """A scenario run with (or without) the controller: ``result`` the scenario's result
    (sway, metrics over the command's window), ``actuator`` the correction."""

    result: ScenarioResult
    actuator: Actuator
    controlled: bool

    def summary(self) -> dict:
        """markers -> name -> peak, residual (mm), settling_time (s after the motion, None if never);
        actuator (:meth:`Actuator.summary`)."""
        return {"markers": {m: {"peak": abs(v.peak_deflection), "residual": v.residual_amplitude,
                                "settling_time": v.settling_time} for m, v in self.result.metrics.items()},
                "actuator": self.actuator.summary()}


def stopping_distance(v: float, u: float, limits: Limits) -> float:
    """How far (mm) the carriage still travels in the direction of v >= 0 (mm/s) when it brakes
    at once from acceleration u (mm/s^2): the acceleration ramps down at the jerk limit to
    -accel, then holds, until v = 0 (the jerk-limited stop, continuous time)."""
    A, J = limits.accel, limits.jerk
    if v <= 0.0 and u <= 0.0:
        return 0.0
    t1 = max(u + A, 0.0) / J                       # time of the ramp from u to -A
    # v(t) = v + u t - J t^2 / 2 on the ramp: does it reach 0 there?
    disc = u * u + 2.0 * J * v
    t0 = (u + np.sqrt(disc)) / J if disc >= 0 else np.inf
    if t0 <= t1:
        return float(max(v * t0 + 0.5 * u * t0 * t0 - J * t0 ** 3 / 6.0, 0.0))
    d1 = v * t1 + 0.5 * u * t1 * t1 - J * t1 ** 3 / 6.0
    v1 = v + u * t1 - 0.5 * J * t1 * t1
    return float(max(d1 + v1 * v1 / (2.0 * A), 0.0))


def limit_correction(u: float, u_prev: float, p: float, v: float, T: float, limits: Limits) -> float:
    """The correction applied over the next sample: ``u`` (mm/s^2) within the sampled jerk
    (|u - u_prev| <= jerk T) and the acceleration limit, then, inside that box, the largest
    (smallest) u after which the carriage can still stop within the travel limit: the position
    after the sample plus the jerk-limited stopping distance (:func:`stopping_distance`) plus
    |v| T (the hold's lag behind a continuous ramp) stays within +-travel.  Where no u in the
    box keeps that, the box's end nearest to it (the drive's acceleration and jerk limits win)."""
    lo = max(-limits.accel, u_prev - limits.jerk * T)
    hi = min(limits.accel, u_prev + limits.jerk * T)

    def reach(w: float, sign: float) -> float:       # how far towards +-travel the carriage can get
        p1, v1 = p + v * T + 0.5 * w * T * T, v + w * T
        return sign * p1 + stopping_distance(sign * v1, sign * w, limits) + abs(v1) * T

    def bound(sign: float) -> float:               # the extreme u (towards sign) that keeps reach <= travel
        near, far = (lo, hi) if sign > 0 else (hi, lo)
        if reach(near, sign) > limits.travel:
            return near
        if reach(far, sign) <= limits.travel:
            return far
        for _ in range(40):
            mid = 0.5 * (near + far)
            near, far = (mid, far) if reach(mid, sign) <= limits.travel else (near, mid)
        return near

    up, down = bound(1.0), bound(-1.0)
    if down > up:                                  # both ends threatened: no braking room either way
        return 0.5 * (up + down)
    return float(min(max(u, lo, down), hi, up))


class _Loop:
    """Stepping state of the closed loop (module doc)."""

    def __init__(self, bound, parameters, point: SchedulePoint | None, sensor: Sensor, limits: Limits,
                 T: float, delay: int, seed: int | None, noise: bool, rtol):
        self.bound, self.parameters, self.point = bound, parameters, point
        self.sensor, self.limits, self.T, self.delay = sensor, limits, T, delay
        self.rng = np.random.default_rng(seed)
        self.noise_std = sensor.noise_std(1.0 / T) if noise else 0.0
        self.rtol = rtol
        self.par = parameters.si()
        self.x = np.zeros(point.A.shape[0]) if point is not None else None

    def local(self, a: float, b: float, p: float, v: float, u: float):
        """The system on [a, b] with every profile's piece there (valid from before a, past b)
        and the correction (p mm, v mm/s at a, u mm/s^2) added to base x."""
        margin = 2.0 * ACCEL_STEP
        out = []
        for row, prof in enumerate(self.bound.profiles):
            coefs = prof.taylor_at(a - margin, 0.5 * (a + b)).copy()
            if row == K.MOT_BASE_X:
                # p + v (t - a) + u/2 (t - a)^2 in powers of (t - a + margin)
                corr = np.array([0.5 * u, v - u * margin, p - v * margin + 0.5 * u * margin * margin])
                coefs[-3:] += corr * MM
            out.append(Profile(np.array([a - margin, b + max(b - a, 1e-3)]), coefs[:, None]))
        return self.bound.with_profiles(out)

    def measure(self, system, t: float, y: np.ndarray, sw: np.ndarray, start) -> float:
        """The sensor at t (state y, SI) as a deviation from its reading at rest at ``start``."""
        n = system.ndof
        q, qd = y[:n], y[n:]
        s = self.sensor
        if s.kind == "angle":
            j = system.joint_names.index(s.location)
            return float(q[j] - start[j])
        if s.kind == "deflection":
            row = system.markers[s.location]
            pos, _, _, org, _ = K.output_series(np.array([t]), y[None], sw[None], system.km, self.par)
            return float((pos[0, row, 0] - org[0, 0, 0]) / MM - start)
        M, rhs = np.empty((n, n)), np.empty(n)
        K.mass_and_forces(t, q, qd, system.km, self.par, sw, M, rhs)
        free = K.free_mask(system.km, sw)
        qdd = np.zeros(n)
        qdd[free] = np.linalg.solve(M[np.ix_(free, free)], rhs[free])
        e = ACCEL_STEP
        taus = np.array([-e, 0.0, e])
        states = np.array([np.concatenate([q + tau * qd + 0.5 * tau * tau * qdd, qd]) for tau in taus])
        pos, _, _, _, _ = K.output_series(t + taus, states, np.repeat(sw[None], 3, 0), system.km, self.par)
        x = pos[:, system.markers[s.location], 0]
        return float((x[0] - 2 * x[1] + x[2]) / (e * e) / MM)

    def rest_reading(self, system, t, y, sw):
        if self.sensor.kind == "angle":
            return y[:system.ndof].copy()
        if self.sensor.kind == "deflection":
            pos, _, _, org, _ = K.output_series(np.array([t]), y[None], sw[None], system.km, self.par)
            return float((pos[0, system.markers[self.sensor.location], 0] - org[0, 0, 0]) / MM)
        return None


def closed_loop(scenario, system, parameters, controller: ControllerFile | None = None,
                point: SchedulePoint | None = None, seed: int | None = 0, noise: bool = True,
                rtol: float | None = None, band: float = DEFAULT_BAND, sample_rate: float = 100.0,
                duration: float | None = None) -> LoopRun:
    """Run ``scenario`` on ``system`` with ``controller`` (its schedule point nearest the
    configuration, or ``point``) in the loop; ``controller=None``: the open loop sampled at
    ``sample_rate`` Hz.  ``duration``: of the last dynamic step, s (default the scenario's)."""
    motions = scenario.motions(system)
    bound = motions.bind(system)
    steps = scenario.script(system.model)
    dyn = [i for i, s in enumerate(steps) if s.kind == "dynamic"]
    if not dyn or dyn[-1] != len(steps) - 1:
        raise MastswayInputError(f"{scenario.source}: script.steps: the controller runs the last step, "
                                 f"which must be a SIMULATE/DYNAMIC")
    last = steps[-1]
    raw, t0, y, sw, h = Simulation(bound, parameters, steps[:-1], rtol).run_raw()
    if controller is not None:
        point = point or controller.at(system.height, system.load)
        sensor, limits, rate, delay = controller.sensor, controller.limits, controller.sample_rate, \
            controller.delay_samples
    else:
        from mastsway.control.plant import DEFAULT_SENSOR, parse_sensor

        sensor, limits, rate, delay, point = parse_sensor(DEFAULT_SENSOR, system), Limits(), sample_rate, 0, None
    T = 1.0 / rate
    N = max(1, int(round((duration if duration is not None else last.duration) / T)))
    loop = _Loop(bound, parameters, point, sensor, limits, T, delay, seed, noise, rtol)
    command = motions.base_x if motions.base_x is not None else Profile.constant(0.0)
    breaks = np.unique(np.concatenate([p.breaks for p in bound.profiles]))
    times = t0 + T * np.arange(N + 1)
    Y = np.empty((N + 1, y.size))
    Y[0] = y
    u_app, u_raw, ys = np.zeros(N), np.zeros(N), np.zeros(N)
    pos, vel = np.zeros(N + 1), np.zeros(N + 1)
    fifo = [0.0] * delay
    rest = loop.rest_reading(bound, t0, y, sw)
    u_prev = 0.0
    for k in range(N):
        a, b = times[k], times[k + 1]
        p, v = pos[k], vel[k]
        if point is not None:
            u_raw[k] = float(point.C[0] @ loop.x)
            u_app[k] = limit_correction(u_raw[k], u_prev, p, v, T, limits)
        u = u_app[k]
        cuts = np.concatenate([[a], breaks[(breaks > a + 1e-12) & (breaks < b - 1e-12)], [b]])
        first = loop.local(cuts[0], cuts[1], p, v, u)
        if point is not None:
            ys[k] = loop.measure(first, a, y, sw, rest) + (loop.rng.normal(0.0, loop.noise_std)
                                                           if loop.noise_std > 0 else 0.0)
            fifo.append(ys[k])
            a_cmd = float(command.evaluate([a])[2][0])
            w = np.array([fifo.pop(0), a_cmd, u])
            loop.x = point.A @ loop.x + point.B @ w
        for c0, c1 in zip(cuts[:-1], cuts[1:]):
            tau = c0 - a
            pc, vc = p + v * tau + 0.5 * u * tau * tau, v + u * tau
            system_ab = first if c0 == a else loop.local(c0, c1, pc, vc, u)
            _, Yab, (_, _, _, h) = Simulation(system_ab, parameters, [], rtol).dynamic(c0, y, sw, c1 - c0, c1 - c0, h)
            y = Yab[-1].copy()
        Y[k + 1] = y
        pos[k + 1], vel[k + 1] = p + v * T + 0.5 * u * T * T, v + u * T
        u_prev = u
    actuator = Actuator(times, u_app, u_raw, pos, vel, ys)
    raw.time.append(times)
    raw.states.append(Y)
    raw.step_index.append(np.full(times.size, len(steps) - 1))
    raw.switches.append(sw.copy())
    corr = _correction_profile(actuator)
    full = Motions(command + corr, motions.base_z, motions.base_pitch, motions.lift, motions.base_pivot)
    moved = full.bind(system)          # with or without a controller: the same post-processing
    from mastsway.simulation.results import SimulationResult

    sim = SimulationResult.from_raw(moved, parameters, raw)
    window = motions.active or (float(t0), float(t0))
    result = ScenarioResult.from_simulation(scenario.name, scenario.constants(system), full, sim, band, window)
    return LoopRun(result, actuator, point is not None)


def _correction_profile(act: Actuator) -> Profile:
    """The correction p(t), mm: zero before the first sample, quadratic pieces after (exact)."""
    t = act.time
    coefs = np.zeros((NCOEF, t.size))
    coefs[-3, 1:] = 0.5 * act.u
    coefs[-2, 1:] = act.velocity[:-1]
    coefs[-1, 1:] = act.position[:-1]
    return Profile(np.concatenate([[t[0] - 1.0], t]), coefs)


#: s: the open loop of a comparison runs its last step at least this long (lightly damped
#: masts ring for a minute: the settling time must be seen, not cut off)
OPEN_LOOP_DURATION = 120.0


def with_last_step(scenario, duration: float):
    """``scenario`` with its last step (a SIMULATE/DYNAMIC) lasting ``duration`` s, same DTOUT."""
    if hasattr(type(scenario), "with_last_step"):          # a wrapped scenario (a shaped command)
        return scenario.with_last_step(duration)
    steps = list(scenario.steps)
    dtout = [kv.split("=", 1)[1].strip() for kv in str(steps[-1]).split(",")[1:]
             if kv.strip().upper().startswith("DTOUT")]
    steps[-1] = f"SIMULATE/DYNAMIC, DURATION={duration:.12g}, DTOUT={dtout[0] if dtout else '0.016666667'}"
    return replace(scenario, steps=steps)


def open_loop(scenario, system, parameters, rtol=None, band: float = DEFAULT_BAND,
              duration: float = OPEN_LOOP_DURATION) -> LoopRun:
    """The scenario as ``mastsway simulate --scenario`` runs it (no controller), its last step at
    least ``duration`` s; the correction is zero."""
    from mastsway.scenarios.run import run_scenario

    last = scenario.script(system.model)[-1]
    longer = with_last_step(scenario, max(duration, last.duration)) if last.kind == "dynamic" else scenario
    res = run_scenario(longer, system, parameters, rtol, band)
    t = res.time[-2:]
    return LoopRun(res, Actuator(t, np.zeros(1), np.zeros(1), np.zeros(2), np.zeros(2), np.zeros(1)), False)


def compare(scenario, system, parameters, controller: ControllerFile, seed: int | None = 0, rtol=None,
            band: float = DEFAULT_BAND, open_duration: float = OPEN_LOOP_DURATION) -> dict:
    """{"open_loop": ..., "closed_loop": ...} (:meth:`LoopRun.summary`) and the runs themselves."""
    ol = open_loop(scenario, system, parameters, rtol, band, open_duration)
    cl = closed_loop(scenario, system, parameters, controller, seed=seed, rtol=rtol, band=band)
    return {"open_loop": ol, "closed_loop": cl}
