"""State-space model of the mast about the sway test's pre-pull equilibrium.

The equations of motion ``M(q) q_ddot = f(t, q, q_dot, u)`` (kernel
:func:`~mastsway.physics.kernel.assemble`, Kane's form) are linearised about
the equilibrium that ``mastsway modes`` uses
(:func:`mastsway.simulation.modes.pre_pull_equilibrium`: clearance zero, pull
off, locks released), with ``dq = q - q_eq``::

    M dq_ddot + C dq_dot + K dq = B_q u

* K = -df/dq: the tangent stiffness of :func:`mastsway.solvers.linear.linearize`,
  geometric stiffness of gravity and chain preload included.
* C = -df/dq_dot by central differences of the kernel's right-hand side at
  q_dot = 0.  The velocity-quadratic terms (Coriolis, centripetal) are even in
  q_dot and cancel; what is left is the BISTOP damping (thesis eq. 4.1).  With
  the clearance zero a joint at the equilibrium angle theta_eq penetrates by
  |theta_eq|, where BISTOP's damping force is ``STEP(|theta|, 0, 0, chi, c) *
  theta_dot`` (chi = 1 deg): linearised, a viscous damper of coefficient
  ``STEP(|theta_eq|, 0, 0, chi, c)`` on that joint (the theta-derivative of the
  STEP term multiplies theta_dot = 0).  At 11 m / 1000 kg with Table 7.2,
  theta3 = 4.8e-3 rad gives 0.18 c3.  ``tests/test_export_linear.py`` checks C
  against this formula.
* Inputs, B_q = df/du: ``pull`` (N), the pull force along the model's pull
  direction at the load point (difference of the right-hand side with a unit
  pull on and off; the pull enters linearly); ``base_x`` (mm/s^2), the reach
  carriage's x acceleration.  The coordinates are relative to the reach
  carriage, so a base acceleration a acts like gravity changed by -a e_x
  (d'Alembert): B_q = -df/dg_x, again an exact difference.  An acceleration
  input needs no augmented state; integrate the acceleration twice for the
  carriage position.

State (file units): the model's coordinates ``system.coordinate_names``
(theta1..thetaR in rad, the free slides s_<joint> in mm; for the thesis mast
theta1..theta4, s_j4) and their rates, deviations from the equilibrium.
Outputs: ``markers`` -- every marker's x deflection relative to the reach
carriage (mm), ``angles`` -- theta1..thetaR (rad).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mastsway.errors import MastswayInputError, NoEquilibriumError
from mastsway.model.parameters import Parameters
from mastsway.model.system import MM, MastSystem
from mastsway.simulation.modes import (VELOCITY_STEP, Equilibrium, damping_matrix, linear_validity,  # noqa: F401
                                       modal_properties, pre_pull_equilibrium, state_matrix, warn_validity)
from mastsway.physics import kernel as K
from mastsway.solvers.linear import generalized_eigen, linearize, marker_jacobian

INPUTS = {"pull": "N", "base_x": "mm/s^2"}
OUTPUT_GROUPS = ("markers", "angles")
#: N: the test pull of the input derivative (the pull enters linearly)
UNIT_PULL = 1000.0
#: m/s^2: the base acceleration of the input derivative (enters linearly)
UNIT_ACCEL = 1.0


def parse_signals(text: str | None, known, option: str) -> list[str]:
    """A comma-separated list of known names (all of them when text is None)."""
    if text is None:
        return list(known)
    names = [s.strip() for s in text.split(",") if s.strip()]
    bad = [n for n in names if n not in known]
    if bad or not names:
        raise MastswayInputError(f"{option} {text}: unknown {'name' if bad else 'list'} "
                                 f"{bad[0] if bad else text!r} (known: {', '.join(known)})")
    return names


def _coordinate_scale(names: list[str]) -> np.ndarray:
    """File units per SI unit of each coordinate: 1 for angles, 1000 mm/m for slides."""
    return np.array([1.0 if c.startswith("theta") else 1.0 / MM for c in names])


@dataclass
class LinearModel:
    """x' = A x + B u, y = C x + D u in file units (names and units alongside).

    frequencies (Hz, natural frequency |lambda|/2pi), damped_frequencies (Hz,
    Im lambda/2pi) and damping_ratios (-Re lambda/|lambda|) of A's oscillating
    eigenvalue pairs, ascending; undamped_frequencies (Hz): the modes of (K, M)
    without damping (``mastsway modes``); warnings: where the model may not
    represent the nonlinear sway (:func:`mastsway.simulation.modes.linear_validity`);
    equilibrium: coordinates at the linearisation point (rad, mm); parameters in
    file units (N mm/rad, N mm s/rad); height mm, load kg.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: list[str]
    state_units: list[str]
    inputs: list[str]
    input_units: list[str]
    outputs: list[str]
    output_units: list[str]
    height: float
    load: float
    parameters: dict
    equilibrium: dict
    frequencies: np.ndarray = field(default_factory=lambda: np.zeros(0))
    damping_ratios: np.ndarray = field(default_factory=lambda: np.zeros(0))
    damped_frequencies: np.ndarray = field(default_factory=lambda: np.zeros(0))
    undamped_frequencies: np.ndarray = field(default_factory=lambda: np.zeros(0))
    warnings: list = field(default_factory=list)

    @property
    def state_space(self):
        """The model as a named ``control.StateSpace`` (python-control, the extra [control])."""
        from mastsway.errors import require_extra

        control = require_extra("control", "control")

        return control.ss(self.A, self.B, self.C, self.D, states=self.states, inputs=self.inputs,
                          outputs=self.outputs, name=f"mast_h{self.height:g}_m{self.load:g}")

    def select(self, inputs: list[str] | None = None, outputs: list[str] | None = None) -> "LinearModel":
        """The same model with a subset of the inputs and outputs."""
        iu = [self.inputs.index(n) for n in (inputs or self.inputs)]
        iy = [self.outputs.index(n) for n in (outputs or self.outputs)]
        return dataclasses.replace(self, B=self.B[:, iu], C=self.C[iy], D=self.D[np.ix_(iy, iu)],
                                   inputs=[self.inputs[i] for i in iu],
                                   input_units=[self.input_units[i] for i in iu],
                                   outputs=[self.outputs[i] for i in iy],
                                   output_units=[self.output_units[i] for i in iy])

    def metadata(self) -> dict:
        """Names, units and the linearisation point (JSON-ready)."""
        return {"format": "mastsway-state-space", "version": 1, "height_mm": self.height, "load_kg": self.load,
                "parameters": self.parameters, "equilibrium": self.equilibrium,
                "states": self.states, "state_units": self.state_units, "inputs": self.inputs,
                "input_units": self.input_units, "outputs": self.outputs, "output_units": self.output_units,
                "frequencies_hz": [float(f) for f in self.frequencies],
                "damping_ratios": [float(z) for z in self.damping_ratios],
                "damped_frequencies_hz": [float(f) for f in self.damped_frequencies],
                "undamped_frequencies_hz": [float(f) for f in self.undamped_frequencies],
                "frequencies_are": "natural |lambda|/2pi of A (damped: Im lambda/2pi); undamped: (K, M)",
                "warnings": list(self.warnings),
                "linearisation": "pre-pull equilibrium, clearance zero, geometric stiffness included, "
                                 "BISTOP damping STEP(|theta_eq|, 0, 0, 1 deg, c) per joint"}

    def save(self, path: str | Path) -> None:
        """Write A, B, C, D and the metadata; format by suffix (.npz, .mat, .json)."""
        from mastsway.export.files import write_arrays

        write_arrays(path, {"A": self.A, "B": self.B, "C": self.C, "D": self.D}, self.metadata())


