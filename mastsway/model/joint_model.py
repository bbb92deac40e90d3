"""Joint stiffness and damping from the build: the physical joint model (parameter set ``physical``).

Each revolute joint's torsion stiffness kappa (N mm/rad) and damping c
(N mm s/rad) follow from the build ([build], :mod:`mastsway.model.build`) and
the operating point (fork height h mm, load m kg):

* **Stage joints** (a stage in the section outside it, on rollers).  The
  moment the stage carries, M = g (m e_load + m_c e_c) (N mm; e the
  horizontal lever of the load and of the fork carriage from the joint, mm;
  g = 9.8 N/kg), is taken by a couple of roller forces F = M / d over the
  roller overlap d(h) (eq. 3.4).  A roller's contact stiffness grows with its
  force as a Hertz contact does, k_r = k_0 (F / F_0)^(1/3) (N/mm, F_0 =
  10 kN); two rollers d apart resist a rotation with k_r d^2 / 2.  In series
  with it the two profiles bend over their lengths beyond the overlap,
  compliance lambda ((L_o - d) / EI_o + (L_i - d) / EI_i) / 2 (L mm, EI
  N mm^2 of the outer and inner section): the guides grow less stiff as the
  overlap shrinks (thesis section 8.2).

      1 / kappa = 2 / (k_r d^2) + lambda ((L_o - d) / EI_o + (L_i - d) / EI_i) / 2

  Damping: roller friction, growing with the roller force,
  c = tau (F / F_0)^q kappa.
* **The mast frame on the reach carriage** (j1, tilt cylinders): kappa =
  kappa_tilt Q / 1600 kg (Q the rated load: cylinders sized for the class),
  c = 1 (the thesis: c1 has no effect, section 8.3).
* **The fork carriage on the inner stage**: Table 6.1's 5e8 N mm/rad x
  Q / 1600 kg and c = 1 (not identified in the thesis either).

The constants k_0, lambda, tau, q and kappa_tilt are calibrated (scipy least
squares, :mod:`mastsway.catalogue.calibrate`) against the sway tests of the
six identified Table 7.2 configurations; they are stored in
``mastsway/data/joint_model.toml`` and copied into every generated model's
``[joint_model]`` table, which a user may edit.
"""
from __future__ import annotations

import math
import tomllib
from importlib import resources

from mastsway.errors import MastswayInputError
from mastsway.model.lift import LiftScheme
from mastsway.model.torsion import Parameters

G = 9.8                 #: N/kg (section 4.2: 9800 mm/s^2)
CALIBRATED = ("roller_stiffness", "bending_length", "damping_time", "damping_exponent", "kappa_tilt")
FIXED = {"reference_force": 1.0e4, "hertz_exponent": 1.0 / 3.0, "kappa_carriage": 5.0e8,
         "c_carriage": 1.0, "c_tilt": 1.0, "reference_rated_load": 1600.0}
UNITS = {"roller_stiffness": "N/mm", "bending_length": "-", "damping_time": "s", "damping_exponent": "-",
         "kappa_tilt": "N mm/rad", "reference_force": "N", "hertz_exponent": "-",
         "kappa_carriage": "N mm/rad", "c_carriage": "N mm s/rad", "c_tilt": "N mm s/rad",
         "reference_rated_load": "kg"}
#: first guesses of the calibration (and the constants if the data file is missing)
INITIAL = {"roller_stiffness": 2.0e4, "bending_length": 1.0, "damping_time": 1.0, "damping_exponent": 0.0,
           "kappa_tilt": 4.65e9}


def default_constants() -> dict:
    """The calibrated constants (``mastsway/data/joint_model.toml``), then the fixed ones."""
    path = resources.files("mastsway").joinpath("data/joint_model.toml")
    try:
        values = tomllib.loads(path.read_text())["constants"]
    except FileNotFoundError:
        values = dict(INITIAL)
    return {**{k: float(values[k]) for k in CALIBRATED}, **FIXED}


def check_constants(table: dict, source: str) -> dict:
    """The [joint_model] table, every constant a finite number > 0 (damping_exponent any finite)."""
    if not isinstance(table, dict):
        raise MastswayInputError(f"{source}: [joint_model] must be a table")
    out = {}
    for key in (*CALIBRATED, *FIXED):
        v = table.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise MastswayInputError(f"{source}: joint_model.{key} = {v!r}: expected a finite number "
                                     f"({UNITS[key]})")
        if key != "damping_exponent" and v <= 0:
            raise MastswayInputError(f"{source}: joint_model.{key} = {v!r}: must be > 0 ({UNITS[key]})")
        out[key] = float(v)
    for key in table:
        if key not in out:
            raise MastswayInputError(f"{source}: unknown field 'joint_model.{key}'")
    return out


def roller_force(data: dict, joint: str, height: float, load: float) -> float:
    """F = M / d(h), N: the roller force of stage joint ``joint`` carrying the load and carriage."""
    lift = LiftScheme.from_data(data)
    d = lift.overlap(joint, height)
    x = data["joints"][joint]["location"][0]
    forks, payload = data["bodies"]["forks"], data["bodies"]["load"]
    moment = G * (load * abs(payload["cm"][0] - x) + forks["mass"] * abs(forks["cm"][0] - x))
    return max(moment / d, 1.0)


def joint_parameters(data: dict, height: float, load: float, constants: dict | None = None) -> Parameters:
    """kappa (N mm/rad) and c (N mm s/rad) of every revolute joint of a built mast at (height mm, load kg)."""
    if "build" not in data:
        raise MastswayInputError("--params physical: the physical joint model needs a mast build "
                                 "([build]; see `mastsway masts`)")
    k = constants or data.get("joint_model") or default_constants()
    b = data["build"]
    from mastsway.model.build import SECTIONS

    sections = SECTIONS[b["type"]]
    lift = LiftScheme.from_data(data)
    size = b["rated_load"] / k["reference_rated_load"]
    kappa, c = [], []
    for name, joint in data["joints"].items():
        kind, slide = joint.get("type"), joint.get("slide")
        if kind == "translational":
            continue
        if slide == "stage":
            d = lift.overlap(name, height)
            force = roller_force(data, name, height, load)
            k_r = k["roller_stiffness"] * (force / k["reference_force"]) ** k["hertz_exponent"]
            o, i = sections.index(joint["parent"]), sections.index(joint["child"])
            free = [max(b["length"][j] - d, 0.0) for j in (o, i)]      # each profile's length beyond the overlap
            bending = k["bending_length"] * 0.5 * (free[0] / b["EI"][o] + free[1] / b["EI"][i])
            kap = 1.0 / (2.0 / (k_r * d * d) + bending)
            kappa.append(kap)
            c.append(k["damping_time"] * (force / k["reference_force"]) ** k["damping_exponent"] * kap)
        elif slide == "free":
            kappa.append(k["kappa_carriage"] * size)
            c.append(k["c_carriage"])
        else:
            kappa.append(k["kappa_tilt"] * size)
            c.append(k["c_tilt"])
    return Parameters(tuple(kappa), tuple(c))
