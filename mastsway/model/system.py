"""A mast in one configuration (fork height, load), ready for the kernels.

:func:`build_system` compiles the model file (mm, kg, N, s) once into SI
arrays (:class:`~mastsway.physics.kernel.KernelModel`) for a fork height h and
load m, as Exudyn's ``Robot.CreateKinematicTree`` compiles a list of links:
the reach carriage is frame 0, every joint of ``[joints]`` (in file order,
parents first) adds the frame of its child body.  The lift scheme
(:mod:`mastsway.model.lift`) gives the strokes for the fork height.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.model.lift import LiftScheme, Strokes
from mastsway.model.loader import MastModel, ground_body, parse_step
from mastsway.physics import kernel as K
from mastsway.physics.profiles import Profile, pack

MM = 1e-3  # m per mm
__all__ = ["MM", "MastSystem", "Strokes", "build_system", "strokes_for_height", "roller_overlap",
           "clearance_angle"]


def strokes_for_height(model: MastModel, height: float) -> Strokes:
    """Free-lift and stage strokes (mm) that put the forks at ``height`` mm."""
    return LiftScheme.from_data(model.data).strokes(height)


def roller_overlap(model: MastModel, height: float, joint: str | None = None) -> float:
    """Roller overlap d(h) of a stage joint (default: the first), mm (eq. 3.4)."""
    lift = LiftScheme.from_data(model.data)
    return lift.overlap(joint or next(iter(lift.d_max)), height)


def clearance_angle(model: MastModel, height: float, joint: str | None = None) -> float:
    """Critical angle theta_c = atan(alpha / d(h)) of a stage joint, rad (eq. 3.2)."""
    return math.atan(model.data["clearance"]["alpha"] / roller_overlap(model, height, joint))


@dataclass
class MastSystem:
    """Everything the solvers need for one configuration.

    km: the SI kernel arrays; markers: marker name -> row of km.p_xyz;
    chains: chain names in kernel order; joint_names: the revolute joints
    (coordinates theta_1..R); free_slides: the joints whose slide is a free
    coordinate (s after the angles); bodies: body name -> kinematic frame;
    profiles: the motion profiles in kernel order (SI).
    """

    model: MastModel
    height: float                 # mm
    load: float                   # kg
    strokes: Strokes              # mm
    km: K.KernelModel
    markers: dict[str, int]
    chains: list[str]
    joint_names: list[str]
    free_slides: list[str]
    bodies: dict[str, int]
    profiles: list = field(default_factory=list)
    solver: dict = field(default_factory=dict)

    @property
    def ndof(self) -> int:
        """Number of generalised coordinates."""
        return int(self.km.ndof)

    @property
    def n_rot(self) -> int:
        """Number of revolute joints (torsion elements)."""
        return int(self.km.n_rot)

    @property
    def coordinate_names(self) -> list[str]:
        """theta1..thetaR (rad), then s_<joint> (m in SI, mm in files) for each free slide."""
        return [f"theta{i + 1}" for i in range(self.n_rot)] + [f"s_{j}" for j in self.free_slides]

    @property
    def atol(self) -> np.ndarray:
        """Absolute tolerances of the state [q, qd] in SI."""
        s = self.solver
        nf = self.ndof - self.n_rot
        return np.array([s["atol_angle"]] * self.n_rot + [s["atol_slide"] * MM] * nf
                        + [s["atol_rate"]] * self.n_rot + [s["atol_rate"] * MM] * nf)

    def motion_jumps(self, t0: float, t1: float) -> np.ndarray:
        """Times in (t0, t1), s, where a prescribed motion's rate or acceleration jumps."""
        times = self._jump_times
        return times[(times > t0) & (times < t1)]

    @functools.cached_property
    def _jump_times(self) -> np.ndarray:
        """Every profile's jump times (s), sorted, each once: found once per system (a fit
        asks at every simulation)."""
        return np.unique(np.concatenate([p.jumps() for p in self.profiles])) if self.profiles else np.zeros(0)

    def initial_state(self) -> np.ndarray:
        """[q, qd] in the initial configuration (mast retracted, forks lowest)."""
        return np.zeros(2 * self.ndof)

    def initial_switches(self) -> np.ndarray:
        """Locks of [motions].locks on, pull, motions and chains on."""
        km = self.km
        sw = np.ones(km.sw_chain0 + len(self.chains))
        locks = self.model.data["motions"]["locks"]
        for j, name in enumerate(self.joint_names):
            sw[j] = 1.0 if name in locks else 0.0
        return sw

    def without_clearance(self) -> "MastSystem":
        """The same configuration with theta_c = 0 on every joint (linear springs at contact)."""
        km = self.km._replace(tq_mode=np.zeros_like(self.km.tq_mode), tq_theta_c=np.zeros(self.n_rot))
        return dataclasses.replace(self, km=km)

    def with_motions(self, base_x: Profile | None = None, base_z: Profile | None = None,
                     base_pitch: Profile | None = None, lift: Profile | None = None,
                     base_pivot=None) -> "MastSystem":
        """The configuration with prescribed base motion and fork-height change (file units).

        base_x, base_z (mm) and base_pitch (rad, positive tilting forward) move
        the reach carriage about ``base_pivot`` = [x, z] mm (model coordinates,
        default [0, 0]); lift is the fork-height change dh(t), mm, on top of
        the configuration's height, turned into strokes by the lift scheme.
        All are profiles of script time (s).
        """
        profiles = list(self.profiles)
        for row, prof in ((K.MOT_BASE_X, base_x), (K.MOT_BASE_Z, base_z)):
            if prof is not None:
                profiles[row] = prof.scaled(MM)
        if base_pitch is not None:
            profiles[K.MOT_BASE_PITCH] = base_pitch
        if lift is not None:
            profiles[K.MOT_MAIN], profiles[K.MOT_FREE_LIFT] = _lift_profiles(self, lift)
        f_loc = self.km.f_loc.copy()
        if base_pivot is not None:
            f_loc[0] = np.asarray(base_pivot, dtype=float) * MM
        return self.with_profiles(profiles, f_loc)

    def with_profiles(self, profiles: list[Profile], f_loc: np.ndarray | None = None) -> "MastSystem":
        """The configuration with the kernel's motion profiles replaced as they are (SI, one per
        row of ``self.profiles``: the strokes in m, base x and z in m, pitch in rad) and, given,
        the frame locations ``f_loc`` (m)."""
        off, breaks, coef, step5 = pack(profiles)
        moves = any(np.any(p.coefs != 0.0) for p in profiles[K.MOT_BASE_X:K.MOT_BASE_PITCH + 1])
        km = self.km._replace(f_loc=self.km.f_loc if f_loc is None else f_loc, pr_off=off, pr_breaks=breaks,
                              pr_coef=coef, pr_step5=step5, base_moves=bool(moves))
        return dataclasses.replace(self, km=km, profiles=list(profiles))


