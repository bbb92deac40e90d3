"""Discrete LQG design of a sway controller on the sampled linear mast (python-control).

Plant, sampled with a zero-order hold at T = 1 / sample_rate (``control.c2d``,
'zoh': Phi = exp(A T), so every pole s maps to exp(s T)); the carriage
acceleration a_k is held over [t_k, t_k + T)::

    x_{k+1} = Phi x_k + Gamma a_k,      y_k = C x_k + D a_k

with a sensor delay of d = round(delay / T) samples as d extra states (a
shift register z_1..z_d: z_1,k+1 = y_k, z_i,k+1 = z_i-1,k; the controller
reads z_d), and the correction's own position p and velocity v (exact double
integrator of the correction u, the part of a the controller adds):
p_{k+1} = p_k + T v_k + T^2/2 u_k, v_{k+1} = v_k + T u_k.  a = a_cmd + u, where
a_cmd is the truck's own commanded acceleration (known to the controller).

* LQR (``control.dlqr``) on [x, z, p, v] with input u minimises
  sum x'Q x + r u^2, Bryson's rule: Q = sum over markers of (C_m' C_m) / y_ref^2
  (y_ref = ``deflection_ref`` mm), p^2 / p_ref^2 (p_ref = the travel limit
  times ``travel_share``), v^2 / v_ref^2 and r = rho / a_ref^2 (a_ref = the
  acceleration limit).
* Kalman predictor (``control.dlqe``) on [x, z]: process noise an unknown
  force at the load point (along the pull direction) of standard deviation
  ``disturbance`` N per sample (what a lift stop or the floor does that the
  model does not know; the carriage acceleration itself is known), measurement
  noise the sensor's sampled variance.

The controller (state [x_hat, z_hat, p, v]; inputs [y_k, a_cmd,k, u_k applied];
output the correction u_{k+1} before saturation) is::

    x_hat+ = (Phi - L C) x_hat + L y + (Gamma - L D)(a_cmd + u_applied)
    [p, v]+ = [[1, T], [0, 1]] [p, v] + [T^2/2, T] u_applied
    u      = -K [x_hat, p, v]

Feeding the observer the *applied* (saturated) correction is the anti-windup:
the estimate stays that of the plant that really runs.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from mastsway.control.plant import Limits, Plant, modal_plant
from mastsway.errors import MastswayInputError

INPUTS = ("y", "a_cmd", "u_applied")


@dataclass(frozen=True)
class Weights:
    """LQG tuning: deflection_ref mm, travel_share (of the travel limit), velocity_ref mm/s, rho (-),
    disturbance N (process noise std per sample of the observer); modes: how many of the lowest
    oscillating modes the design model keeps (:func:`mastsway.control.plant.modal_plant`; 0: all);
    filter_hz: corner of the second-order Butterworth low-pass on the measurement (0: none);
    washout_hz: corner of the first-order Butterworth high-pass (washout) on the measurement
    (0: none): a steady reading -- a deflection sensor's static lean at a new height -- fades
    instead of being leaned against."""

    deflection_ref: float = 30.0
    travel_share: float = 0.5
    velocity_ref: float = 200.0
    rho: float = 1.0
    disturbance: float = 50.0
    modes: int = 1
    filter_hz: float = 1.0
    washout_hz: float = 0.0

    def __post_init__(self):
        for name, value in asdict(self).items():
            if name in ("filter_hz", "washout_hz"):
                if not (math.isfinite(value) and value >= 0):
                    raise MastswayInputError(f"design.{name} = {value!r}: must be a number >= 0 Hz (0: none)")
            elif name == "modes":
                if not (isinstance(value, (int, float)) and value == int(value) and value >= 0):
                    raise MastswayInputError(f"design.modes = {value!r}: must be a whole number >= 0 (0: every mode)")
                object.__setattr__(self, "modes", int(value))
            elif not (math.isfinite(value) and value > 0):
                raise MastswayInputError(f"design.{name} = {value!r}: must be a number > 0")
        if self.filter_hz and self.washout_hz >= self.filter_hz:
            raise MastswayInputError(f"design.washout_hz = {self.washout_hz:g}: must lie below design.filter_hz "
                                     f"= {self.filter_hz:g}")


#: the design's defaults that differ by sensor kind (the rest: :class:`Weights`'s).  A deflection
#: sensor reads the sway itself, unfiltered; a slow observer (20 N) and a 0.2 Hz washout keep it
#: stable over 0-1000 kg and +-30 % on kappa and c with the 1000 kg design, and let the static lean
#: of a new fork height fade (docs/control.md, Robustness).
SENSOR_DEFAULTS = {"accel": {}, "angle": {},
                   "deflection": {"filter_hz": 0.0, "washout_hz": 0.2, "disturbance": 20.0}}


def default_weights(sensor_kind: str, **given) -> Weights:
    """:class:`Weights` with the defaults of ``sensor_kind`` (:data:`SENSOR_DEFAULTS`) and the
    ``given`` values (None: the default)."""
    values = dict(SENSOR_DEFAULTS.get(sensor_kind, {}))
    values.update({k: v for k, v in given.items() if v is not None})
    return Weights(**values)


@dataclass
class Controller:
    """A discrete controller x+ = A x + B [y, a_cmd, u_applied], u = C x + D [...] at sample_rate Hz.

    K: the LQR gain on [x, z, p, v]; L: the predictor gain on [x, z]; poles: eigenvalues of the
    sampled closed loop (state feedback and observer); plant_poles: of Phi."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    sample_rate: float
    delay_samples: int
    K: np.ndarray
    L: np.ndarray
    feedback_poles: np.ndarray
    observer_poles: np.ndarray

    @property
    def sample_time(self) -> float:
        return 1.0 / self.sample_rate

    def zero(self) -> "Controller":
        """The same controller with zero gain (its output is always 0)."""
        return Controller(self.A, self.B, np.zeros_like(self.C), np.zeros_like(self.D), self.sample_rate,
                          self.delay_samples, np.zeros_like(self.K), self.L, self.feedback_poles,
                          self.observer_poles)


