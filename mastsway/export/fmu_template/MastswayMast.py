"""FMI 2.0 co-simulation slave of a mastsway mast (built by ``mastsway fmu``; pythonfmu).

Needs on the target machine: Python >= 3.11 with mastsway (and its dependencies:
numpy, scipy, numba, ...) and pythonfmu importable.  The configuration
(height, load, parameters, model file, ``--set`` overrides) sits beside this
file in the FMU's resources.  See :mod:`mastsway.export.cosim` for the semantics.
"""
import json
from pathlib import Path

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

CONFIG = "mastsway_fmu.json"


class MastswayMast(Fmi2Slave):
    author = "mastsway"
    description = "Planar rigid multibody forklift mast (mastsway), nonlinear, stepped by mastsway's integrator"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        from mastsway.export.fmu import release_runtime_at_exit

        release_runtime_at_exit(Path(self.resources).parent)    # pythonfmu's exit-time heap corruption
        self.config = json.loads((Path(self.resources) / CONFIG).read_text(encoding="utf-8"))
        cfg = self.config
        self.pull = 0.0
        self.base_x_accel = 0.0
        self.register_variable(Real("pull", causality=Fmi2Causality.input, description="pull force [N]"))
        self.register_variable(Real("base_x_accel", causality=Fmi2Causality.input,
                                    description="reach carriage x acceleration [mm/s^2]"))
        for name, value in {**cfg["parameters"], "load": cfg["load"], "rtol": cfg["rtol"]}.items():
            setattr(self, name, float(value))
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, description=cfg["units"][name]))
        for name in cfg["outputs"]:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output, description=cfg["units"][name]))
        self._core = None

    def exit_initialization_mode(self):
        from mastsway.export.fmu import start_cosimulation

        values = {n: getattr(self, n) for n in self.config["parameters"]}
        self._core = start_cosimulation(self.config, Path(self.resources), values, self.load, self.rtol)
        self._publish()

    def do_step(self, current_time, step_size):
        self._core.step(current_time, step_size, self.pull, self.base_x_accel)
        self._publish()
        return True

    def _publish(self):
        for name, value in self._core.outputs().items():
            setattr(self, name, value)
