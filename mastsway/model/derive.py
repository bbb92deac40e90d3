"""Derive the heavier mast classes from the thesis mast by stated rules (writes the library files).

The thesis gives numbers for one mast only, the 1.6 t Triplex HiLo at 11 m.
The classes 2.0t, 2.0t HD and 2.5t of Table 1.1 are derived from it; every
rule below is an ASSUMPTION, written into the generated file's header:

* **Sections** scale with the rated load: a class of capacity ratio
  r = rated / 1600 kg has section masses x ``mass_ratio`` and section
  inertias x ``mass_ratio * z_scale**2`` (a longer, heavier box of the same
  shape); the fork carriage scales like the sections.
* **Lengths**: the sections are stretched along z by ``z_scale`` (all
  z coordinates of bodies, joints, rollers, chains, markers and the free-lift
  height; x and y stay), so that at the class's highest Table 1.1 height the
  roller overlap stays at least the thesis' 491 mm.  Chain lengths L0 scale
  with their geometry (L0 / geometric length kept).
* **Stiffness**: the default (Table 6.1-like) joint stiffness scales with
  ``stiffness_ratio`` (a stiffer section and roller arrangement), so that the
  heavier mast at its height sways like the thesis mast: stable and lightly
  damped at every height and load of the class (tests check it).
* **Capacity chart**: the catalogue's rule (mastsway/model/catalogue.py) for
  the class's rated load and highest height.
* **Heights**: Table 1.1 lost its column alignment; the assignment below is
  one that matches the number of classes offering each height exactly, with
  each class a run of heights: 1.6t 4400-9500 (plus the thesis' 11000, "not
  yet on the market"), 2.0t 4800-10500, 2.0t HD 4800, 5400, 10000, 10500,
  2.5t 10000-12500.

Run ``python -m mastsway.model.derive`` to regenerate
``mastsway/data/masts/triplex-hilo-{2.0t,2.0t-hd,2.5t}.toml``.
"""
from __future__ import annotations

import copy
import math
import tomllib
from importlib import resources
from pathlib import Path

BASE = "triplex-hilo-1.6t"
CLASSES = {
    # name: class, rated load kg, mass ratio, stiffness ratio, z scale, Table 1.1 heights
    "triplex-hilo-2.0t": ("2.0t", 2000.0, 1.2, 1.3, 1.0,
                          [4800.0, 5400.0, 5700.0, 6300.0, 7000.0, 8000.0, 8500.0, 9000.0, 9500.0,
                           10000.0, 10500.0]),
    "triplex-hilo-2.0t-hd": ("2.0t HD", 2000.0, 1.35, 1.6, 1.0, [4800.0, 5400.0, 10000.0, 10500.0]),
    "triplex-hilo-2.5t": ("2.5t", 2500.0, 1.5, 1.9, 1.18,
                          [10000.0, 10800.0, 11000.0, 11500.0, 12000.0, 12500.0]),
}
SECTIONS = ("mast_frame", "middle_guide", "inner_guide", "forks")


def _scale_point(p, z):
    return [p[0], p[1], p[2], p[3] * z] if isinstance(p[0], str) else [p[0], p[1], p[2] * z]


def _length(segments) -> float:
    return sum(math.dist(a[1:], b[1:]) for a, b in segments)


def derive(base: dict, klass: str, rated: float, mass_ratio: float, stiffness_ratio: float,
           z: float, heights: list[float], name: str) -> dict:
    """The model data of a derived class (file units)."""
    d = copy.deepcopy(base)
    d["mast"].update(name=name, description=f"Triplex HiLo {klass} (derived from the thesis mast)",
                     **{"class": klass}, rated_load=rated, heights=heights)
    for b, body in d["bodies"].items():
        body["cm"] = _scale_point(body["cm"], z)
        if b in SECTIONS:
            body["mass"] = round(body["mass"] * mass_ratio, 3)
            body["inertia_y"] = float(f"{body['inertia_y'] * mass_ratio * z * z:.4g}")
    for joint in d["joints"].values():
        joint["location"] = _scale_point(joint["location"], z)
    d["rollers"] = {k: v * z for k, v in d["rollers"].items()}
    lift = d["lift"]
    lift["h_f"] *= z
    lift["d_max"] *= z
    lift["h_max"] = max(heights)
    for chain in d["chains"].values():
        ratio = chain["L0"] / _length(chain["segments"])
        chain["segments"] = [[_scale_point(a, z), _scale_point(b, z)] for a, b in chain["segments"]]
        chain["L0"] = round(ratio * _length(chain["segments"]), 4)
    d["markers"] = {k: _scale_point(v, z) for k, v in d["markers"].items()}
    d["pull"]["point"] = _scale_point(d["pull"]["point"], z)
    t61 = d["parameters"]["table_6_1"]
    d["parameters"] = {"table_6_1": {"kappa": [k * stiffness_ratio for k in t61["kappa"]], "c": t61["c"]}}
    for key in ("parameter_analysis", "parameter_spaces", "test_matrix"):
        d.pop(key, None)
    from mastsway.model.catalogue import capacity_table

    d["capacity"] = capacity_table(rated, lift["h_max"])   # the catalogue's rule
    return d


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(type(v))


def dumps(data: dict, prefix: str = "") -> str:
    """TOML text of nested tables (scalars and lists first, then sub-tables; lists of tables)."""
    lines, tables = [], []
    for k, v in data.items():
        key = f'"{k}"' if " " in k else k
        if isinstance(v, dict) and k != "torsion":
            tables.append((key, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            tables.append((key, v))
        else:
            lines.append(f"{key} = {_value(v)}")
    out = "\n".join(lines) + ("\n" if lines else "")
    for key, v in tables:
        full = f"{prefix}{key}"
        if isinstance(v, list):
            for item in v:
                out += f"\n[[{full}]]\n" + dumps(item, full + ".")
        else:
            out += f"\n[{full}]\n" + dumps(v, full + ".")
    return out


def header(name: str) -> str:
    doc = __doc__.split("* **Sections**")[1].split("Run ``python")[0]
    body = "\n".join("# " + line if line else "#" for line in ("* **Sections**" + doc).strip().splitlines())
    return (f"# mastsway model file: built-in mast {name}, DERIVED from {BASE} (the thesis mast)\n"
            f"# by mastsway/model/derive.py (python -m mastsway.model.derive).  Every number that\n"
            f"# differs from the thesis mast is an ASSUMPTION made by these rules:\n#\n{body}\n\n")


def main() -> None:
    from mastsway.files.outputs import write_text

    folder = Path(str(resources.files("mastsway").joinpath("data/masts")))
    base = tomllib.loads((folder / f"{BASE}.toml").read_text())
    for name, (klass, rated, mr, sr, z, heights) in CLASSES.items():
        data = derive(base, klass, rated, mr, sr, z, heights, name)
        write_text(folder / f"{name}.toml", header(name) + dumps(data))
        print(f"wrote {folder / name}.toml")


if __name__ == "__main__":
    main()