def _lift_profiles(system: MastSystem, dh: Profile) -> tuple[Profile, Profile]:
    """(main pivot stroke x_m/2, free-lift stroke x_f) profiles in m: the raise plus the lift command.

    A HiLo motion that crosses h_f hands over over a height band
    (:meth:`LiftScheme.handover_free_stroke`); any other motion is split by the
    lift scheme's affine regimes (exact pieces).
    """
    scheme = LiftScheme.from_data(system.model.data)
    h0 = system.height
    t = np.union1d(dh.breaks, np.linspace(dh.breaks[0], dh.breaks[-1], 2001))
    heights = h0 + dh.evaluate(t)[0]
    lo, hi = float(heights.min()), float(heights.max())
    for h in (lo, hi):
        scheme.check_height(round(h, 6), "lift target")
    raises = (system.profiles[K.MOT_MAIN], system.profiles[K.MOT_FREE_LIFT])
    if scheme.scheme == "hilo" and lo < scheme.h_f < hi:
        return _handover_profiles(scheme, h0, dh, t, heights, raises)
    x = np.unique(np.concatenate([dh.breaks, raises[0].breaks, raises[1].breaks]))
    fine = dh.refined(x)
    base = scheme.strokes(h0)
    main = np.zeros_like(fine.coefs)
    free = np.zeros_like(fine.coefs)
    for j, (a, b) in enumerate(zip(x[:-1], x[1:])):
        (kf, cf), (km_, cm) = scheme.affine(h0 + dh.evaluate(0.5 * (a + b))[0][0])
        c = fine.coefs[:, j]          # dh on this interval, powers of (t - a)
        for out, k, c0, x0, scale in ((main, km_, cm, base.x_m, 0.5), (free, kf, cf, base.x_f, 1.0)):
            out[:, j] = k * c * scale * MM
            out[-1, j] += (k * h0 + c0 - x0) * scale * MM
    raise_main = raises[0].refined(x)
    raise_free = raises[1].refined(x)
    return Profile(x, raise_main.coefs + main), Profile(x, raise_free.coefs + free)


