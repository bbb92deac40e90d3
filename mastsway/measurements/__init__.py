"""mastsway.measurements: sway measurements (thesis chapter 5) and their characteristics.

* :func:`read_recording` (``io``) -- QTM 3D/6DOF TSV, C3D (ezc3d) or CSV ->
  :class:`Recording` (``recording``; positions mm, time s, NaN gaps);
* :func:`extract_sway` (``preprocess``) -- marker mapping, sway axis, gap filling,
  pull/release detection, pre-pull reference, resampling to 60 Hz, the 6 s fit
  window -> :class:`mastsway.trace.SwayTrace`;
* :func:`characterize` (``characteristics``) -- frequency, damping ratio (fit
  and log decrement, against amplitude), deflection, settling time (section 8.2);
* :func:`write_synthetic_recording` (``synth``) -- a simulation written as a
  QTM TSV recording, for tests and demos.
"""
from mastsway.measurements.characteristics import SwayCharacteristics, characterize
from mastsway.measurements.io import read_recording
from mastsway.measurements.preprocess import SwayExtraction, extract_sway
from mastsway.measurements.recording import Recording
from mastsway.measurements.synth import write_synthetic_recording

__all__ = ["Recording", "SwayCharacteristics", "SwayExtraction", "characterize",
           "extract_sway", "read_recording", "write_synthetic_recording"]
