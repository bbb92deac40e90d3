"""Natural frequencies and mode shapes about the sway test's pre-pull equilibrium.

Clearance is set to zero first (theta_c = 0 on every joint), which makes the
BISTOP elements linear springs; the tangent stiffness includes the geometric
stiffness of gravity and of the chain preload (:mod:`mastsway.solvers.linear`).

Two sets of frequencies: the *undamped* modes of (K, M), and the modes of the
state matrix with the linearised BISTOP damping C (the ``linearize`` model):
natural |lambda|/2pi, damped Im(lambda)/2pi, zeta = -Re(lambda)/|lambda|.
The damping is BISTOP's ``STEP(|theta_eq|, 0, 0, chi, c)`` at the static lean
(eq. 4.1, chi = 1 deg): where the lean sits on that ramp, the linear damping
is a property of the lean rather than of the sway, and a large c can even
lock a joint (its mode overdamped, the first frequency raised above the
undamped one).  :func:`linear_validity` says so, and the callers warn.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from mastsway.errors import MastswayWarning, NoEquilibriumError
from mastsway.model.parameters import Parameters
from mastsway.model.system import MM, MastSystem
from mastsway.physics import kernel as K
from mastsway.simulation.checkpoint import SwayCheckpoint
from mastsway.solvers.linear import generalized_eigen, linearize, marker_jacobian

#: rad/s or m/s: central-difference step of the velocity derivative
VELOCITY_STEP = 1e-3
#: the linear damping represents a swing while BISTOP's ramp factor stays within these
#: factors of its value at the static lean
RAMP_BAND = (0.5, 1.5)
#: a joint counts for the first mode's damping from this share of its modal damping on
DAMPING_SHARE = 0.1
#: relative shift of the first frequency by the damping above which it reshapes the mode
RESHAPE = 0.02


@dataclass
class Equilibrium:
    """The linearisation point of the sway test: system, the clearance-free configuration;
    q (ndof,) SI coordinates; time: script time (s) just after the locks are released;
    switches: the kernel switches then, pull off."""

    system: MastSystem
    q: np.ndarray
    time: float
    switches: np.ndarray
    full_pull: np.ndarray | None = None      # (ndof,) SI: the equilibrium under the sway test's pull


def pre_pull_equilibrium(system: MastSystem, parameters: Parameters) -> Equilibrium:
    """Clearance set to zero, the sway test's equilibrium before the pull re-solved, pull off
    (and the one under the full pull, whose difference is the sway test's swing)."""
    lin = system.without_clearance()
    test = SwayCheckpoint(lin)
    pre, full = test.equilibria(parameters)
    sw = test.switches
    sw[lin.km.sw_pull] = 0.0
    return Equilibrium(lin, pre[:lin.ndof], test.t_unlock, sw, full[:lin.ndof])


def damping_matrix(eq: Equilibrium, parameters: Parameters, h: float = VELOCITY_STEP) -> np.ndarray:
    """C = -d f / d q_dot at (q_eq, 0), SI (N m s/rad ...), central differences.

    The velocity-quadratic terms are even in q_dot and cancel; what is left is
    BISTOP's damping (eq. 4.1) at the equilibrium penetration |theta_eq|:
    ``STEP(|theta_eq|, 0, 0, chi, c)`` on each joint.
    """
    par = parameters.si()
    n = eq.q.size
    M = np.empty((n, n))
    fp, fm = np.empty(n), np.empty(n)
    C = np.empty((n, n))
    for k in range(n):
        v = np.zeros(n)
        v[k] = h
        K.mass_and_forces(eq.time, eq.q, v, eq.system.km, par, eq.switches, M, fp)
        K.mass_and_forces(eq.time, eq.q, -v, eq.system.km, par, eq.switches, M, fm)
        C[:, k] = -(fp - fm) / (2 * h)
    return C


def state_matrix(M: np.ndarray, Kmat: np.ndarray, C: np.ndarray) -> np.ndarray:
    """A of x' = A x for x = [dq, dq_dot] of M dq'' + C dq' + K dq = 0 (SI)."""
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ Kmat, -Minv @ C]])


