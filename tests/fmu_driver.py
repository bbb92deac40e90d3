"""Run an FMU with FMPy in a child process.

``python fmu_driver.py FMU INPUT.npy OUT.npy STOP DT [NAME=VALUE ...]`` (start values).

pythonfmu's runtime embeds the running Python.  The result is saved and the process
leaves with os._exit(0), skipping the finalisation (a guard kept from before the slave
avoided pythonfmu's exit-time heap corruption, PythonFMU issue #228; see
test_fmpy_simulate_of_the_fmu_exits_cleanly for a normal exit).
"""
import os
import sys

import fmpy
import numpy as np

fmu, inputs, out, stop, dt = sys.argv[1:6]
start = {k: float(v) for k, v in (a.split("=") for a in sys.argv[6:])}
result = fmpy.simulate_fmu(fmu, start_time=0.0, stop_time=float(stop), output_interval=float(dt),
                           input=np.load(inputs), start_values=start)
np.save(out, result)
sys.stdout.flush()
os._exit(0)
