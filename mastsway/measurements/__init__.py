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
from importlib import import_module

_HOME = {"Recording": "recording", "SwayCharacteristics": "characteristics",
         "SwayExtraction": "preprocess", "characterize": "characteristics",
         "extract_sway": "preprocess", "read_recording": "io",
         "write_synthetic_recording": "synth"}

__all__ = sorted(_HOME)


def __getattr__(name: str):
    """The names above, imported from their module on first use: importing one module
    of the package (``characteristics`` for ``simulate``'s summary) does not import the
    readers, the pre-processing and the synthesiser with their scipy modules."""
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f"{__name__}.{_HOME[name]}"), name)
    globals()[name] = value
    return value
