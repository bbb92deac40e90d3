"""A family of linear models over a grid of (height, load): an LPV model from a parameter map.

Each grid point is linearised (:func:`~mastsway.export.statespace.linear_model`)
with the parameters the campaign map predicts there (as ``mastsway predict``
does).  The states are the physical coordinates (theta1..theta4, s4 and their
rates, deviations from each point's own equilibrium), the same at every point,
so the matrices A, B, C, D can be interpolated entrywise over the grid
(:meth:`LinearFamily.interpolate`, bilinear).  Modal quantities are made
consistent across the grid: the undamped modes (eigenvectors of M^-1 K, taken
from A) are tracked from point to point by their modal assurance criterion
(MAC) with the previous point and signed so that they correlate positively
with it (the first point: largest marker amplitude positive).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from mastsway.export.statespace import LinearModel, linear_model, modal_properties
from mastsway.model.loader import MastModel
from mastsway.model.parameters import Parameters, resolve_parameters
from mastsway.model.system import build_system


@dataclass
class LinearFamily:
    """models[i][k] at (heights[i] mm, loads[k] kg); outside[i][k]: why that point is
    extrapolated from the map, or None; mode_shapes (nh, nm, modes, markers): marker x
    amplitudes of the undamped modes (largest 1), tracked and signed across the grid."""

    heights: np.ndarray
    loads: np.ndarray
    models: list
    outside: list
    mode_shapes: np.ndarray
    map_file: str = ""

    def stacked(self, name: str) -> np.ndarray:
        """(nh, nm, ...) array of one matrix (A, B, C or D) over the grid."""
        return np.array([[getattr(m, name) for m in row] for row in self.models])

    def modal(self) -> tuple[np.ndarray, np.ndarray]:
        """(frequencies Hz, damping ratios) (nh, nm, n_coordinates), NaN where a mode is overdamped."""
        n = self.models[0][0].A.shape[0] // 2
        f = np.full((len(self.heights), len(self.loads), n), np.nan)
        z = np.full_like(f, np.nan)
        for i, row in enumerate(self.models):
            for k, m in enumerate(row):
                f[i, k, :m.frequencies.size] = m.frequencies
                z[i, k, :m.frequencies.size] = m.damping_ratios
        return f, z

    @property
    def extrapolated(self) -> np.ndarray:
        """(nh, nm) bool: the map is extrapolated at that point."""
        return np.array([[o is not None for o in row] for row in self.outside])

    def interpolate(self, height: float, load: float) -> LinearModel:
        """The model at (height mm, load kg) by bilinear interpolation of A, B, C, D over the grid."""
        base = self.models[0][0]
        mats = {}
        for name in ("A", "B", "C", "D"):
            grid = self.stacked(name)
            axes = [a for a, n in ((self.heights, 0), (self.loads, 1)) if len(a) > 1]
            values = grid.reshape([len(a) for a in axes] + list(grid.shape[2:]))
            point = [v for v, a in ((height, self.heights), (load, self.loads)) if len(a) > 1]
            mats[name] = RegularGridInterpolator(axes, values)(np.array([point]))[0] if axes else grid[0, 0]
        freq, zeta = modal_properties(mats["A"])
        return LinearModel(mats["A"], mats["B"], mats["C"], mats["D"], base.states, base.state_units,
                           base.inputs, base.input_units, base.outputs, base.output_units, float(height),
                           float(load), {}, {}, freq, zeta)

    def save(self, path) -> None:
        """A, B, C, D (nh, nm, ...), grid, modal quantities and flags; format by suffix."""
        from mastsway.export.files import write_arrays

        base = self.models[0][0]
        freq, zeta = self.modal()
        meta = {**base.metadata(), "format": "mastsway-lpv-family", "map": self.map_file,
                "grid": "A[i, k] is the model at heights[i], loads[k]; interpolate entrywise",
                "parameters": [[m.parameters for m in row] for row in self.models],
                "equilibrium": [[m.equilibrium for m in row] for row in self.models],
                "extrapolated_reason": self.outside, "markers": base.outputs[:self.mode_shapes.shape[-1]]}
        for key in ("height_mm", "load_kg", "frequencies_hz", "damping_ratios"):
            meta.pop(key, None)
        write_arrays(path, {"A": self.stacked("A"), "B": self.stacked("B"), "C": self.stacked("C"),
                            "D": self.stacked("D"), "heights": self.heights, "loads": self.loads,
                            "frequencies": freq, "damping_ratios": zeta, "mode_shapes": self.mode_shapes,
                            "extrapolated": self.extrapolated.astype(float)}, meta)


def undamped_marker_shapes(model: LinearModel, markers: list[str]) -> np.ndarray:
    """(modes, markers) marker x amplitudes of the undamped modes (eig of M^-1 K from A), ascending."""
    n = model.A.shape[0] // 2
    lam, vec = np.linalg.eig(-model.A[n:, :n])
    order = np.argsort(lam.real)
    rows = [model.outputs.index(m) for m in markers]
    amp = (model.C[rows, :n] @ vec[:, order].real).T
    return amp / np.abs(amp).max(axis=1, keepdims=True)


def track(shapes: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
    """Reorder and sign ``shapes`` (modes, markers) to match ``previous`` by MAC (None: largest entry +)."""
    if previous is None:
        idx = np.abs(shapes).argmax(axis=1)
        return shapes * np.sign(shapes[np.arange(len(shapes)), idx])[:, None]
    mac = (previous @ shapes.T) ** 2 / np.outer((previous ** 2).sum(1), (shapes ** 2).sum(1))
    order = []
    for i in range(len(previous)):
        free = [j for j in np.argsort(-mac[i]) if j not in order]
        order.append(free[0])
    out = shapes[order]
    signs = np.sign(np.sum(out * previous, axis=1))
    signs[signs == 0] = 1.0
    return out * signs[:, None]


def linear_family(model: MastModel, parameter_map, heights, loads, params: str | None = None,
                  inputs=None, outputs=None, map_file: str = "") -> LinearFamily:
    """Linear models on the grid heights x loads (mm, kg) with parameters from ``parameter_map``."""
    heights = np.array(sorted(set(float(h) for h in heights)))
    loads = np.array(sorted(set(float(m) for m in loads)))
    models, outside, shapes = [], [], []
    previous = None
    for h in heights:
        row, why, srow = [], [], []
        for m in loads:
            parameters = Parameters.from_dict(parameter_map.predict(h, m), resolve_parameters(model, params, h, m))
            lm = linear_model(build_system(model, h, m), parameters, inputs, outputs)
            markers = [o for o, u in zip(lm.outputs, lm.output_units) if u == "mm"]
            s = track(undamped_marker_shapes(lm, markers), previous) if markers else np.zeros((0, 0))
            previous = s if markers else None
            row.append(lm)
            why.append(parameter_map.outside(h, m))
            srow.append(s)
        previous = srow[0] if srow and srow[0].size else None    # next row starts from this row's first
        models.append(row)
        outside.append(why)
        shapes.append(srow)
    return LinearFamily(heights, loads, models, outside, np.array(shapes), map_file)
