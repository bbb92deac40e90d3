"""A family of linear models over a grid of (height, load): an LPV model from a parameter map.

Each grid point is linearised (:func:`~mastsway.export.statespace.linear_model`)
with the parameters the campaign map predicts there (as ``mastsway predict``
does).  Two forms per point:

* physical: states theta1..thetaR, the free slides s_<joint> and their rates (deviations from that
  point's own equilibrium), the same names everywhere -- exact at the point;
* modal (``A_modal`` ...): the real modal form of :mod:`mastsway.export.modal`,
  modes matched from point to point by their modal assurance criterion (MAC)
  along the grid (rows of heights, each load in turn), every mode scaled to the
  same reference output (sign and phase fixed), ordered by frequency.  This is
  the form to interpolate: its blocks carry omega_n^2 and zeta omega_n, which vary
  smoothly; :meth:`LinearFamily.interpolate` does it bilinearly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import RegularGridInterpolator

from mastsway.errors import MastswayInputError
from mastsway.export.modal import ModalForm, modal_form
from mastsway.export.statespace import LinearModel, linear_model, modal_properties
from mastsway.case import Case
from mastsway.model.parameters import Parameters

MATRICES = ("A", "B", "C", "D")


@dataclass
class LinearFamily:
    """models[i][k] and modal[i][k] at (heights[i] mm, loads[k] kg); outside[i][k]: why the map is
    extrapolated at that point, or None."""

    heights: np.ndarray
    loads: np.ndarray
    models: list
    modal: list
    outside: list
    map_file: str = ""

    def stacked(self, name: str, modal: bool = False) -> np.ndarray:
        """(nh, nm, ...) array of one matrix (A, B, C or D), physical or modal, over the grid."""
        rows = self.modal if modal else self.models
        return np.array([[getattr(m, name) for m in row] for row in rows])

    def modal_quantities(self) -> tuple[np.ndarray, np.ndarray]:
        """(natural frequencies Hz, damping ratios) (nh, nm, oscillating modes) in tracked order."""
        lam = np.array([[m.eigenvalues[[k == "oscillating" for k in m.kinds]] for m in row] for row in self.modal])
        return np.abs(lam) / (2 * np.pi), -lam.real / np.abs(lam)

    @property
    def extrapolated(self) -> np.ndarray:
        """(nh, nm) bool: the map is extrapolated at that point."""
        return np.array([[o is not None for o in row] for row in self.outside])

    def interpolate(self, height: float, load: float) -> LinearModel:
        """The model (modal states) at (height mm, load kg), bilinear in the modal form."""
        for v, a, what in ((height, self.heights, "height"), (load, self.loads, "load")):
            if not a[0] <= v <= a[-1]:
                raise MastswayInputError(f"interpolate: {what} {v:g} is outside the family's grid "
                                         f"{a[0]:g}-{a[-1]:g}")
        axes = [a for a in (self.heights, self.loads) if a.size > 1]
        point = [v for v, a in ((height, self.heights), (load, self.loads)) if a.size > 1]
        mats = {}
        for name in MATRICES:
            grid = self.stacked(name, modal=True)
            values = grid.reshape([a.size for a in axes] + list(grid.shape[2:]))
            mats[name] = RegularGridInterpolator(axes, values)(np.array([point]))[0] if axes else grid[0, 0]
        base = self.models[0][0]
        freq, zeta = modal_properties(mats["A"])
        names = modal_state_names(self.modal[0][0])
        return LinearModel(mats["A"], mats["B"], mats["C"], mats["D"], names, ["modal"] * len(names),
                           base.inputs, base.input_units, base.outputs, base.output_units, float(height),
                           float(load), {}, {}, freq, zeta, freq * np.sqrt(np.clip(1 - zeta ** 2, 0.0, None)))

    def save(self, path) -> None:
        """Physical and modal A, B, C, D (nh, nm, ...), grid, modal quantities, flags; format by suffix."""
        from mastsway.export.files import write_arrays

        base = self.models[0][0]
        freq, zeta = self.modal_quantities()
        first = self.modal[0][0]
        meta = {**base.metadata(), "format": "mastsway-lpv-family", "version": 1, "map": self.map_file,
                "grid": "X[i, k] belongs to heights[i] (mm), loads[k] (kg); interpolate the *_modal matrices",
                "modal_states": modal_state_names(first),
                "modal_reference": [_row_name(base, r) for r in first.reference],
                "parameters": [[m.parameters for m in row] for row in self.models],
                "equilibrium": [[m.equilibrium for m in row] for row in self.models],
                "extrapolated_reason": self.outside,
                "warnings": [[m.warnings for m in row] for row in self.models]}
        for key in ("height_mm", "load_kg", "frequencies_hz", "damping_ratios", "damped_frequencies_hz",
                    "undamped_frequencies_hz"):
            meta.pop(key, None)
        arrays = {name: self.stacked(name) for name in MATRICES}
        arrays.update({f"{name}_modal": self.stacked(name, modal=True) for name in MATRICES})
        arrays.update({"heights": self.heights, "loads": self.loads, "frequencies": freq,
                       "damping_ratios": zeta, "extrapolated": self.extrapolated.astype(float)})
        write_arrays(path, arrays, meta)


def modal_state_names(form: ModalForm) -> list[str]:
    """p1, p1_dot, p2, ... for oscillating modes, r1, r2, ... for overdamped ones."""
    names, osc, real = [], 0, 0
    for kind in form.kinds:
        if kind == "oscillating":
            osc += 1
            names += [f"p{osc}", f"p{osc}_dot"]
        else:
            real += 1
            names.append(f"r{real}")
    return names


def _row_name(model: LinearModel, row: int) -> str:
    return model.outputs[row] if row < len(model.outputs) else model.states[row - len(model.outputs)]


def linear_family(case: Case, parameter_map, heights, loads, inputs=None, outputs=None,
                  map_file: str = "") -> LinearFamily:
    """Linear models of ``case`` (its mast, parameter values and solver) on the grid heights x
    loads (mm, kg), each at :meth:`Case.at` that point, with the parameters ``parameter_map``
    predicts there over the case's own."""
    heights = np.array(sorted(set(float(h) for h in heights)))
    loads = np.array(sorted(set(float(m) for m in loads)))
    models, modal, outside = [], [], []
    previous = None
    for h in heights:
        row, mrow, why = [], [], []
        for m in loads:
            point = case.at(h, m)
            parameters = Parameters.from_dict(parameter_map.predict(h, m), point.resolved_parameters())
            lm = linear_model(point.system(), parameters, inputs, outputs)
            try:
                form = modal_form(lm.A, lm.B, lm.C, lm.D, previous)
            except ValueError as exc:
                raise MastswayInputError(f"linearize --map: at height {h:g} mm, load {m:g} kg {exc}: "
                                         f"the family cannot be interpolated across it") from None
            previous = form
            row.append(lm)
            mrow.append(form)
            why.append(parameter_map.outside(h, m))
        previous = mrow[0]                  # the next height starts from this row's first load
        models.append(row)
        modal.append(mrow)
        outside.append(why)
    return LinearFamily(heights, loads, models, modal, outside, map_file)
