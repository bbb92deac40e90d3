"""A mast in one configuration (fork height, load), ready for the kernels.

:func:`build_system` converts the model file (mm, kg, N, s) once into SI
arrays (:class:`~mastsway.physics.kernel.KernelModel`) for a fork height h and
load m.  Strokes follow the HiLo order (eqs. 3.6, 3.7): free lift first,
``x_f = (min(h, h_f) - h_min)/2``, then ``x_m = max(0, h - h_f)/2``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.model.loader import BODY_FRAMES, MastModel, parse_step
from mastsway.physics.kernel import (NDOF, SLIDE_FREE_LIFT, SLIDE_MAIN, SLIDE_NONE, SLIDE_S4,
                                     KernelModel)

MM = 1e-3  # m per mm


@dataclass
class Strokes:
    """Piston strokes for a fork height, mm (eqs. 3.6-3.7)."""

    x_f: float
    x_m: float


def strokes_for_height(model: MastModel, height: float) -> Strokes:
    """Free-lift and main strokes (mm) that put the forks at ``height`` mm."""
    lift = model.data["lift"]
    if not lift["h_min"] <= height <= lift["h_max"]:
        raise MastswayInputError(f"--height {height:g}: outside [h_min, h_max] = "
                                 f"[{lift['h_min']:g}, {lift['h_max']:g}] mm")
    x_f = (min(height, lift["h_f"]) - lift["h_min"]) / 2
    x_m = max(0.0, height - lift["h_f"]) / 2
    return Strokes(x_f, x_m)


def roller_overlap(model: MastModel, height: float) -> float:
    """Roller overlap d(h), mm (eq. 3.4)."""
    lift = model.data["lift"]
    d_min = lift["d_max"] - (lift["h_max"] - lift["h_f"]) / 2
    if height <= lift["h_f"]:
        return float(lift["d_max"])
    return d_min + (lift["h_max"] - height) / 2


def clearance_angle(model: MastModel, height: float) -> float:
    """Critical angle theta_c = atan(alpha / d(h)), rad (eq. 3.2)."""
    return math.atan(model.data["clearance"]["alpha"] / roller_overlap(model, height))


@dataclass
class MastSystem:
    """Everything the solvers need for one configuration.

    km: the SI kernel arrays; point_index: model point name -> row of km.p_xyz;
    markers: marker name -> point row; chains: chain names in kernel order.
    """

    model: MastModel
    height: float                 # mm
    load: float                   # kg
    strokes: Strokes
    km: KernelModel
    markers: dict[str, int]
    chains: list[str]
    solver: dict = field(default_factory=dict)

    @property
    def atol(self) -> np.ndarray:
        """Absolute tolerances of the state [q, qd] in SI."""
        s = self.solver
        return np.array([s["atol_angle"]] * 4 + [s["atol_slide"] * MM]
                        + [s["atol_rate"]] * 4 + [s["atol_rate"] * MM])


def _xz(p) -> tuple[float, float]:
    return p[0] * MM, p[2] * MM


def build_system(model: MastModel, height: float, load: float) -> MastSystem:
    """Compile ``model`` for fork height ``height`` (mm) and load ``load`` (kg)."""
    if not math.isfinite(load) or load < 0:
        raise MastswayInputError(f"--load {load:g}: must be >= 0 kg")
    d = model.data
    strokes = strokes_for_height(model, height)
    j = d["joints"]
    # frames: 0 ground, 1 mast frame, 2 middle guide, 3 inner guide, 4 piston, 5 forks
    f_parent = np.array([-1, 0, 1, 2, 3, 3], dtype=np.int64)
    f_loc = np.array([(0.0, 0.0), _xz(j["j1"]["location"]), _xz(j["j2"]["location"]),
                      _xz(j["j3"]["location"]), _xz(j["j3"]["location"]), _xz(j["j4"]["location"])])
    f_rot = np.array([-1, 0, 1, 2, -1, 3], dtype=np.int64)
    f_pslide = np.array([SLIDE_NONE, SLIDE_NONE, SLIDE_MAIN, SLIDE_MAIN, SLIDE_FREE_LIFT, SLIDE_S4],
                        dtype=np.int64)
    f_cslide = np.array([SLIDE_NONE, SLIDE_NONE, SLIDE_MAIN, SLIDE_MAIN, SLIDE_NONE, SLIDE_NONE],
                        dtype=np.int64)

    names, b_frame, b_mass, b_cm, b_inertia = [], [], [], [], []
    for name, body in d["bodies"].items():
        if body.get("grounded") or BODY_FRAMES[name] == 0:
            continue
        mass = load if name == "load" else body["mass"]
        inertia = body["inertia_y_per_kg"] * mass if name == "load" else body["inertia_y"]
        names.append(name)
        b_frame.append(BODY_FRAMES[name])
        b_mass.append(mass)
        b_cm.append(_xz(body["cm"]))
        b_inertia.append(inertia * MM * MM)

    points: list[tuple[int, float, float, float]] = []

    def add_point(p) -> int:
        points.append((BODY_FRAMES[p[0]], p[1] * MM, p[2] * MM, p[3] * MM))
        return len(points) - 1

    s_a, s_b, s_chain, ch_ea, ch_l0, chains = [], [], [], [], [], []
    for ci, (name, chain) in enumerate(d["chains"].items()):
        chains.append(name)
        ch_ea.append(chain["EA"])
        ch_l0.append(chain["L0"] * MM)
        for a, b in chain["segments"]:
            s_a.append(add_point(a))
            s_b.append(add_point(b))
            s_chain.append(ci)
    pull = d["pull"]
    pull_point = add_point([pull["body"], *pull["point"]])
    markers = {name: add_point(p) for name, p in d["markers"].items()}

    clr = d["clearance"]
    _, t0f, h0f, t1f, _ = parse_step(d["motions"]["free_lift"])
    _, t0m, h0m, t1m, _ = parse_step(d["motions"]["main"])
    _, t0p, _, t1p, _ = parse_step(pull["profile"])
    direction = np.array([pull["direction"][0], pull["direction"][2]], dtype=float)
    km = KernelModel(
        f_parent=f_parent, f_loc=f_loc, f_rot=f_rot, f_pslide=f_pslide, f_cslide=f_cslide,
        b_frame=np.array(b_frame, dtype=np.int64), b_mass=np.array(b_mass, dtype=float),
        b_cm=np.array(b_cm, dtype=float), b_inertia=np.array(b_inertia, dtype=float),
        gravity=np.array([d["gravity"]["vector"][0], d["gravity"]["vector"][2]]) * MM,
        p_frame=np.array([p[0] for p in points], dtype=np.int64),
        p_xyz=np.array([p[1:] for p in points], dtype=float),
        s_a=np.array(s_a, dtype=np.int64), s_b=np.array(s_b, dtype=np.int64),
        s_chain=np.array(s_chain, dtype=np.int64),
        ch_ea=np.array(ch_ea, dtype=float), ch_l0=np.array(ch_l0, dtype=float),
        tq_theta_c=np.array([clr["theta_c_j1"], 0.0, 0.0, clr["theta_c_j4"]]),
        tq_overlap=np.array([False, True, True, False]),
        tq_exp=float(clr["exponent"]),
        tq_chi=math.radians(clr["penetration_full_damping_deg"]),
        alpha=clr["alpha"] * MM, d_max=d["lift"]["d_max"] * MM,
        mot=np.array([[t0m, h0m * MM, t1m, strokes.x_m / 2 * MM],
                      [t0f, h0f * MM, t1f, strokes.x_f * MM]]),
        pull_point=pull_point, pull_dir=direction / np.hypot(*direction),
        pull_mag=float(pull["magnitude"]), pull_prof=np.array([t0p, t1p]),
    )
    return MastSystem(model, height, load, strokes, km, markers, chains, dict(d["solver"]))


def initial_state() -> np.ndarray:
    """[q, qd] in the initial configuration (mast retracted, forks lowest)."""
    return np.zeros(2 * NDOF)
