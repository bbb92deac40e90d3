"""Build an FMI 2.0 co-simulation FMU of the nonlinear mast with pythonfmu.

The FMU holds a thin slave class (``fmu_template/MastswayMast.py``) and, in
its resources, the model file and a JSON configuration (height, load,
parameters, ``--set`` overrides, tolerance).  Its slave imports mastsway and
runs :class:`~mastsway.export.cosim.MastCoSimulation`: mastsway's own
Rosenbrock integrator between communication points.

FMI variables: inputs ``pull`` (N) and ``base_x_accel`` (mm/s^2), held over
each communication step; parameters (fixed) ``kappa1..``, ``c1..`` (N mm/rad,
N mm s/rad), ``load`` (kg), ``rtol``; outputs every marker's deflection (mm,
x relative to the reach carriage minus time 0), ``theta1..`` (rad) and
``base_x`` (mm).  Each Real declares its unit (``<UnitDefinitions>``: N, mm, mm/s2, rad, kg,
N.mm/rad, N.mm.s/rad, with their SI factors) and the outputs are the model structure's
initial unknowns, which pythonfmu does not write (:func:`complete_model_description`).

The target machine needs: Python (the version the FMU was built with, 3.11+)
with mastsway and its dependencies installed and pythonfmu importable (its
runtime library, shipped inside the FMU, embeds that Python); binaries for the
platforms of the pythonfmu wheel (linux64, win64).
"""
from __future__ import annotations

import io
import json
import shutil
import tempfile
import zipfile
from importlib import resources as pkg_resources
from pathlib import Path

from mastsway.case import Case
from mastsway.errors import MastswayInputError
from mastsway.model.torsion import Parameters
from mastsway.files.outputs import check_output_file, write_bytes

CONFIG = "mastsway_fmu.json"
MODEL_FILE = "model.toml"
SLAVE = "MastswayMast.py"
#: the loosest integrator tolerance an FMU accepts (as the model file's solver.rtol)
MAX_RTOL = 1e-2


def _model_text(model_file: str | None) -> str:
    """The model file's text (a built-in mast's for None or ``mast:NAME``)."""
    if model_file is None or str(model_file).startswith("mast:"):
        from mastsway.model.library import builtin_mast_text

        return builtin_mast_text(None if model_file is None else str(model_file)[5:])[0]
    from mastsway.files.inputs import read_text

    return read_text(model_file, what="model file")


def fmu_config(model_file: str | None, sets, height: float, load: float, params: str | None,
               rtol: float | None) -> dict:
    """The JSON configuration an FMU carries (validated by building the system once and
    solving its equilibrium before the pull, which must be stable)."""
    if rtol is not None and not (isinstance(rtol, (int, float)) and 0 < rtol <= MAX_RTOL):
        raise MastswayInputError(f"--rtol {rtol:g}: the integrator's relative tolerance must be a number > 0 "
                                 f"and <= {MAX_RTOL:g} (the model's [solver].rtol obeys the same bound)")
    case = Case.from_files(model_file, height=height, load=load, sets=tuple(sets), params=params)
    system, parameters = case.system(), case.resolved_parameters()
    check_stable(case.model(), system, parameters, sets)
    units = {n: ("N mm/rad" if n.startswith("kappa") else "N mm s/rad") for n in parameters.names}
    markers = list(system.markers)
    joints = [c for c in system.coordinate_names if c.startswith("theta")]
    units.update({"load": "kg", "rtol": "integrator relative tolerance", "base_x": "reach carriage x [mm]"})
    units.update({m: f"{m} x deflection relative to the reach carriage [mm]" for m in markers})
    units.update({j: "joint angle [rad]" for j in joints})
    unit = {n: ("N.mm/rad" if n.startswith("kappa") else "N.mm.s/rad") for n in parameters.names}
    unit.update({"pull": "N", "base_x_accel": "mm/s2", "load": "kg", "base_x": "mm"})
    unit.update({m: "mm" for m in markers} | {j: "rad" for j in joints})
    return {"height": float(height), "load": float(load), "parameters": parameters.as_dict(), "sets": list(sets),
            "rtol": float(rtol if rtol is not None else system.solver["rtol"]),
            "outputs": markers + joints + ["base_x"], "units": units, "unit": unit}


#: FMI 2.0 unit definitions (SI base-unit exponents and the factor to SI) of the FMU's units
UNITS = {"N": {"kg": "1", "m": "1", "s": "-2"},
         "mm": {"m": "1", "factor": "0.001"},
         "mm/s2": {"m": "1", "s": "-2", "factor": "0.001"},
         "rad": {"rad": "1"},
         "kg": {"kg": "1"},
         "N.mm/rad": {"kg": "1", "m": "2", "s": "-2", "rad": "-1", "factor": "0.001"},
         "N.mm.s/rad": {"kg": "1", "m": "2", "s": "-1", "rad": "-1", "factor": "0.001"}}