def modal_properties(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(natural frequencies |lambda|/2pi Hz, damping ratios -Re/|lambda|) of A's complex
    eigenvalue pairs, ascending; the damped frequency is f sqrt(1 - zeta^2) = Im(lambda)/2pi."""
    lam = np.linalg.eigvals(A)
    osc = lam[lam.imag > 1e-9 * np.abs(lam).max()]
    osc = osc[np.argsort(np.abs(osc))]
    return np.abs(osc) / (2 * np.pi), -osc.real / np.abs(osc)


def _ramp(x: np.ndarray, chi: np.ndarray) -> np.ndarray:
    """BISTOP's damping factor STEP(x, 0, 0, chi, 1) (eq. 4.1)."""
    r = np.clip(x / chi, 0.0, 1.0)
    return r * r * (3.0 - 2.0 * r)


def linear_validity(eq: Equilibrium, parameters: Parameters, M: np.ndarray, Kmat: np.ndarray,
                    C: np.ndarray) -> list[str]:
    """Why the linear model's damping or first mode may not represent the nonlinear sway (one
    line each; empty when nothing is found).

    * A damped joint that carries at least DAMPING_SHARE of the first undamped mode's modal
      damping and whose static lean |theta_eq| sits on BISTOP's ramp (< chi), where the
      sway test's swing (pre-pull to full-pull equilibrium) takes the ramp factor out of
      RAMP_BAND times its value at the lean: the linear damping holds for small sway only.
    * The damping moves the first frequency by more than RESHAPE: it reshapes the mode
      (a joint nearly locked by its damper), so undamped and damped first modes differ.
    """
    lam, vec = generalized_eigen(Kmat, M)
    if lam[0] <= 0:
        return []
    lin = eq.system
    km = lin.km
    n_rot = lin.n_rot
    names = lin.joint_names
    phi = vec[:, 0]
    share = np.diag(C)[:n_rot] * phi[:n_rot] ** 2
    total = float(phi @ C @ phi)
    out = []
    lean = np.abs(eq.q[:n_rot])
    swing = np.abs(eq.full_pull[:n_rot] - eq.q[:n_rot]) if eq.full_pull is not None else np.zeros(n_rot)
    chi = km.tq_chi
    at = _ramp(lean, chi)
    lo = _ramp(np.maximum(lean - swing, 0.0), chi)
    hi = _ramp(lean + swing, chi)
    c_file = np.asarray(parameters.c, dtype=float)
    for j in range(n_rot):
        if total <= 0 or share[j] < DAMPING_SHARE * total or lean[j] >= chi[j] or at[j] <= 0:
            continue
        if lo[j] < RAMP_BAND[0] * at[j] or hi[j] > RAMP_BAND[1] * at[j]:
            out.append(f"{names[j]}'s damping is {at[j]:.3g} c{j + 1} at its static lean "
                       f"{lean[j]:.3g} rad, on the {np.degrees(chi[j]):.3g} deg BISTOP ramp; over the sway "
                       f"test's swing (+-{swing[j]:.2g} rad) it ranges {lo[j]:.3g}-{hi[j]:.3g} c{j + 1} "
                       f"(c{j + 1} = {c_file[j]:.3g} N mm s/rad): the linear damping holds for sway much "
                       f"smaller than the sway test's; the nonlinear sway's damping and frequency can "
                       f"differ (mastsway simulate)")
    f_undamped = float(np.sqrt(lam[0]) / (2 * np.pi))
    f_damped, _ = modal_properties(state_matrix(M, Kmat, C))
    if f_damped.size and abs(f_damped[0] / f_undamped - 1) > RESHAPE:
        j = int(np.argmax(share)) if share.size else 0
        out.append(f"the linearised damping moves the first mode from {f_undamped:.4g} Hz (undamped) to "
                   f"{f_damped[0]:.4g} Hz: {names[j]}'s damper (C = {C[j, j]:.3g} N m s/rad at its lean) "
                   f"{'nearly locks the joint' if f_damped[0] > f_undamped else 'reshapes the mode'}")
    return out


class LinearValidityWarning(MastswayWarning):
    """The linearised model does not represent the nonlinear mast's sway well at this point."""


def warn_validity(messages: list[str], where: str) -> None:
    """Each message as a :class:`LinearValidityWarning`, prefixed with ``where`` (the model it is about)."""
    for message in messages:
        warnings.warn(f"{where}: {message}", LinearValidityWarning, stacklevel=3)


@dataclass
class ModesResult:
    """frequencies: (n,) Hz ascending, undamped (K, M); shapes: (n, ndof) coordinate
    amplitudes (rad for angles, mm for slides) scaled to a largest marker x
    amplitude of 1 mm; marker_shapes: marker -> (n,) x amplitude, mm; stiffness
    and mass (ndof, ndof) SI matrices; equilibrium q (ndof,) SI; coordinates:
    names.  With the linearised BISTOP damping (the ``linearize`` model):
    damped_natural |lambda|/2pi Hz, damped Im(lambda)/2pi Hz, damping_ratios,
    ascending, of the oscillating modes (overdamped ones left out); warnings:
    :func:`linear_validity`'s lines."""

    frequencies: np.ndarray
    shapes: np.ndarray
    marker_shapes: dict
    stiffness: np.ndarray
    mass: np.ndarray
    equilibrium: np.ndarray
    coordinates: list
    damped_natural: np.ndarray = field(default_factory=lambda: np.zeros(0))
    damped: np.ndarray = field(default_factory=lambda: np.zeros(0))
    damping_ratios: np.ndarray = field(default_factory=lambda: np.zeros(0))
    warnings: list = field(default_factory=list)

    @property
    def overdamped(self) -> int:
        """Modes the linearised damping makes overdamped (no oscillation)."""
        return len(self.frequencies) - len(self.damped_natural)

    def as_json(self) -> dict:
        return {"frequencies": [float(f) for f in self.frequencies], "frequency_unit": "Hz",
                "frequencies_are": "undamped natural frequencies of (K, M), clearance zero",
                "with_damping": {"natural_frequencies": [float(f) for f in self.damped_natural],
                                 "damped_frequencies": [float(f) for f in self.damped],
                                 "damping_ratios": [float(z) for z in self.damping_ratios],
                                 "overdamped": self.overdamped,
                                 "damping": "BISTOP STEP(|theta_eq|, 0, 0, 1 deg, c) per joint"},
                "warnings": list(self.warnings),
                "coordinates": list(self.coordinates),
                "coordinate_units": ["rad" if c.startswith("theta") else "mm" for c in self.coordinates],
                "marker_unit": "mm",
                "mode_shapes": [{"coordinates": [float(x) for x in s],
                                 "markers": {m: float(v[i]) for m, v in self.marker_shapes.items()}}
                                for i, s in enumerate(self.shapes)]}


def natural_modes(system: MastSystem, parameters: Parameters) -> ModesResult:
    """Modes about the pre-pull equilibrium of the sway test, clearance zero: undamped, and
    with the linearised damping; warns (UserWarning) with :func:`linear_validity`'s lines."""
    eq = pre_pull_equilibrium(system, parameters)
    lin, q, sw = eq.system, eq.q, eq.switches
    M, Kmat = linearize(lin, parameters, q, eq.time, sw)
    lam, vec = generalized_eigen(Kmat, M)
    if lam[0] <= 0:
        raise NoEquilibriumError(f"the equilibrium at height={system.height:g} mm, load={system.load:g} kg "
                                 f"is unstable (stiffness eigenvalue {lam[0]:.3g})")
    jac = marker_jacobian(lin, q, eq.time, sw)
    marker_amp = jac @ vec / MM                   # mm per unit modal coordinate
    scale = np.abs(marker_amp).max(axis=0)
    scale[scale == 0] = 1.0
    shapes = (vec / scale).T
    shapes[:, lin.n_rot:] /= MM
    markers = {m: marker_amp[i] / scale for i, m in enumerate(lin.markers)}
    C = damping_matrix(eq, parameters)
    fn, zeta = modal_properties(state_matrix(M, Kmat, C))
    notes = linear_validity(eq, parameters, M, Kmat, C)
    warn_validity(notes, f"modes at height={system.height:g} mm, load={system.load:g} kg")
    return ModesResult(np.sqrt(lam) / (2 * np.pi), shapes, markers, Kmat, M, q, lin.coordinate_names,
                       fn, fn * np.sqrt(np.clip(1 - zeta ** 2, 0.0, None)), zeta, notes)