def _rest_force(eq: Equilibrium, parameters: Parameters, km, sw) -> np.ndarray:
    n = eq.q.size
    M, rhs = np.empty((n, n)), np.empty(n)
    K.mass_and_forces(eq.time, eq.q, np.zeros(n), km, parameters.si(), sw, M, rhs)
    return rhs


def input_forces(eq: Equilibrium, parameters: Parameters, inputs: list[str]) -> np.ndarray:
    """B_q (n, len(inputs)): generalised force per unit input, SI (per N, per m/s^2)."""
    km, sw = eq.system.km, eq.switches
    rest = _rest_force(eq, parameters, km, sw)
    cols = []
    for name in inputs:
        if name == "pull":
            # a pull of UNIT_PULL N whose STEP5 ramp is over long before eq.time
            on = km._replace(pull_mag=UNIT_PULL, pull_prof=np.array([eq.time - 2.0, eq.time - 1.0]))
            sw_on = sw.copy()
            sw_on[km.sw_pull] = 1.0
            cols.append((_rest_force(eq, parameters, on, sw_on) - rest) / UNIT_PULL)
        else:  # base_x: the carriage accelerating by a is gravity changed by -a e_x
            g = km.gravity.copy()
            g[0] -= UNIT_ACCEL
            cols.append((_rest_force(eq, parameters, km._replace(gravity=g), sw) - rest) / UNIT_ACCEL)
    return np.column_stack(cols) if cols else np.zeros((eq.q.size, 0))


