"""A mast build from a short description: the ``[build]`` table and the rules that turn it into a model.

A build is described by the numbers a mast designer chooses (file units mm, kg, N)::

    [build]
    type = "triplex-hilo"             # duplex-tele, triplex-tele, triplex-hilo
    class = "1.6t"
    rated_load = 1600.0               # kg
    h_max = 11000.0                   # mm, maximum fork height
    h_f = 3400.0                      # mm, free-lift height (HiLo only)
    closed_height = 4500.0            # mm, height of the retracted mast
    length = [4500.0, 4400.0, 4400.0] # mm, each section (mast frame first)
    mass_per_m = [122.62, 94.07, 80.55]   # kg/m, each section
    EI = [3.0e13, 2.4e13, 1.9e13]     # N mm^2, each section's profile, bending in the sway plane
    rollers = [[4407.0, 116.0], [4407.0, 116.0]]   # mm, per stage: [upper roller z on the outer
                                                   #  section, lower roller z on the stage]
    chain_points = { main_anchor = 4211.0, ... }   # mm, z of every pulley and chain anchor
    carriage_mass = 232.3             # kg, fork carriage with forks
    load_centre = [1729.0, 670.0]     # mm, x and z of the load's centre of gravity (forks lowest)

:func:`generate` makes the full model (what the solvers read) from it and a
*template*, the built-in mast of the same type at 1.6 t (the thesis mast, or
the Tele masts derived from it), by these rules:

* **Sections.** Section b of length L_b has scale s_b = L_b / L_b,template.
  Every z coordinate on the section (centre of mass, markers, and the free-lift
  piston on the inner section) is the template's times s_b; x and y stay.
  Mass = mass_per_m x L_b, rounded to 0.1 kg; inertia about y = m (L_b^2 +
  w_b^2) / 12 (a slender box of the template's width w_b), to 3 digits.
* **Rollers and overlap.** A stage's roller overlap with the mast retracted is
  d_max = upper roller z - lower roller z, and d(h) = d_max - x_m(h) (eq. 3.4,
  :mod:`mastsway.model.lift`).  At h_max it must keep the thesis' margin,
  d_min >= 491 mm (the thesis mast at 11 m).  A stage's pivot keeps its
  template place relative to the midpoint between its rollers (z scaled by
  the ratio of the midpoints).
* **Chains.** Every chain point is a named pulley or anchor whose z is given;
  L0 keeps the template's slack (L0 = L0,template + L - L_template, L the
  geometric length retracted).  Every chain segment's vertical run must keep
  its sign over the whole stroke (a chain that inverts would stretch), which
  is what keeps each chain's length constant (the lift scheme's ratios).
* **Carriage and load.** The fork carriage's mass is given, its inertia
  scales with it; the load's centre is given and the pull point moves with it.
* **Free lift.** 0 < h_f < closed height (HiLo); every section fits in the
  closed height.
* **Everything else** (joint types, clearance, motions, script, solver,
  Table 6.1) is the template's.  Table 7.2 and the thesis' test matrix are
  kept only for the thesis build (:data:`THESIS_BUILD`), whose generated model
  equals the thesis mast's file.

Each problem is one :class:`~mastsway.errors.MastswayInputError` line naming
``build.FIELD`` and its value.
"""
from __future__ import annotations

import math
import tomllib
from importlib import resources

from mastsway.errors import MastswayInputError

