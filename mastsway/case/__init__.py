"""The case: a typed mast, its operating point, parameter values, solver settings and experiment.

:class:`Case` is built once (:meth:`Case.from_files`), validated then, and passed on frozen;
see docs/architecture.md.
"""
from mastsway.case.case import Case, check_script
from mastsway.case.experiment import Experiment
from mastsway.case.mast import Mast
from mastsway.case.parameter_values import ParameterValues
from mastsway.case.solver_settings import SolverSettings

__all__ = ["Case", "Experiment", "Mast", "ParameterValues", "SolverSettings", "check_script"]
