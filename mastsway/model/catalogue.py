"""The catalogue: every mast build of Table 1.1, designed by written-down rules, with its capacity chart.

**Table 1.1, as read here.**  The thesis' table lost its column alignment;
only the number of classes offering each height survives (``[mast_catalog]``
of thesis-mast.toml).  mastsway reads it as runs of heights per class, which
reproduces every count exactly (a test checks it):

* 1.6t: 4400-9500 mm (14 heights), plus 11000 (the thesis mast, "not yet on
  the market", Triplex HiLo only);
* 2.0t: 4800, 5400, 5700, 6300, 7000, 8000, 8500, 9000, 9500, 10000, 10500;
* 2.0t HD: 4800, 5400, 10000, 10500;
* 2.5t: 10000, 10500, 10800, 11000, 11500, 12000, 12500.

Each (class, height) is a Triplex HiLo and a Triplex Tele build; Duplex Tele
builds exist for the heights a duplex reaches: those whose closed height stays
within the thesis mast's (4500 mm), i.e. h_max <= 2 (4291 - 491) = 7600 mm.

**Design rules** (:func:`design`), all ASSUMPTIONS scaled from the thesis mast:

* Every section is the thesis section scaled by one factor s (lengths rounded
  up to 10 mm): s is the smallest that keeps the thesis' roller overlap
  margin of 491 mm at h_max (:data:`~mastsway.model.build.OVERLAP_MARGIN`).
  Rollers, pulleys and chain anchors on a section scale with it.
* Closed height = the mast frame's length; HiLo free lift h_f = closed
  height - 1100 mm (the thesis' 4500 - 3400: carriage and inner-guide head).
  With S stages, x_m = (h_max - h_f) / S (HiLo) or h_max / (S + 1) (Tele).
* Class: mass per metre and the carriage's mass x ``mass_ratio``, profile
  EI x ``stiffness_ratio`` (1.6t 1, 1; 2.0t 1.2, 1.3; 2.0t HD 1.35, 1.6;
  2.5t 1.5, 1.9), rated load the class's name.

**Capacity chart** (:func:`capacity_chart`): the rated load up to 7000 mm (the
thesis' lowest test height), above it the load falls inversely with the fork
height, Q(h) = Q_rated x 7000 / h, rounded down to 50 kg.  The chart is a list
of [height_mm, load_kg] rows, every 500 mm from 7000 mm and at h_max: a row
allows its load up to its height.  The thesis mast at 11 m: 1000 kg, the load
it carried in the sway tests.
"""
from __future__ import annotations

import math
import warnings
from functools import lru_cache

from mastsway.errors import MastswayWarning
from mastsway.model.build import (
    CHAIN_POINTS,
    OVERLAP_MARGIN,
    SECTIONS,
    TEMPLATE_LENGTH,
    THESIS_BUILD,
    build_name,
    generate,
)

CLASSES = {   # class: rated load kg, mass ratio, stiffness (EI) ratio
    "1.6t": (1600.0, 1.0, 1.0),
    "2.0t": (2000.0, 1.2, 1.3),
    "2.0t HD": (2000.0, 1.35, 1.6),
    "2.5t": (2500.0, 1.5, 1.9),
}
TABLE_1_1 = {
    "1.6t": [4400.0, 4600.0, 4800.0, 5400.0, 5700.0, 6300.0, 6750.0, 7000.0, 7150.0, 7500.0, 8000.0,
             8500.0, 9000.0, 9500.0],
    "2.0t": [4800.0, 5400.0, 5700.0, 6300.0, 7000.0, 8000.0, 8500.0, 9000.0, 9500.0, 10000.0, 10500.0],
    "2.0t HD": [4800.0, 5400.0, 10000.0, 10500.0],
    "2.5t": [10000.0, 10500.0, 10800.0, 11000.0, 11500.0, 12000.0, 12500.0],
}
THESIS_HEIGHT = 11000.0         #: the thesis mast (1.6t Triplex HiLo), not in Table 1.1
TYPES = ("triplex-hilo", "triplex-tele", "duplex-tele")
DUPLEX_MAX_CLOSED = 4500.0      #: mm, the thesis mast's closed height
FREE_LIFT_HEAD = 1100.0         #: mm, closed height - h_f of the thesis mast
DERATING_HEIGHT = 7000.0        #: mm, rated load up to here
CHART_STEP = 500.0              #: mm
LOAD_STEP = 50.0                #: kg


def _thesis_sections(kind: str) -> dict:
    """The thesis' per-section numbers for the sections of ``kind`` (a duplex's inner stage is
    the thesis' middle guide)."""
    sections = SECTIONS[kind]
    rows = list(zip(THESIS_BUILD["length"], THESIS_BUILD["mass_per_m"], THESIS_BUILD["EI"]))
    pick = [0, 1] if len(sections) == 2 else [0, 1, 2]
    return {"mass_per_m": [rows[i][1] for i in pick], "EI": [rows[i][2] for i in pick]}


def _ceil10(x: float) -> float:
    return math.ceil(round(x, 6) / 10.0) * 10.0