#: the thesis' roller overlap at full extension (11 m: 4291 - 3800 mm), the margin every build keeps
OVERLAP_MARGIN = 491.0
#: the template (built-in 1.6 t mast) of each type, its sections, their lengths and widths (mm)
TEMPLATES = {
    "triplex-hilo": "triplex-hilo-1.6t",
    "triplex-tele": "triplex-tele-1.6t",
    "duplex-tele": "duplex-tele-1.6t",
}
SECTIONS = {
    "triplex-hilo": ("mast_frame", "middle_guide", "inner_guide"),
    "triplex-tele": ("mast_frame", "middle_guide", "inner_guide"),
    "duplex-tele": ("mast_frame", "inner_guide"),
}
#: ASSUMPTION (thesis-mast.toml's inertia boxes): mast frame 4.5 m x 0.2 m, guides 4.4 m x 0.1 m
TEMPLATE_LENGTH = {"mast_frame": 4500.0, "middle_guide": 4400.0, "inner_guide": 4400.0}
TEMPLATE_WIDTH = {"mast_frame": 200.0, "middle_guide": 100.0, "inner_guide": 100.0}
#: every chain point of a template: name -> (body, z in the template, mm)
CHAIN_POINTS = {
    "triplex-hilo": {"main_anchor": ("mast_frame", 4211.0), "main_pulley": ("middle_guide", 4326.0),
                     "main_stage_anchor": ("inner_guide", 369.0),
                     "free_lift_anchor": ("inner_guide", 2377.0), "piston": ("init_lift_piston", 2282.0),
                     "free_lift_pulley": ("inner_guide", 4352.0), "carriage_anchor": ("forks", 395.5)},
    "triplex-tele": {"main_anchor": ("mast_frame", 4211.0), "main_pulley": ("middle_guide", 4326.0),
                     "main_stage_anchor": ("inner_guide", 369.0),
                     "carriage_chain_anchor": ("middle_guide", 369.0),
                     "carriage_pulley": ("inner_guide", 4352.0), "carriage_anchor": ("forks", 395.5)},
    "duplex-tele": {"carriage_chain_anchor": ("mast_frame", 369.0),
                    "carriage_pulley": ("inner_guide", 4326.0), "carriage_anchor": ("forks", 395.5)},
}
FIELDS = ("type", "class", "rated_load", "h_max", "h_f", "closed_height", "length", "mass_per_m", "EI",
          "rollers", "chain_points", "carriage_mass", "load_centre")

#: the thesis mast (1.6 t Triplex HiLo, 11 m) as a build; EI is an ASSUMPTION (the thesis gives
#: none): two channel profiles per section, I = 1.43e8, 1.14e8, 0.90e8 mm^4, E = 210 GPa
THESIS_BUILD = {
    "type": "triplex-hilo", "class": "1.6t", "rated_load": 1600.0, "h_max": 11000.0, "h_f": 3400.0,
    "closed_height": 4500.0, "length": [4500.0, 4400.0, 4400.0], "mass_per_m": [122.62, 94.07, 80.55],
    "EI": [3.0e13, 2.4e13, 1.9e13], "rollers": [[4407.0, 116.0], [4407.0, 116.0]],
    "chain_points": {"main_anchor": 4211.0, "main_pulley": 4326.0, "main_stage_anchor": 369.0,
                     "free_lift_anchor": 2377.0, "piston": 2282.0, "free_lift_pulley": 4352.0,
                     "carriage_anchor": 395.5},
    "carriage_mass": 232.3, "load_centre": [1729.0, 670.0],
}
#: keys of a generated model that are kept only in the thesis build
THESIS_ONLY = ("parameter_analysis", "parameter_spaces", "test_matrix")


def template_data(kind: str) -> dict:
    """The template model data of a mast type (a built-in 1.6 t file, file units)."""
    text = resources.files("mastsway").joinpath(f"data/masts/{TEMPLATES[kind]}.toml").read_text()
    return tomllib.loads(text)


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


class _Check:
    def __init__(self, build: dict, source: str):
        self.b, self.src = build, source

    def fail(self, field: str, value, reason: str):
        text = repr(value)
        text = text if len(text) < 60 else text[:57] + "..."
        raise MastswayInputError(f"{self.src}: build.{field} = {text}: {reason}")

    def number(self, field: str, positive: bool = True) -> float:
        if field not in self.b:
            raise MastswayInputError(f"{self.src}: missing field 'build.{field}'")
        v = self.b[field]
        if not _is_number(v):
            self.fail(field, v, "not a finite number")
        if positive and v <= 0:
            self.fail(field, v, "must be > 0")
        return float(v)

    def numbers(self, field: str, n: int, positive: bool = True) -> list[float]:
        if field not in self.b:
            raise MastswayInputError(f"{self.src}: missing field 'build.{field}'")
        v = self.b[field]
        if not (isinstance(v, list) and len(v) == n and all(_is_number(x) for x in v)):
            self.fail(field, v, f"expected a list of {n} finite numbers")
        for i, x in enumerate(v):
            if positive and x <= 0:
                self.fail(f"{field}[{i}]", x, "must be > 0")
        return [float(x) for x in v]


