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

from mastsway.errors import MastswayInputError
from mastsway.model.loader import load_model
from mastsway.model.parameters import Parameters, resolve_parameters
from mastsway.model.system import build_system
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
    """The JSON configuration an FMU carries (validated by building the system once and
    solving its equilibrium before the pull, which must be stable)."""
    if rtol is not None and not (isinstance(rtol, (int, float)) and 0 < rtol <= MAX_RTOL):
        raise MastswayInputError(f"--rtol {rtol:g}: the integrator's relative tolerance must be a number > 0 "
                                 f"and <= {MAX_RTOL:g} (the model's [solver].rtol obeys the same bound)")
    model = load_model(model_file, list(sets))
    system = build_system(model, height, load)
    parameters = resolve_parameters(model, params, height, load)
    check_stable(model, system, parameters, sets)
    units = {n: ("N mm/rad" if n.startswith("kappa") else "N mm s/rad") for n in parameters.names}
    markers = list(system.markers)
    joints = [c for c in system.coordinate_names if c.startswith("theta")]
    units.update({"load": "kg", "rtol": "integrator relative tolerance", "base_x": "reach carriage x [mm]"})
    units.update({m: f"{m} x deflection relative to the reach carriage [mm]" for m in markers})
    units.update({j: "joint angle [rad]" for j in joints})
    return {"height": float(height), "load": float(load), "parameters": parameters.as_dict(), "sets": list(sets),
            "rtol": float(rtol if rtol is not None else system.solver["rtol"]),
            "outputs": markers + joints + ["base_x"], "units": units}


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
    from pythonfmu import FmuBuilder

    out = Path(out)
    if out.suffix != ".fmu":
        raise MastswayInputError(f"--out {out}: an FMU file name must end in .fmu")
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

    model = load_model(resources / config["model_file"], config["sets"])
    system = build_system(model, config["height"], float(load))
    base = Parameters.from_dict(config["parameters"], resolve_parameters(model, None, config["height"], load))
    return MastCoSimulation(system, Parameters.from_dict(values, base), rtol)