def check_sample_rate(plant: Plant, sample_rate: float) -> None:
    """Refuse a rate that is no number > 0 or lies at or below the first mode's Nyquist rate (2 f_1)."""
    if not (math.isfinite(sample_rate) and sample_rate > 0):
        raise MastswayInputError(f"sample_rate = {sample_rate!r}: must be a number > 0 Hz")
    if sample_rate <= 2.0 * plant.first_mode:
        raise MastswayInputError(f"sample_rate = {sample_rate:g} Hz: at or below the first mode's Nyquist "
                                 f"rate 2 x {plant.first_mode:.3g} Hz = {2 * plant.first_mode:.3g} Hz")


def sampled(plant: Plant, sample_rate: float, delay_samples: int):
    """(Phi, [Gamma, Gamma_w], C_meas, D_meas) of the ZOH-sampled plant (inputs: carriage
    acceleration, disturbance force) with the delay register appended."""
    import control

    d = control.c2d(plant.state_space(), 1.0 / sample_rate, "zoh")
    Phi, Gam, C, D = (np.asarray(m, float) for m in (d.A, d.B, d.C, d.D))
    n = Phi.shape[0]
    if delay_samples == 0:
        return Phi, Gam, C, D
    m = n + delay_samples
    Pa = np.zeros((m, m))
    Pa[:n, :n] = Phi
    Pa[n, :n] = C[0]
    for i in range(1, delay_samples):
        Pa[n + i, n + i - 1] = 1.0
    Ga = np.zeros((m, Gam.shape[1]))
    Ga[:n] = Gam
    Ga[n] = D[0]
    Ca = np.zeros((1, m))
    Ca[0, -1] = 1.0
    return Pa, Ga, Ca, np.zeros((1, Gam.shape[1]))


def correction_dynamics(T: float) -> tuple[np.ndarray, np.ndarray]:
    """The correction's (p mm, v mm/s) double integrator sampled exactly: (Phi_c, Gamma_c)."""
    return np.array([[1.0, T], [0.0, 1.0]]), np.array([[0.5 * T * T], [T]])