def check_build(build: dict, source: str = "build description") -> dict:
    """The description with its field types checked (not yet the geometric rules)."""
    c = _Check(build, source)
    if not isinstance(build, dict):
        raise MastswayInputError(f"{source}: [build] must be a table")
    for key in build:
        if key not in FIELDS:
            raise MastswayInputError(f"{source}: unknown field 'build.{key}' (known: {', '.join(FIELDS)})")
    kind = build.get("type")
    if kind not in TEMPLATES:
        c.fail("type", kind, f"expected one of {', '.join(TEMPLATES)}")
    if not isinstance(build.get("class"), str):
        c.fail("class", build.get("class"), "expected the class's name, e.g. \"1.6t\"")
    n = len(SECTIONS[kind])
    out = {"type": kind, "class": build["class"]}
    for key in ("rated_load", "h_max", "closed_height", "carriage_mass"):
        out[key] = c.number(key)
    if kind.endswith("hilo"):
        out["h_f"] = c.number("h_f")
    elif "h_f" in build:
        c.fail("h_f", build["h_f"], "a Tele mast has no free lift")
    for key in ("length", "mass_per_m", "EI"):
        out[key] = c.numbers(key, n)
    rollers = build.get("rollers")
    if not (isinstance(rollers, list) and len(rollers) == n - 1
            and all(isinstance(r, list) and len(r) == 2 and all(_is_number(x) for x in r) for r in rollers)):
        c.fail("rollers", rollers, f"expected {n - 1} pairs [upper roller z on the outer section, "
                                   f"lower roller z on the stage] (mm)")
    out["rollers"] = [[float(x) for x in r] for r in rollers]
    points = build.get("chain_points")
    names = CHAIN_POINTS[kind]
    if not isinstance(points, dict):
        c.fail("chain_points", points, f"expected a table of {', '.join(names)} (z, mm)")
    for key in points:
        if key not in names:
            c.fail(f"chain_points.{key}", points[key], f"unknown chain point (known: {', '.join(names)})")
    for key in names:
        if key not in points:
            raise MastswayInputError(f"{source}: missing field 'build.chain_points.{key}'")
        if not _is_number(points[key]):
            c.fail(f"chain_points.{key}", points[key], "not a finite number")
    out["chain_points"] = {k: float(points[k]) for k in names}
    out["load_centre"] = c.numbers("load_centre", 2, positive=False)
    return out


def _lift_rises(kind: str, stages: int, h_f: float | None, height: float) -> dict[str, float]:
    """Rise of each body above its place with the mast retracted and forks lowest, mm (h_min = 0)."""
    if kind.endswith("hilo"):
        x_f, x_m = min(height, h_f) / 2, max(0.0, height - h_f) / stages
    else:
        x_f, x_m = 0.0, height / (stages + 1)
    sections = SECTIONS[kind]
    rise = {name: i * x_m for i, name in enumerate(sections)}
    rise["init_lift_piston"] = stages * x_m - x_f       # slides down the inner section by x_f
    rise["forks"] = height
    return rise