def complete_model_description(xml: bytes, unit: dict[str, str]) -> bytes:
    """pythonfmu's modelDescription.xml with what FMI 2.0 asks for and pythonfmu does not write:
    a ``unit`` on every Real (``unit``: variable -> unit name of :data:`UNITS`), the
    ``<UnitDefinitions>``, and ``<InitialUnknowns>`` listing the outputs (calculated in
    initialisation mode)."""
    from xml.etree import ElementTree as ET

    root = ET.fromstring(xml)
    variables = list(root.find("ModelVariables"))
    used = []
    for v in variables:
        name = unit.get(v.get("name"))
        if name is not None:
            v.find("Real").set("unit", name)
            used += [name] if name not in used else []
    definitions = ET.Element("UnitDefinitions")
    for name in used:
        ET.SubElement(ET.SubElement(definitions, "Unit", name=name), "BaseUnit", UNITS[name])
    after = [i for i, e in enumerate(root) if e.tag in ("ModelExchange", "CoSimulation")]
    root.insert(after[-1] + 1 if after else 0, definitions)
    structure = root.find("ModelStructure")
    if structure is None:
        structure = ET.SubElement(root, "ModelStructure")
    for old in structure.findall("InitialUnknowns"):
        structure.remove(old)
    unknowns = ET.Element("InitialUnknowns")
    for i, v in enumerate(variables, start=1):
        if v.get("causality") == "output":
            ET.SubElement(unknowns, "Unknown", index=str(i))
    position = [j for j, e in enumerate(structure) if e.tag in ("Outputs", "Derivatives")]
    structure.insert(position[-1] + 1 if position else 0, unknowns)
    ET.indent(root, "\t")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8")


def check_stable(model, system, parameters: Parameters, sets=()) -> None:
    """Refuse a mast whose equilibrium before the pull (the FMU's time 0) is not stable: its
    slave could not initialise, and an FMU importer rejects the FMU."""
    from mastsway.errors import NoEquilibriumError
    from mastsway.simulation.modes import pre_pull_equilibrium

    try:
        pre_pull_equilibrium(system, parameters)
    except NoEquilibriumError as exc:
        settings = f" with --set {' '.join(sets)}" if sets else ""
        raise NoEquilibriumError(f"{model.source}{settings}: no FMU: {exc}") from None


def build_fmu(out: str | Path, height: float, load: float, model_file: str | None = None, sets=(),
              params: str | None = None, rtol: float | None = None) -> Path:
    """Write the FMU to ``out`` (``.fmu``) and return its path."""
    from mastsway.errors import require_extra

    FmuBuilder = require_extra("pythonfmu", "fmu").FmuBuilder

    out = Path(out)
    if out.suffix != ".fmu":
        raise MastswayInputError.of("out", f"{out}", 'an FMU file name must end in .fmu')
    check_output_file(out, "--out")
    config = fmu_config(model_file, sets, height, load, params, rtol)
    config["model_file"] = MODEL_FILE
    with tempfile.TemporaryDirectory(prefix="mastsway_fmu_") as tmp:
        tmp = Path(tmp)
        shutil.copy(pkg_resources.files("mastsway").joinpath(f"export/fmu_template/{SLAVE}"), tmp / SLAVE)
        (tmp / MODEL_FILE).write_text(_model_text(model_file))
        (tmp / CONFIG).write_text(json.dumps(config, indent=1))
        built = Path(FmuBuilder.build_FMU(tmp / SLAVE, dest=tmp / "build", project_files=[tmp / MODEL_FILE,
                                                                                        tmp / CONFIG]))
        staged = io.BytesIO()
        with zipfile.ZipFile(built) as src, zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in src.infolist():
                data = src.read(item)
                if item.filename == "modelDescription.xml":
                    data = complete_model_description(data, config["unit"])
                dst.writestr(item, data)
        write_bytes(out, staged.getvalue(), "--out")
    return out


def start_cosimulation(config: dict, resources: Path, values: dict, load: float, rtol: float):
    """The slave's mast (called by the FMU at the end of its initialisation)."""
    from mastsway.export.cosim import MastCoSimulation

    case = Case.from_files(resources / config["model_file"], height=config["height"], load=float(load),
                           sets=tuple(config["sets"]))
    case = case.with_parameters(case.parameters.with_values(config["parameters"]).with_values(values))
    return MastCoSimulation(case.system(), case.resolved_parameters(), rtol)


_RELEASED: set[str] = set()


def release_runtime_at_exit(fmu_root: Path) -> bool:
    """Keep pythonfmu's runtime library (``fmu_root/binaries/...``) loaded and release its
    interpreter state from an ``atexit`` handler; True when the handler was registered.

    pythonfmu 0.7's Linux library holds a namespace-scope ``shared_ptr`` to its Python state
    and resets it again from a destructor function that ``_dl_fini`` runs after the C++
    static destructors at process exit: the second reset touches freed memory and glibc
    aborts later ("corrupted double-linked list", exit 134, e.g. in libgfortran's exit
    handler; PythonFMU issue #228).  Resetting it before exit (its exported
    ``finalizePythonInterpreter``) leaves both later resets on an empty pointer.  Only in
    a Python host (``sys.orig_argv`` set): in a C host the library started Python itself
    and runs the ``atexit`` handlers from that very reset.  Elsewhere (not Linux, no such
    symbol) nothing is done.
    """
    import atexit
    import ctypes
    import os
    import sys

    binaries = str(Path(fmu_root).resolve() / "binaries") + os.sep
    if not sys.platform.startswith("linux") or not getattr(sys, "orig_argv", None):
        return False
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
            mapped = {line.split(maxsplit=5)[-1].strip() for line in maps if binaries in line}
    except OSError:
        return False
    libraries = sorted(p for p in mapped if p.startswith(binaries) and p.endswith(".so"))
    if not libraries or libraries[0] in _RELEASED:
        return False
    try:      # a handle of our own: the library stays loaded (and the function valid) until exit
        release = ctypes.CDLL(libraries[0], mode=os.RTLD_NOLOAD).finalizePythonInterpreter
    except (OSError, AttributeError):
        return False
    release.restype, release.argtypes = None, []
    _RELEASED.add(libraries[0])
    atexit.register(release)      # ctypes releases the GIL during the call
    return True
