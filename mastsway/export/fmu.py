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
``base_x`` (mm).

The target machine needs: Python (the version the FMU was built with, 3.11+)
with mastsway and its dependencies installed and pythonfmu importable (its
runtime library, shipped inside the FMU, embeds that Python); binaries for the
platforms of the pythonfmu wheel (linux64, win64).
"""
from __future__ import annotations

import json
import shutil
import tempfile
from importlib import resources as pkg_resources
from pathlib import Path

from mastsway.case import Case
from mastsway.errors import MastswayInputError
from mastsway.outputs import check_output_file, staged_file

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
    from mastsway.inputs import read_text

    return read_text(model_file, what="model file")


def fmu_config(model_file: str | None, sets, height: float, load: float, params: str | None,
               rtol: float | None) -> dict:
    """The JSON configuration an FMU carries (validated by building the system once)."""
    if rtol is not None and not (isinstance(rtol, (int, float)) and 0 < rtol <= MAX_RTOL):
        raise MastswayInputError(f"--rtol {rtol:g}: the integrator's relative tolerance must be a number > 0 "
                                 f"and <= {MAX_RTOL:g} (the model's [solver].rtol obeys the same bound)")
    case = Case.from_files(model_file, height=height, load=load, sets=tuple(sets), params=params)
    system, parameters = case.system(), case.resolved_parameters()
    units = {n: ("N mm/rad" if n.startswith("kappa") else "N mm s/rad") for n in parameters.names}
    markers = list(system.markers)
    joints = [c for c in system.coordinate_names if c.startswith("theta")]
    units.update({"load": "kg", "rtol": "integrator relative tolerance", "base_x": "reach carriage x [mm]"})
    units.update({m: f"{m} x deflection relative to the reach carriage [mm]" for m in markers})
    units.update({j: "joint angle [rad]" for j in joints})
    return {"height": float(height), "load": float(load), "parameters": parameters.as_dict(), "sets": list(sets),
            "rtol": float(rtol if rtol is not None else system.solver["rtol"]),
            "outputs": markers + joints + ["base_x"], "units": units}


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
    with tempfile.TemporaryDirectory(prefix="mastsway_fmu_") as tmp, staged_file(out, "--out") as fmu_file:
        tmp = Path(tmp)
        shutil.copy(pkg_resources.files("mastsway").joinpath(f"export/fmu_template/{SLAVE}"), tmp / SLAVE)
        (tmp / MODEL_FILE).write_text(_model_text(model_file))
        (tmp / CONFIG).write_text(json.dumps(config, indent=1))
        # an existing .fmu file as dest: the builder writes that file (our exclusive temporary one)
        FmuBuilder.build_FMU(tmp / SLAVE, dest=fmu_file, project_files=[tmp / MODEL_FILE, tmp / CONFIG])
    return out


def start_cosimulation(config: dict, resources: Path, values: dict, load: float, rtol: float):
    """The slave's mast (called by the FMU at the end of its initialisation)."""
    from mastsway.export.cosim import MastCoSimulation

    case = Case.from_files(resources / config["model_file"], height=config["height"], load=float(load),
                           sets=tuple(config["sets"]))
    case = case.with_parameters(case.parameters.with_values(config["parameters"]).with_values(values))
    return MastCoSimulation(case.system(), case.resolved_parameters(), rtol)