def _crossings(t: np.ndarray, heights: np.ndarray, level: float) -> np.ndarray:
    """Indices i of the samples between which the height passes ``level`` (heights[i] and
    heights[i + 1] on different sides of it, a sample on it counting as below)."""
    above = heights > level
    return np.flatnonzero(above[:-1] != above[1:])


def _handover_profiles(scheme: LiftScheme, h0: float, dh: Profile, t: np.ndarray, heights: np.ndarray,
                       raises: tuple[Profile, Profile]) -> tuple[Profile, Profile]:
    """The raise plus a HiLo motion across h_f: x_f(h(t)) blended (quintic Hermite pieces, C2 in
    time), x_m = (h - h_min - 2 x_f) / S so that the fork height is the command's; m."""
    from scipy.optimize import brentq

    half = scheme.handover_half_width(h0)
    edges = [brentq(lambda s, lv=level: h0 + dh.evaluate(s)[0][0] - lv, t[i], t[i + 1])
             for level in (scheme.h_f - half, scheme.h_f + half) for i in _crossings(t, heights, level)]
    x = np.unique(np.concatenate([dh.breaks, edges, raises[0].breaks, raises[1].breaks]))

    def free_stroke(s):
        v, r, a = dh.evaluate(s)
        return scheme.handover_free_stroke(h0 + v, r, a, half)

    x_f = Profile.from_function(free_stroke, x)
    y = x_f.breaks
    base = scheme.strokes(h0)
    delta_f = x_f.coefs.copy()
    delta_f[-1] -= base.x_f
    x_m = (dh.refined(y).coefs - 2.0 * x_f.coefs) / scheme.stages      # h - h0 part, then offsets
    x_m[-1] += (h0 - scheme.h_min) / scheme.stages - base.x_m
    return (Profile(y, raises[0].refined(y).coefs + 0.5 * x_m * MM),
            Profile(y, raises[1].refined(y).coefs + delta_f * MM))


def _xz(p) -> tuple[float, float]:
    return p[0] * MM, p[2] * MM


def _frames(d: dict) -> tuple[dict, list]:
    """body -> frame (0 the reach carriage, then one per joint child; attached bodies share it)."""
    frames = {ground_body(d): 0}
    joints = list(d["joints"].items())
    for f, (_, joint) in enumerate(joints, start=1):
        frames[joint["child"]] = f
    for name, body in d["bodies"].items():
        if name not in frames:
            frames[name] = frames[body["attached_to"]]
    return frames, joints


