"""Results of a scripted run: time series in thesis units (mm, N, N mm, s)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.model.parameters import Parameters
from mastsway.model.system import MM, MastSystem
from mastsway.physics import kernel as K
from mastsway.trace import SwayTrace



@dataclass
class SimulationResult:
    """Output of :meth:`Simulation.run`.

    time: (N,) s script time of every output sample; step: (N,) script step index;
    joint_angles: (N, R) rad, theta1..R (positive = upper body tilts forward);
    fork_slide: (N,) mm, the fork carriage's slide along the inner stage; marker_positions: name ->
    (N, 2) global [x, z] mm; reference: name -> [x, z] mm at the equilibrium
    before the pull; joint_torques: (N, R) N mm (BISTOP); chain_tensions:
    name -> (N,) N; body_positions: name -> (N, 3) [x mm, z mm, angle rad] of
    the centre of mass; pre_pull_time, release_time: s; statics: the
    SIMULATE/STATIC results; stats: integrator counters.
    """

    system: MastSystem
    parameters: Parameters
    time: np.ndarray
    step: np.ndarray
    joint_angles: np.ndarray
    fork_slide: np.ndarray
    marker_positions: dict
    reference: dict
    joint_torques: np.ndarray
    chain_tensions: dict
    body_positions: dict
    pre_pull_time: float | None
    release_time: float | None
    statics: list
    stats: dict
    pre_pull_q: np.ndarray | None = None
    full_pull_q: np.ndarray | None = None

    @classmethod
    def from_raw(cls, system: MastSystem, parameters: Parameters, raw) -> "SimulationResult":
        km = system.km
        par = parameters.si()
        time = np.concatenate(raw.time) if raw.time else np.zeros(0)
        r = system.n_rot
        states = np.concatenate(raw.states) if raw.states else np.zeros((0, 2 * system.ndof))
        sws = np.concatenate([np.repeat(sw[None], len(t), 0) for sw, t in zip(raw.switches, raw.time)]) \
            if raw.time else np.zeros((0, km.sw_chain0 + len(system.chains)))
        pos, torques, tensions, origins, angles = K.output_series(time, states, sws, km, par)
        markers = {m: pos[:, row] / MM for m, row in system.markers.items()}
        bodies = {b: _body_poses(km, origins, angles, frame, cm) for b, (frame, cm) in _body_rows(system).items()}
        pre, full = _reference_statics(raw)
        reference = {}
        if pre is not None:
            ref_pos = K.point_positions(pre.q, K.motion_values(pre.time, km, _sw_at(raw, pre)), km)
            reference = {m: ref_pos[row] / MM for m, row in system.markers.items()}
        return cls(system, parameters, time, np.concatenate(raw.step_index) if raw.time else np.zeros(0, int),
                   states[:, :r].copy(), states[:, r] / MM, markers, reference, torques / MM,
                   {c: tensions[:, i] for i, c in enumerate(system.chains)}, bodies,
                   pre.time if pre else None, raw.release_time, raw.statics, raw.stats,
                   pre.q if pre else None, full.q if full else None)

    def sway(self) -> SwayTrace:
        """Marker x deflections (mm) from release on, time 0 at the release."""
        if self.release_time is None or not self.reference:
            raise MastswayInputError("the script has no release of the pull (DEACTIVATE/GFORCE, pull)")
        last = self.step == self.step.max()
        sel = last & (self.time >= self.release_time - 1e-9)
        t = self.time[sel] - self.release_time
        return SwayTrace(t, {m: self.marker_positions[m][sel, 0] - self.reference[m][0]
                             for m in self.marker_positions}, source="simulation",
                         meta={"height": self.system.height, "load": self.system.load,
                               "parameters": self.parameters.as_dict()})

    def full_pull_deflection(self) -> dict[str, float]:
        """Marker x deflection (mm) at the full-pull equilibrium before release."""
        if self.full_pull_q is None or not self.reference:
            return {}
        sw = self.system.initial_switches()
        sw[:self.system.n_rot] = 0.0
        pos = K.point_positions(self.full_pull_q, K.motion_values(self.release_time, self.system.km, sw),
                                self.system.km)
        return {m: pos[r, 0] / MM - self.reference[m][0] for m, r in self.system.markers.items()}

    def recorded_positions(self) -> dict[str, np.ndarray]:
        """Marker [x, z] (mm) as a QTM recording of this test would show them.

        Like ``marker_positions``, but from the pre-pull equilibrium to the
        release the pull acts quasi-statically and is held until the mast is
        at rest (procedure step 6): reference + (full-pull equilibrium -
        reference) times the pull profile (0..1).  The script's own pull ramp
        is dynamic and, lightly damped, still swings at the release; the
        STATIC before the release discards that, and so does this.
        """
        from mastsway.physics.adams import STEP5

        if self.full_pull_q is None or self.release_time is None or not self.reference:
            return dict(self.marker_positions)
        km = self.system.km
        pos = K.point_positions(self.full_pull_q, K.motion_values(self.release_time, km, np.ones(km.sw_chain0)), km)
        share = STEP5(self.time, km.pull_prof[0], 0.0, km.pull_prof[1], 1.0)
        hold = (self.time >= self.pre_pull_time - 1e-9) & (self.time < self.release_time - 1e-9)
        hold |= (self.time <= self.release_time + 1e-9) & (self.step < self.step.max())
        out = {}
        for m, row in self.system.markers.items():
            xz = self.marker_positions[m].copy()
            full = pos[row] / MM
            xz[hold] = self.reference[m] + np.outer(share[hold], full - self.reference[m])
            out[m] = xz
        return out

    def table(self) -> tuple[list[str], np.ndarray]:
        """All time series as (column names, 2-D array) for CSV/Parquet."""
        r = self.system.n_rot
        cols = ["time", "step"] + [f"theta{j + 1}" for j in range(r)] + ["fork_slide"]
        data = [self.time, self.step, *self.joint_angles.T, self.fork_slide]
        for m, xz in self.marker_positions.items():
            cols += [f"{m}_x", f"{m}_z"]
            data += [xz[:, 0], xz[:, 1]]
        cols += [f"torque_{j}" for j in self.system.joint_names]
        data += list(self.joint_torques.T)
        for c, v in self.chain_tensions.items():
            cols.append(f"tension_{c}")
            data.append(v)
        for b, v in self.body_positions.items():
            cols += [f"{b}_cm_x", f"{b}_cm_z", f"{b}_angle"]
            data += list(v.T)
        return cols, np.column_stack(data)

    def to_csv(self, path) -> None:
        """Write :meth:`table` (units: s, rad, mm, N mm, N)."""
        cols, data = self.table()
        np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.9g")


def _body_rows(system: MastSystem) -> dict:
    """Bodies reported in the full output: every moving body except the free-lift piston."""
    bodies = system.model.data["bodies"]
    pistons = {j["child"] for j in system.model.data["joints"].values() if j.get("slide") == "free_lift"}
    return {b: (f, np.array([bodies[b]["cm"][0], bodies[b]["cm"][2]]) * MM)
            for b, f in system.bodies.items() if f > 0 and b not in pistons}


def _body_poses(km, origins, angles, frame, cm):
    """(n, 3) [x mm, z mm, angle rad] of a centre of mass cm (m, initial coordinates) on ``frame``."""
    phi = angles[:, frame]
    dx, dz = cm[0] - km.f_loc[frame, 0], cm[1] - km.f_loc[frame, 1]
    c, s = np.cos(phi), np.sin(phi)
    x = origins[:, frame, 0] + c * dx + s * dz
    z = origins[:, frame, 1] - s * dx + c * dz
    return np.column_stack([x / MM, z / MM, phi])


def _reference_statics(raw):
    """(pre-pull static, full-pull static) before the release, if any."""
    before = [s for s in raw.statics if raw.release_time is None or s.time <= raw.release_time + 1e-9]
    pre = None
    for s in before:
        if abs(s.pull) < 1e-9 and s.time > 0:
            pre = s
    if pre is None and before:
        pre = before[0]
    full = before[-1] if before else None
    return pre, full


def _sw_at(raw, static):
    """Switch vector in force at a static step (motions only matter for slides)."""
    sw = None
    for block_sw, steps in zip(raw.switches, raw.step_index):
        if steps[0] < static.step:
            sw = block_sw
    return sw if sw is not None else raw.switches[0]