def design(kind: str, klass: str, h_max: float) -> dict:
    """The build description of a catalogue mast (rules in the module docstring)."""
    rated, mass_ratio, stiffness_ratio = CLASSES[klass]
    sections = SECTIONS[kind]
    S = len(sections) - 1
    d_thesis = 4407.0 - 116.0
    if kind.endswith("hilo"):      # 4291 s = x_m + margin, x_m = (h_max - (4500 s - 1100)) / S
        s = (h_max + FREE_LIFT_HEAD + OVERLAP_MARGIN * S) / (d_thesis * S + TEMPLATE_LENGTH["mast_frame"])
    else:
        s = (h_max / (S + 1) + OVERLAP_MARGIN) / d_thesis
    lengths = [_ceil10(TEMPLATE_LENGTH[name] * s) for name in sections]
    scale = {name: lengths[i] / TEMPLATE_LENGTH[name] for i, name in enumerate(sections)}
    rollers = [[4407.0 * scale[sections[i]], 116.0 * scale[sections[i + 1]]] for i in range(S)]
    points = {n: (z * scale[body] if body in scale else z * scale["inner_guide"] if body == "init_lift_piston"
                  else z) for n, (body, z) in CHAIN_POINTS[kind].items()}
    thesis = _thesis_sections(kind)
    build = {"type": kind, "class": klass, "rated_load": rated, "h_max": h_max,
             "closed_height": lengths[0], "length": lengths,
             "mass_per_m": [round(m * mass_ratio, 3) for m in thesis["mass_per_m"]],
             "EI": [e * stiffness_ratio for e in thesis["EI"]], "rollers": rollers, "chain_points": points,
             "carriage_mass": round(THESIS_BUILD["carriage_mass"] * mass_ratio, 1),
             "load_centre": list(THESIS_BUILD["load_centre"])}
    if kind.endswith("hilo"):
        build["h_f"] = lengths[0] - FREE_LIFT_HEAD
    if kind == "triplex-hilo" and klass == "1.6t" and h_max == THESIS_HEIGHT:
        assert build == THESIS_BUILD, "the design rules must give the thesis build"
    return build


def heights_of(kind: str, klass: str) -> list[float]:
    """The catalogue heights (mm) of a type and class."""
    heights = list(TABLE_1_1[klass])
    if kind == "triplex-hilo" and klass == "1.6t":
        heights.append(THESIS_HEIGHT)
    if kind == "duplex-tele":
        limit = 2 * (4407.0 - 116.0 - OVERLAP_MARGIN) * DUPLEX_MAX_CLOSED / TEMPLATE_LENGTH["mast_frame"]
        heights = [h for h in heights if h <= limit]
    return heights


@lru_cache(maxsize=1)
def catalogue_builds() -> dict[str, dict]:
    """name -> build description, every build of the catalogue (type, class, height order)."""
    out = {}
    for kind in TYPES:
        for klass in CLASSES:
            for h in heights_of(kind, klass):
                b = design(kind, klass, h)
                out[build_name(b)] = b
    return out


def build_names() -> list[str]:
    return list(catalogue_builds())


def generated_model(name: str) -> dict:
    """The full model data of catalogue build ``name`` (with its [capacity] and [joint_model])."""
    build = catalogue_builds()[name]
    return complete(generate(build, f"catalogue build {name}", name))


def complete(data: dict) -> dict:
    """Add the [capacity] chart and the calibrated [joint_model] constants to a generated model."""
    from mastsway.model.joint_model import default_constants

    b = data["build"]
    data["capacity"] = capacity_table(b["rated_load"], b["h_max"])
    data.setdefault("joint_model", default_constants())
    return data


def capacity_table(rated: float, h_max: float) -> dict:
    """The ``[capacity]`` table of a mast of rated load ``rated`` kg and ``h_max`` mm: the rule
    in words and :func:`capacity_chart` (the catalogue's builds and the kept masts alike)."""
    return {"rule": f"rated load up to {DERATING_HEIGHT:g} mm, above Q_rated x "
                    f"{DERATING_HEIGHT:g} / h rounded down to {LOAD_STEP:g} kg",
            "chart": capacity_chart(rated, h_max)}


def capacity_at(rated: float, height: float) -> float:
    """Q(h), kg: the rule of the module docstring at fork height ``height`` mm."""
    if height <= DERATING_HEIGHT:
        return rated
    return math.floor(rated * DERATING_HEIGHT / height / LOAD_STEP + 1e-9) * LOAD_STEP


def capacity_chart(rated: float, h_max: float) -> list[list[float]]:
    """[[height_mm, load_kg], ...]: each row allows its load up to its height (ascending)."""
    rows = [min(DERATING_HEIGHT, h_max)]
    h = DERATING_HEIGHT + CHART_STEP
    while h < h_max:
        rows.append(h)
        h += CHART_STEP
    if rows[-1] < h_max:
        rows.append(h_max)
    return [[r, capacity_at(rated, r)] for r in rows]


def allowed_load(chart: list, height: float) -> float | None:
    """The load (kg) the chart allows at ``height`` mm (None above its last row)."""
    for h, q in chart:
        if height <= h + 1e-9:
            return float(q)
    return None


def entry(name: str) -> dict:
    """The ``mastsway masts --json`` entry of catalogue build ``name``."""
    b = catalogue_builds()[name]
    return {"name": name, "type": b["type"], "class": b["class"], "stages": len(SECTIONS[b["type"]]),
            "h_min": 0.0, "h_max": b["h_max"], "h_f": b.get("h_f"), "rated_load": b["rated_load"],
            "capacity": capacity_chart(b["rated_load"], b["h_max"]),
            "closed_height": b["closed_height"]}


class CapacityWarning(MastswayWarning):
    """A load above the capacity chart at that height (the mast is still simulated)."""


def warn_above_chart(source: str, chart: list, height: float, load: float) -> None:
    """Warn (``warnings``) when ``load`` kg at ``height`` mm is above the chart."""
    allowed = allowed_load(chart, height)
    if allowed is not None and load > allowed + 1e-9:
        warnings.warn(f"{source}: load {load:g} kg at {height:g} mm is above the capacity chart "
                      f"({allowed:g} kg there); simulated anyway", CapacityWarning, stacklevel=3)