def _frame_arrays(d: dict, joints: list, frames: dict, free_slides: list) -> dict:
    """n_frames, f_parent, f_loc, f_rot, slide sources and factors (kernel.py explains them)."""
    n = len(joints) + 1
    arr = {"n_frames": n, "f_parent": np.full(n, -1, dtype=np.int64), "f_loc": np.zeros((n, 2)),
           "f_rot": np.full(n, -1, dtype=np.int64), "f_psrc": np.zeros(n, dtype=np.int64),
           "f_pfac": np.zeros(n), "f_csrc": np.zeros(n, dtype=np.int64), "f_cfac": np.zeros(n)}
    rot = 0
    for f, (name, joint) in enumerate(joints, start=1):
        arr["f_parent"][f] = frames[joint["parent"]]
        # a translational joint has no pivot: its frame keeps the parent's reference point
        # (only the sliding direction, the parent's z axis, matters)
        arr["f_loc"][f] = arr["f_loc"][arr["f_parent"][f]] if joint["type"] == "translational" \
            else _xz(joint["location"])
        if joint["type"] != "translational":
            arr["f_rot"][f] = rot
            rot += 1
        slide = joint.get("slide")
        if slide == "stage":       # pivot x_m/2 up the parent, the stage another x_m/2 above it
            arr["f_psrc"][f], arr["f_pfac"][f] = K.SRC_MAIN, 1.0
            arr["f_csrc"][f], arr["f_cfac"][f] = K.SRC_MAIN, 1.0
        elif slide == "free_lift":  # the piston slides down the inner stage by x_f
            arr["f_psrc"][f], arr["f_pfac"][f] = K.SRC_FREE_LIFT, -1.0
        elif slide == "free":
            arr["f_psrc"][f], arr["f_pfac"][f] = K.SRC_FREE0 + free_slides.index(name), 1.0
    return arr


def _torsion_arrays(d: dict, joint_names: list) -> dict:
    """Per revolute joint: clearance mode, fixed theta_c, d_max (m), damping on/off, ramp (rad)."""
    clr = d["clearance"]
    lift = LiftScheme.from_data(d)
    n = len(joint_names)
    out = {"tq_mode": np.zeros(n, dtype=np.int64), "tq_theta_c": np.zeros(n), "tq_dmax": np.ones(n),
           "tq_src": np.full(n, K.SRC_MAIN, dtype=np.int64), "tq_fac": np.full(n, 2.0),
           "tq_cfac": np.ones(n), "tq_chi": np.zeros(n)}
    for j, name in enumerate(joint_names):
        joint = d["joints"][name]
        t = joint.get("torsion", {})
        default = "overlap" if joint.get("slide") == "stage" else clr.get(f"theta_c_{name}", 0.0)
        mode = t.get("clearance", default)
        if mode == "overlap":
            out["tq_mode"][j] = K.TQ_OVERLAP
            out["tq_dmax"][j] = lift.d_max[name] * MM
        else:
            out["tq_theta_c"][j] = float(mode)
        out["tq_cfac"][j] = 1.0 if t.get("damping", True) else 0.0
        out["tq_chi"][j] = math.radians(t.get("ramp_deg", clr["penetration_full_damping_deg"]))
    return out


def _bodies(d: dict, frames: dict, load: float) -> dict:
    ground = ground_body(d)
    rows = [(name, body) for name, body in d["bodies"].items() if name != ground]
    mass = [load if n == "load" else b["mass"] for n, b in rows]
    inertia = [(b["inertia_y_per_kg"] * m if n == "load" else b["inertia_y"]) * MM * MM
               for (n, b), m in zip(rows, mass)]
    return {"b_frame": np.array([frames[n] for n, _ in rows], dtype=np.int64),
            "b_mass": np.array(mass, dtype=float), "b_cm": np.array([_xz(b["cm"]) for _, b in rows]),
            "b_inertia": np.array(inertia, dtype=float)}