def _check_rules(b: dict, source: str) -> None:
    c = _Check(b, source)
    kind = b["type"]
    sections = SECTIONS[kind]
    stages = len(sections) - 1
    for i, length in enumerate(b["length"]):
        if length > b["closed_height"]:
            c.fail(f"length[{i}]", length, f"the {sections[i]} does not fit in the closed height "
                                           f"({b['closed_height']:g} mm)")
    if b["h_max"] <= b["closed_height"]:
        c.fail("h_max", b["h_max"], f"must exceed the closed height ({b['closed_height']:g} mm)")
    if kind.endswith("hilo") and not b["h_f"] < b["closed_height"]:
        c.fail("h_f", b["h_f"], f"the free lift must stay below the closed height ({b['closed_height']:g} mm)")
    h_f = b.get("h_f", 0.0)
    x_m = (b["h_max"] - h_f) / stages if kind.endswith("hilo") else b["h_max"] / (stages + 1)
    for i, (upper, lower) in enumerate(b["rollers"]):
        d_min = upper - lower - x_m
        if d_min < OVERLAP_MARGIN:
            c.fail(f"rollers[{i}]", [upper, lower],
                   f"the roller overlap at h_max = {b['h_max']:g} mm would be {d_min:g} mm, below the "
                   f"thesis' margin {OVERLAP_MARGIN:g} mm (longer sections or a lower h_max)")
        if lower < 0 or upper > b["closed_height"]:
            c.fail(f"rollers[{i}]", [upper, lower], "the rollers must sit within the closed mast "
                                                    f"(0 <= z <= {b['closed_height']:g} mm)")


def _check_chains(b: dict, data: dict, source: str) -> None:
    """Every segment's vertical run keeps its sign from the closed to the fully extended mast."""
    c = _Check(b, source)
    kind = b["type"]
    stages = len(SECTIONS[kind]) - 1
    by_point = {(body, z): name for name, (body, z) in CHAIN_POINTS[kind].items()}
    heights = [0.0, b["h_max"]] + ([b["h_f"]] if kind.endswith("hilo") else [])
    for chain_name, chain in data["chains"].items():
        for seg, (a, e) in zip(chain["_template"], chain["segments"]):
            runs = []
            for h in heights:
                rise = _lift_rises(kind, stages, b.get("h_f"), h)
                runs.append((e[3] + rise[e[0]]) - (a[3] + rise[a[0]]))
            if min(runs) * max(runs) <= 0:
                name = by_point[(seg[1][0], seg[1][3])]
                c.fail(f"chain_points.{name}", b["chain_points"][name],
                       f"chain {chain_name} inverts over the stroke (vertical run {min(runs):g} .. "
                       f"{max(runs):g} mm between 0 and h_max)")


def _length(segments) -> float:
    return sum(math.dist(a[1:], b[1:]) for a, b in segments)


