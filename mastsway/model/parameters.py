"""The model's parameter sets: which torsion stiffness and damping values a configuration uses.

The values themselves are :class:`~mastsway.model.torsion.Parameters` (kappa_i, c_i of every
revolute joint, re-exported here).  File units: kappa in N mm/rad, c in N mm s/rad (thesis Tables 6.1, 7.2).  A
mast with N revolute joints (j1 the mast frame on the reach carriage, then
the stages, then the fork carriage) has kappa1..kappaN and c1..cN; the
thesis' Triplex has N = 4.

Parameter sets are named tables of ``[parameters]`` in the model file
(``table-6.1``, ``table-7.2``: a list of per-configuration entries) or a
parameter-set file::

    # a parameter-set TOML (e.g. saved by ``mastsway tune``), every parameter given
    [parameter_set]
    format = 1
    [parameters]
    kappa1 = 4.0e9      # N mm/rad
    c1 = 1.0            # N mm s/rad
    ...

(:mod:`mastsway.model.parameter_set` reads and writes them).
"""
from __future__ import annotations

from pathlib import Path

from mastsway.errors import MastswayInputError
from mastsway.model.loader import MastModel
from mastsway.model.parameter_set import read_parameter_set
from mastsway.model.torsion import Parameters, is_parameter_name, names_of, parameter_names

__all__ = ["Parameters", "is_parameter_name", "names_of", "parameter_names", "named_sets", "table_7_2",
           "resolve_parameters"]


def named_sets(model: MastModel) -> list[str]:
    """The parameter sets of the model file, as named on the command line (table-6.1, ...), and
    ``physical`` (:mod:`mastsway.model.joint_model`) for a mast build."""
    return [k.replace("_", "-").replace("table-6-1", "table-6.1").replace("table-7-2", "table-7.2")
            for k in model.data["parameters"]] + (["physical"] if "build" in model.data else [])


def parameter_set_label(model: MastModel, name: str | None) -> str:
    """The parameter set ``name`` (None: the model's default) as the command line names it,
    e.g. ``table-6.1``, ``table-7.2`` or the file's name; ``--set`` overrides are appended."""
    if name and (name.lower().endswith(".toml") or Path(name).is_file()):
        label = str(name)
    else:
        key = _key(name or model.data.get("mast", {}).get("default_parameters", "table_6_1"))
        label = next((n for n in named_sets(model) if _key(n) == key), key)
    if model.parameter_overrides:
        label += " with " + ", ".join(f"{k}={v:g}" for k, v in model.parameter_overrides.items())
    return label


def _key(name: str) -> str:
    return name.replace("-", "_").replace(".", "_").lower()


def _from_table(model: MastModel, key: str, label: str, height: float, load: float) -> Parameters:
    entry = model.data["parameters"][key]
    if isinstance(entry, dict):
        return Parameters(tuple(entry["kappa"]), tuple(entry["c"]))
    for row in entry:
        if abs(row["height"] - height) < 0.5 and abs(row["load"] - load) < 0.5:
            return Parameters(tuple(row["kappa"]), tuple(row["c"]))
    have = ", ".join(f"{r['height']:g} mm/{r['load']:g} kg" for r in entry)
    raise MastswayInputError.of("params", label, f"no entry for height={height:g} mm, "
                                f"load={load:g} kg (the table has {have})")


def table_7_2(model: MastModel, height: float, load: float) -> Parameters:
    """The Table 7.2 fit for (height mm, load kg); kappa4, c4 from Table 6.1."""
    if "table_7_2" not in model.data["parameters"]:
        raise MastswayInputError.of("params", "table-7.2", f"{model.source} has no Table 7.2 (the thesis mast has)")
    return _from_table(model, "table_7_2", "table-7.2", height, load)


def resolve_parameters(model: MastModel, name: str | None, height: float, load: float) -> Parameters:
    """The named parameter set, a parameter-set file, or the model's default; plus ``--set`` overrides."""
    default = model.data.get("mast", {}).get("default_parameters", "table_6_1")
    if name and (name.lower().endswith(".toml") or Path(name).is_file()):
        base = read_parameter_set(name, model.parameter_names).parameters()
    elif _key(name or default) == "physical":
        from mastsway.model.joint_model import joint_parameters

        base = joint_parameters(model.data, height, load)
    else:
        key = _key(name or default)
        if key not in model.data["parameters"]:
            raise MastswayInputError.of("params", repr(name), f"unknown parameter set (known: "
                                        f"{', '.join(named_sets(model))}, or a parameter-set .toml file)")
        base = _from_table(model, key, name or default, height, load)
    return Parameters.from_dict(model.parameter_overrides, base)
