"""Exports for truck and controls engineers: state-space models, LPV families, FMUs, shaped commands."""