def generate(build: dict, source: str = "build description", name: str | None = None) -> dict:
    """The full model data (file units) of a build description, by the rules of this module."""
    b = check_build(build, source)
    _check_rules(b, source)
    kind = b["type"]
    d = template_data(kind)
    sections = SECTIONS[kind]
    scale = {s: b["length"][i] / TEMPLATE_LENGTH[s] for i, s in enumerate(sections)}
    if "init_lift_piston" in d["bodies"]:
        scale["init_lift_piston"] = scale["inner_guide"]

    def z_on(body: str, z: float) -> float:
        return z * scale[body] if body in scale else z

    thesis = b == check_build(THESIS_BUILD)
    bodies = d["bodies"]
    for i, s in enumerate(sections):
        body, length = bodies[s], b["length"][i]
        body["mass"] = round(b["mass_per_m"][i] * length / 1000.0, 1)
        body["inertia_y"] = float(f"{body['mass'] * (length ** 2 + TEMPLATE_WIDTH[s] ** 2) / 12:.3g}")
        body["cm"] = [body["cm"][0], body["cm"][1], z_on(s, body["cm"][2])]
    if "init_lift_piston" in bodies:
        p = bodies["init_lift_piston"]
        p["cm"] = [p["cm"][0], p["cm"][1], z_on("init_lift_piston", p["cm"][2])]
    forks = bodies["forks"]
    forks["inertia_y"] = forks["inertia_y"] * (b["carriage_mass"] / forks["mass"])
    forks["mass"] = b["carriage_mass"]
    load = bodies["load"]
    shift = (b["load_centre"][0] - load["cm"][0], b["load_centre"][1] - load["cm"][2])
    load["cm"] = [b["load_centre"][0], load["cm"][1], b["load_centre"][1]]
    pull = d["pull"]["point"]
    d["pull"]["point"] = [pull[0] + shift[0], pull[1], pull[2] + shift[1]]

    stage_joints = [(n, j) for n, j in d["joints"].items() if j.get("slide") == "stage"]
    old_rollers = _template_rollers(d)
    d["rollers"] = {}
    for i, (_, joint) in enumerate(stage_joints):
        upper, lower = b["rollers"][i]
        mid_old = sum(old_rollers[i]) / 2
        loc = joint["location"]
        joint["location"] = [loc[0], loc[1], loc[2] * ((upper + lower) / 2 / mid_old)]
        key_upper = "mast_frame_top_z" if joint["parent"] == "mast_frame" else f"{joint['parent']}_upper_z"
        d["rollers"][key_upper] = upper
        d["rollers"][f"{joint['child']}_lower_z"] = lower
        joint.pop("rollers", None)
    d_max = [u - lo for u, lo in b["rollers"]]
    if len(set(d_max)) == 1:
        d["lift"]["d_max"] = d_max[0]
    else:
        d["lift"].pop("d_max", None)
        for (_, joint), r in zip(stage_joints, b["rollers"]):
            joint["rollers"] = list(r)
    for joint in d["joints"].values():
        if joint.get("type") == "translational":
            loc = joint["location"]
            joint["location"] = [loc[0], loc[1], z_on(joint["child"], loc[2])]

    points = {(body, z): b["chain_points"][n] for n, (body, z) in CHAIN_POINTS[kind].items()}
    for chain in d["chains"].values():
        old = chain["segments"]
        new = []
        for seg in old:
            ends = []
            for p in seg:
                if (p[0], p[3]) not in points:
                    raise RuntimeError(f"template chain point {p} has no name in CHAIN_POINTS")
                ends.append([p[0], p[1], p[2], points[(p[0], p[3])]])
            new.append(ends)
        chain["segments"] = new
        chain["L0"] = chain["L0"] + (_length(new) - _length(old))
        chain["_template"] = old
    _check_chains(b, d, source)
    for chain in d["chains"].values():
        del chain["_template"]

    d["markers"] = {m: [p[0], p[1], p[2], z_on(p[0], p[3])] for m, p in d["markers"].items()}
    d["lift"]["h_max"] = b["h_max"]
    if kind.endswith("hilo"):
        d["lift"]["h_f"] = b["h_f"]
    mast = d["mast"]
    mast["name"] = name or build_name(b)
    mast["description"] = (f"{kind.replace('-', ' ').title().replace('Hilo', 'HiLo')} {b['class']}, "
                           f"{b['h_max'] / 1000:g} m (a catalogue build)")
    mast["class"] = b["class"]
    mast["rated_load"] = b["rated_load"]
    mast["heights"] = [b["h_max"]]
    mast["default_parameters"] = "physical"
    if not thesis:
        d["parameters"] = {"table_6_1": d["parameters"]["table_6_1"]}
        for key in THESIS_ONLY:
            d.pop(key, None)
    return {"mast": mast, "build": b, **{k: v for k, v in d.items() if k != "mast"}}


def _template_rollers(data: dict) -> list[list[float]]:
    """The template's roller pairs [upper z on the parent, lower z on the stage] per stage joint, mm."""
    out = []
    for joint in data["joints"].values():
        if joint.get("slide") != "stage":
            continue
        if "rollers" in joint:
            out.append(list(joint["rollers"]))
            continue
        r = data["rollers"]
        upper = r["mast_frame_top_z"] if joint["parent"] == "mast_frame" else r[f"{joint['parent']}_upper_z"]
        out.append([upper, r[f"{joint['child']}_lower_z"]])
    return out


def class_slug(klass: str) -> str:
    """A class as a name part: "2.0t HD" -> "2.0t-hd"."""
    return klass.lower().replace(" ", "-")


def build_name(build: dict) -> str:
    """``<type>-<class>-<h_max>``, e.g. ``triplex-hilo-2.0t-8500``."""
    return f"{build['type']}-{class_slug(build['class'])}-{build['h_max']:.0f}"