def linear_model(system: MastSystem, parameters: Parameters, inputs: list[str] | None = None,
                 outputs: list[str] | None = None) -> LinearModel:
    """The state-space model of ``system`` (any clearance: it is set to zero) in file units.

    inputs: names from :data:`INPUTS` (default all); outputs: groups from
    :data:`OUTPUT_GROUPS` (default all).  Raises NoEquilibriumError when the
    equilibrium is unstable.
    """
    inputs = parse_signals(",".join(inputs) if inputs else None, INPUTS, "--inputs")
    groups = parse_signals(",".join(outputs) if outputs else None, OUTPUT_GROUPS, "--outputs")
    eq = pre_pull_equilibrium(system, parameters)
    n = eq.q.size
    M, Kmat = linearize(eq.system, parameters, eq.q, eq.time, eq.switches)
    Cmat = damping_matrix(eq, parameters)
    Bq = input_forces(eq, parameters, inputs)
    Minv = np.linalg.inv(M)
    A_si = state_matrix(M, Kmat, Cmat)
    B_si = np.vstack([np.zeros((n, len(inputs))), Minv @ Bq])
    rows, names, units = [], [], []
    if "markers" in groups:
        jac = marker_jacobian(eq.system, eq.q, eq.time, eq.switches)
        rows.append(np.hstack([jac, np.zeros((len(system.markers), n))]) / MM)
        names += list(system.markers)
        units += ["mm"] * len(system.markers)
    coords = eq.system.coordinate_names
    if "angles" in groups:
        joints = [k for k, c in enumerate(coords) if c.startswith("theta")]
        rows.append(np.eye(2 * n)[joints])
        names += [coords[k] for k in joints]
        units += ["rad"] * len(joints)
    C_si = np.vstack(rows)
    scale = np.concatenate([_coordinate_scale(coords)] * 2)    # file units per SI, per state
    u_scale = np.array([1.0 if i == "pull" else MM for i in inputs])   # SI per file unit
    A = scale[:, None] * A_si / scale[None, :]
    B = scale[:, None] * B_si * u_scale[None, :]
    C = C_si / scale[None, :]
    coord_units = ["rad" if c.startswith("theta") else "mm" for c in coords]
    if np.linalg.eigvals(A).real.max() > 1e-9 * np.abs(np.linalg.eigvals(A)).max():
        raise NoEquilibriumError(f"the equilibrium at height={system.height:g} mm, load={system.load:g} kg "
                                 f"is unstable (A has an eigenvalue with positive real part)")
    freq, zeta = modal_properties(A)
    lam = generalized_eigen(Kmat, M)[0]
    notes = linear_validity(eq, parameters, M, Kmat, Cmat)
    warn_validity(notes, f"linear model at height={system.height:g} mm, load={system.load:g} kg")
    q_file = eq.q * _coordinate_scale(coords)
    return LinearModel(A, B, C, np.zeros((C.shape[0], B.shape[1])),
                       list(coords) + [f"{c}_dot" for c in coords],
                       coord_units + [f"{u}/s" for u in coord_units], inputs, [INPUTS[i] for i in inputs],
                       names, units, float(system.height), float(system.load), parameters.as_dict(),
                       {c: float(v) for c, v in zip(coords, q_file)}, freq, zeta,
                       freq * np.sqrt(np.clip(1 - zeta ** 2, 0.0, None)),
                       np.sqrt(np.clip(lam, 0.0, None)) / (2 * np.pi), notes)


def mast_state_space(system: MastSystem, parameters: Parameters, inputs: list[str] | None = None,
                     outputs: list[str] | None = None):
    """:func:`linear_model` as a named ``control.StateSpace`` (file units, see module doc)."""
    return linear_model(system, parameters, inputs, outputs).state_space