def cost(plant: Plant, limits: Limits, weights: Weights, delay_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """(Q, R) of the LQR on [x, z, p, v] (Bryson's rule, module doc)."""
    n = plant.A.shape[0]
    m = n + delay_samples + 2
    Q = np.zeros((m, m))
    P = plant.performance
    Q[:n, :n] = P.T @ P / weights.deflection_ref ** 2
    Q[-2, -2] = 1.0 / (weights.travel_share * limits.travel) ** 2
    Q[-1, -1] = 1.0 / weights.velocity_ref ** 2
    return Q, np.array([[weights.rho / limits.accel ** 2]])


def measurement_filter(corner: float, sample_rate: float, washout: float = 0.0):
    """(A, B, C, D) of the discrete measurement filter: the second-order Butterworth low-pass at
    ``corner`` Hz in series with the first-order Butterworth high-pass (washout) at ``washout`` Hz
    (``scipy.signal.butter``, bilinear), or None where both are 0."""
    if not corner and not washout:
        return None
    from scipy.signal import butter, tf2ss

    b, a = np.array([1.0]), np.array([1.0])
    for name, value, order, kind in (("filter_hz", corner, 2, "lowpass"), ("washout_hz", washout, 1, "highpass")):
        if not value:
            continue
        if value >= 0.5 * sample_rate:
            raise MastswayInputError(f"design.{name} = {value:g}: must lie below half the sample rate")
        bi, ai = butter(order, value, btype=kind, fs=sample_rate)
        b, a = np.convolve(b, bi), np.convolve(a, ai)
    return tuple(np.atleast_2d(np.asarray(m, float)) for m in tf2ss(b, a))


def filtered(Phi, G, C, D, F):
    """The sampled model with its measurement passed through the discrete filter F (its states last)."""
    Af, Bf, Cf, Df = F
    n, nf = Phi.shape[0], Af.shape[0]
    Pa = np.block([[Phi, np.zeros((n, nf))], [Bf @ C, Af]])
    Ga = np.vstack([G, Bf @ D])
    return Pa, Ga, np.hstack([Df @ C, Cf]), Df @ D


def kalman_predictor(Phi: np.ndarray, G: np.ndarray, C: np.ndarray, q: float, r: float):
    """(L, eig(Phi - L C)) of the stationary Kalman predictor (``control.dlqe``) for process noise of
    variance q through G and measurement noise of variance r, solved in balanced coordinates
    x = S x~ (``scipy.linalg.matrix_balance``; angles, millimetres and their rates differ by
    orders of magnitude) and mapped back, L = S L~."""
    import control
    from scipy.linalg import matrix_balance

    _, (scale, _) = matrix_balance(Phi, permute=False, separate=True)
    S, Si = np.diag(scale), np.diag(1.0 / scale)
    Gs = Si @ G
    W = q * (Gs @ Gs.T)
    Lt, _, poles = control.dlqe(Si @ Phi @ S, np.eye(Phi.shape[0]), C @ S, 0.5 * (W + W.T), np.array([[r]]))
    return S @ np.asarray(Lt, float), np.asarray(poles)


def design(plant: Plant, sample_rate: float = 100.0, delay: float = 0.01, limits: Limits = Limits(),
           weights: Weights = Weights()) -> Controller:
    """The discrete LQG controller of ``plant`` at ``sample_rate`` Hz with a sensor ``delay`` s."""
    import control

    check_sample_rate(plant, sample_rate)
    if weights.modes:
        plant = modal_plant(plant, weights.modes)
    if not (math.isfinite(delay) and delay >= 0):
        raise MastswayInputError(f"delay = {delay!r}: must be a number >= 0 s")
    T = 1.0 / sample_rate
    d = int(round(delay / T))
    Phi, Gboth, Cm, Dboth = sampled(plant, sample_rate, d)
    F = measurement_filter(weights.filter_hz, sample_rate, weights.washout_hz)
    if F is not None:                      # the design model sees the filtered measurement
        Phi, Gboth, Cm, Dboth = filtered(Phi, Gboth, Cm, Dboth, F)
    Gam, Gw, Dm = Gboth[:, :1], Gboth[:, 1:], Dboth[:, :1]
    Pc, Gc = correction_dynamics(T)
    na = Phi.shape[0]
    Pf = np.block([[Phi, np.zeros((na, 2))], [np.zeros((2, na)), Pc]])
    Gf = np.vstack([Gam, Gc])
    Q, R = cost(plant, limits, weights, na - plant.A.shape[0])
    K, _, fb_poles = control.dlqr(Pf, Gf, Q, R)
    K = np.asarray(K, float)
    V = float(max(plant.sensor.noise_std(sample_rate), 1e-9) ** 2)
    L, obs_poles = kalman_predictor(Phi, Gw, Cm, weights.disturbance ** 2, V)
    G = Gam - L @ Dm
    A = np.block([[Phi - L @ Cm, np.zeros((na, 2))], [np.zeros((2, na)), Pc]])
    B = np.block([[L, G, G], [np.zeros((2, 1)), np.zeros((2, 1)), Gc]])
    C = -K
    if F is not None:                      # the filter itself runs first, on the raw measurement
        Af, Bf, Cf, Df = F
        nf = Af.shape[0]
        top = np.hstack([Af, np.zeros((nf, na + 2))])
        A = np.vstack([top, np.hstack([np.vstack([L @ Cf, np.zeros((2, nf))]), A])])
        B = np.vstack([np.hstack([Bf, np.zeros((nf, 2))]), B])
        B[nf:nf + na, :1] = L @ Df
        C = np.hstack([np.zeros((1, nf)), C])
    return Controller(A, B, C, np.zeros((1, 3)), float(sample_rate), d, K, L,
                      np.asarray(fb_poles), np.asarray(obs_poles))


def linear_loop(plant: Plant, controller: Controller, a_cmd: np.ndarray, x0: np.ndarray | None = None):
    """The sampled linear plant (no limits, no noise) with ``controller`` in the loop for the
    command accelerations ``a_cmd`` (N,) mm/s^2: (plant states (N+1, n), corrections u (N,) mm/s^2,
    measurements (N,)).  The reference the nonlinear loop is checked against."""
    Phi, Gboth, Cm, Dboth = sampled(plant, controller.sample_rate, controller.delay_samples)
    Gam, Dm = Gboth[:, :1], Dboth[:, :1]
    N = len(a_cmd)
    X = np.zeros((N + 1, Phi.shape[0]))
    if x0 is not None:
        X[0] = x0
    xc = np.zeros(controller.A.shape[0])
    u, y = np.zeros(N), np.zeros(N)
    for k in range(N):
        u[k] = float(controller.C[0] @ xc)
        a = a_cmd[k] + u[k]
        y[k] = float(Cm[0] @ X[k] + Dm[0, 0] * a)
        xc = controller.A @ xc + controller.B @ np.array([y[k], a_cmd[k], u[k]])
        X[k + 1] = Phi @ X[k] + Gam[:, 0] * a
    return X, u, y


def loop_matrices(plant: Plant, A: np.ndarray, B: np.ndarray, C: np.ndarray, sample_rate: float,
                  delay_samples: int) -> tuple[np.ndarray, np.ndarray, int]:
    """(A_cl, B_cl, n_plant) of the sampled linear loop, state [plant x, z; controller x_c],
    input a_cmd (mm/s^2), no limits: a = a_cmd + u, u = C x_c (the controller of
    :mod:`mastsway.control.controller_file`).  Stable when every |eig(A_cl)| < 1."""
    Phi, Gboth, Cm, Dboth = sampled(plant, sample_rate, delay_samples)
    g, dm = Gboth[:, :1], Dboth[0, 0]
    By, Ba, Bu = B[:, :1], B[:, 1:2], B[:, 2:3]
    top = np.hstack([Phi, g @ C])
    bottom = np.hstack([By @ Cm, A + (By * dm + Bu) @ C])
    Bcl = np.vstack([g, By * dm + Ba])
    return np.vstack([top, bottom]), Bcl, Phi.shape[0]
