"""The built-in masts: TOML model files shipped in ``mastsway/data/masts/`` (copy one to start).

``triplex-hilo-1.6t`` is the thesis mast (thesis-mast.toml plus keys marked
``# MASTSWAY``) and the default.
"""
from __future__ import annotations

import tomllib
from functools import lru_cache
from importlib import resources

from mastsway.errors import MastswayInputError

DEFAULT_MAST = "triplex-hilo-1.6t"


def mast_names() -> list[str]:
    """Names of the built-in masts, sorted."""
    folder = resources.files("mastsway").joinpath("data/masts")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def builtin_mast_text(name: str | None) -> tuple[str, str]:
    """(TOML text, source label) of a built-in mast or catalogue build; None is the default (thesis) mast."""
    name = name or DEFAULT_MAST
    if name not in mast_names():
        from mastsway.model.catalogue import build_names

        if name in build_names():
            return build_text(name), f"catalogue build {name}"
        raise MastswayInputError.of("mast", repr(name), f"unknown mast (built in: {', '.join(mast_names())}; "
                                                        f"catalogue builds: `mastsway masts`)")
    text = resources.files("mastsway").joinpath(f"data/masts/{name}.toml").read_text()
    return text, f"built-in mast {name}"


def catalogue() -> list[dict]:
    """One entry per built-in mast: name, type, class, stages, h_min, h_max (mm), rated_load (kg), heights (mm)."""
    out = []
    for name in mast_names():
        data = tomllib.loads(builtin_mast_text(name)[0])
        mast, lift = data.get("mast", {}), data["lift"]
        stages = sum(1 for j in data["joints"].values() if j.get("slide") == "stage") + 1
        out.append({"name": name, "type": mast.get("type"), "class": mast.get("class"), "stages": stages,
                    "h_min": float(lift["h_min"]), "h_max": float(lift["h_max"]),
                    "rated_load": float(mast.get("rated_load", 0.0)),
                    "heights": [float(h) for h in mast.get("heights", [lift["h_max"]])],
                    "description": mast.get("description", "")})
    return out


@lru_cache(maxsize=256)
def build_text(name: str) -> str:
    """The generated model file of catalogue build ``name`` (what ``mastsway masts --show`` prints)."""
    from mastsway.model.catalogue import generated_model
    from mastsway.model.derive import dumps

    data = generated_model(name)
    return (f"# mastsway model file: catalogue build {name}, GENERATED from its [build] description by\n"
            f"# mastsway/model/build.py (rules: its docstring and docs/catalogue.md).  [capacity] is its\n"
            f"# chart (mastsway/model/catalogue.py), [joint_model] the calibrated constants of the\n"
            f"# physical joint model (mastsway/model/joint_model.py), its default parameter set.\n\n"
            + dumps(data))