def _motion_profiles(d: dict, strokes: Strokes) -> list[Profile]:
    """main (pivot stroke x_m/2), free lift x_f, base x, z, pitch: SI profiles."""
    _, t0m, h0m, t1m, _ = parse_step(d["motions"]["main"])
    main = Profile.step5(t0m, h0m * MM, t1m, strokes.x_m / 2 * MM)
    if "free_lift" in d["motions"]:
        _, t0f, h0f, t1f, _ = parse_step(d["motions"]["free_lift"])
        free = Profile.step5(t0f, h0f * MM, t1f, strokes.x_f * MM)
    else:
        free = Profile.constant(0.0)
    return [main, free, Profile.constant(0.0), Profile.constant(0.0), Profile.constant(0.0)]


def check_operating_point(height: float, load: float) -> None:
    """Refuse a load (kg) that is not a finite number >= 0 and a height (mm) that is not finite
    (the lift scheme checks the height's range)."""
    if not math.isfinite(load):
        raise MastswayInputError.of("load", f"{load:g}", "not a finite number")
    if load < 0:
        raise MastswayInputError.of("load", f"{load:g}", "must be >= 0 kg")
    if not math.isfinite(height):
        raise MastswayInputError.of("height", f"{height:g}", "not a finite number")


def build_system(model: MastModel, height: float, load: float) -> MastSystem:
    """Compile ``model`` for fork height ``height`` (mm) and load ``load`` (kg)."""
    check_operating_point(height, load)
    d = model.data
    strokes = strokes_for_height(model, height)
    if "capacity" in d:
        from mastsway.model.catalogue import warn_above_chart

        warn_above_chart(model.source, d["capacity"]["chart"], height, load)
    frames, joints = _frames(d)
    joint_names = [n for n, j in joints if j["type"] != "translational"]
    free_slides = [n for n, j in joints if j.get("slide") == "free"]
    n_rot, n_free = len(joint_names), len(free_slides)

    points: list[tuple[int, float, float, float]] = []

    def add_point(p) -> int:
        points.append((frames[p[0]], p[1] * MM, p[2] * MM, p[3] * MM))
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
    _, t0p, _, t1p, _ = parse_step(pull["profile"])
    direction = np.array([pull["direction"][0], pull["direction"][2]], dtype=float)
    profiles = _motion_profiles(d, strokes)
    off, breaks, coef, step5 = pack(profiles)
    km = K.KernelModel(
        n_rot=n_rot, n_free=n_free, ndof=n_rot + n_free,
        **_frame_arrays(d, joints, frames, free_slides), **_bodies(d, frames, load),
        gravity=np.array([d["gravity"]["vector"][0], d["gravity"]["vector"][2]]) * MM,
        p_frame=np.array([p[0] for p in points], dtype=np.int64),
        p_xyz=np.array([p[1:] for p in points], dtype=float),
        s_a=np.array(s_a, dtype=np.int64), s_b=np.array(s_b, dtype=np.int64),
        s_chain=np.array(s_chain, dtype=np.int64),
        ch_ea=np.array(ch_ea, dtype=float), ch_l0=np.array(ch_l0, dtype=float),
        **_torsion_arrays(d, joint_names),
        tq_exp=float(clr["exponent"]), alpha=clr["alpha"] * MM,
        pr_off=off, pr_breaks=breaks, pr_coef=coef, pr_step5=step5,
        pull_point=pull_point, pull_dir=direction / np.hypot(*direction),
        pull_mag=float(pull["magnitude"]), pull_prof=np.array([t0p, t1p]),
        sw_pull=n_rot, sw_main=n_rot + 1, sw_free_lift=n_rot + 2, sw_base=n_rot + 3, sw_chain0=n_rot + 4,
        seg_lo=math.nan, seg_hi=math.nan, base_moves=False,
    )
    return MastSystem(model, height, load, strokes, km, markers, chains, joint_names, free_slides,
                      frames, profiles, dict(d["solver"]))
