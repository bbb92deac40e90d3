"""The joint map: one polynomial in (h, m) fitted to every recording of a campaign at once.

The ``polynomial`` map fits log10 p = A(h, m) a to the per-configuration fitted
parameters, treating a well-determined kappa1 and a poorly determined c3 alike.
The ``joint`` map instead minimises the criterion itself, summed over the
configurations (issue 5: "a smooth model fitted jointly to all measurements at
once")::

    min_a  sum_k J_k(p = 10 ** (A(h_k, m_k) a))        J_k: eq. 7.1 of configuration k

with each configuration's markers, window and reference offsets
(:func:`~mastsway.campaign.fitting.campaign_criterion`) and the
tolerance its own fit was calibrated to, so the sum is comparable with the
per-configuration J of the campaign table.  :func:`member_residuals` gives the
residuals and their Jacobian in log10 p by finite differences (step
:data:`~mastsway.identification.search.JAC_STEP`, as the per-configuration
refine); :func:`~mastsway.campaign.maps.fit_joint` does the least squares.

The map of all configurations and one map without each configuration (its
leave-one-out error) are independent tasks, run on the campaign's Dask runner
and stored under ``DIR/joint/<id>.json`` with a hash of their inputs, so a
resumed campaign refits only what changed.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from mastsway.campaign.distributed import TaskRunner
from mastsway.campaign.maps import FittedPoint, JointFit, ParameterMap, build_map, fit_joint, fixed_values
from mastsway.errors import MastswayError, MastswayInputError
from mastsway.identification.batch import SimConfig, evaluate_one
from mastsway.identification.criterion import Objective
from mastsway.identification.search import JAC_STEP
from mastsway.files.outputs import write_text
from mastsway.trace import SwayTrace

LOG10_STEP = JAC_STEP / math.log(10.0)   #: finite-difference step in log10 p (1 % in p)
ALL = "all"                               #: task id of the map over every configuration
JOINT_VERSION = 2                         #: bump when the joint fit changes: stored fits are redone


@dataclass(frozen=True)
class JointMember:
    """One configuration's share of a joint fit: its key, the simulation it is fitted with
    (height mm, load kg, tolerance) and its measurement bound to the campaign's criterion."""

    key: str
    config: SimConfig
    objective: Objective


def member_residuals(member: JointMember, values: dict[str, float], names: Sequence[str],
                     central: bool = False, jacobian: bool = True,
                     r: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None] | None:
    """Residuals r (mm; r @ r = J_k, eq. 7.1) at ``values`` (all eight parameters, file units)
    and, if ``jacobian``, dr/dlog10 p of ``names`` by forward (or ``central``) differences
    (else None); ``r``: the residuals at ``values`` when already known.  None when a
    simulation fails.  Forward differences suffice here: the Jacobian only steers the
    least squares, whose optimum the residuals alone define."""
    def residuals(v: dict[str, float]) -> np.ndarray | None:
        ev = evaluate_one(member.config, v)
        return member.objective.residuals(ev.trace) if ev.ok else None

    r = residuals(values) if r is None else r
    if r is None:
        return None
    if not jacobian:
        return r, None
    cols = []
    for n in names:
        plus = residuals({**values, n: values[n] * 10.0 ** LOG10_STEP})
        minus = residuals({**values, n: values[n] * 10.0 ** -LOG10_STEP}) if central else r
        if plus is None or minus is None:
            return None
        cols.append((plus - minus) / ((2.0 if central else 1.0) * LOG10_STEP))
    return r, np.column_stack(cols)


def joint_fit_task(start: ParameterMap, members: tuple[JointMember, ...]) -> JointFit | str:
    """The joint fit of ``start``'s points, ``members[k]`` the recording of ``start.points[k]``,
    or why it cannot start (module level: a Dask task; one process evaluates the configurations
    in turn)."""
    last: dict[str, tuple[dict, np.ndarray]] = {}   # member key -> (values, residuals) last computed

    def evaluate(batch, jacobian: bool):
        out = []
        for m, (_, values) in zip(members, batch):
            known = last.get(m.key)
            res = member_residuals(m, values, start.names, jacobian=jacobian,
                                   r=known[1] if known is not None and known[0] == values else None)
            if res is not None:
                last[m.key] = (values, res[0])
            out.append(res)
        return out

    try:
        return fit_joint(start, evaluate)
    except MastswayError as exc:      # bad input, or a simulation without equilibrium
        return str(exc)


def members_of(campaign, out: Path) -> dict[tuple[float, float], JointMember]:
    """The recording of every fitted configuration, by (height mm, load kg), from ``out/fits``."""
    from mastsway.campaign.fitting import campaign_criterion

    criterion = campaign_criterion(campaign)
    model_file = None if campaign.model is None else str(campaign.model)
    members = {}
    from mastsway.campaign.rows import read_fit

    for conf in campaign.configurations:
        fit = read_fit(out / "fits" / f"{conf.key}.json")
        measured = fit.get("traces", {}).get("measured")
        if not measured or "sim_sets" not in fit:
            raise MastswayInputError(f"joint map: {out / 'fits' / (conf.key + '.json')} stores no measured sway "
                                     f"or sim_sets (fitted by an older mastsway?); delete it and rerun the campaign")
        trace = SwayTrace(np.asarray(measured["time"], float),
                          {m: np.asarray(v, float) for m, v in measured.items() if m != "time"}, conf.key)
        config = SimConfig(conf.height, conf.load, criterion.sim_duration, model_file, tuple(fit["sim_sets"]))
        members[conf.height, conf.load] = JointMember(conf.key, config, criterion.bind(trace))
    return members


def task_token(start: ParameterMap, members: Sequence[JointMember]) -> str:
    """Hash of a joint fit's inputs: the fit's version, the start map and, per member, the
    simulation (its configuration fingerprint: model, tolerance, simulator source) and the data."""
    digest = hashlib.sha256(json.dumps({"version": JOINT_VERSION, "start": start.as_json()},
                                       sort_keys=True).encode())
    for m in members:
        digest.update(m.config.fingerprint.encode() + repr(m.objective.criterion).encode())
        digest.update(m.objective.time.tobytes())
        for marker, y in m.objective.targets.items():
            digest.update(marker.encode() + y.tobytes())
    return digest.hexdigest()[:24]


def _stored_fit(path: Path, token: str) -> JointFit | None:
    """The joint fit stored at ``path`` if it was made from the inputs ``token`` names; None when
    absent, from other inputs, or damaged (then it is simply fitted again)."""
    from mastsway.files.inputs import read_text

    try:
        d = json.loads(read_text(path, what="joint fit"))
        return JointFit.from_json(d) if isinstance(d, dict) and d.get("token") == token else None
    except (MastswayInputError, RecursionError, ValueError, KeyError, TypeError, AttributeError, IndexError):
        return None


def fit_joint_maps(campaign, points: Sequence[FittedPoint], out: Path, runner: TaskRunner,
                   note: Callable[[str], None] | None = None) -> tuple[JointFit, list[JointFit | str]]:
    """The joint fit over all ``points`` and, for each point k, the joint fit without it (or why
    none can be built without it), reusing those stored in ``out/joint`` with the same inputs;
    ``note`` hears of each fit as it finishes (k of n)."""
    names, degree = campaign.maps.parameters, campaign.maps.degree
    members = members_of(campaign, out)
    subsets = {ALL: list(points), **{f"without-{members[p.height, p.load].key}": [q for q in points if q is not p]
                                     for p in points}}
    folder = out / "joint"
    folder.mkdir(exist_ok=True)
    fits: dict[str, JointFit | str] = {}
    tasks: dict[str, tuple] = {}
    tokens: dict[str, str] = {}
    for task_id, subset in subsets.items():
        try:
            start = build_map(subset, "polynomial", names, degree, fixed_values(subset, names))
        except MastswayInputError as exc:
            fits[task_id] = str(exc)
            continue
        group = tuple(members[p.height, p.load] for p in subset)
        tokens[task_id] = task_token(start, group)
        stored = _stored_fit(folder / f"{task_id}.json", tokens[task_id])
        if stored is not None:
            fits[task_id] = stored
            continue
        tasks[task_id] = (start, group)
    if note:
        note(f"joint map: {len(tasks)} joint fits to run ({len(subsets) - len(tasks)} stored or not needed)")

    def store(task_id: str, fit: JointFit | str) -> None:
        fits[task_id] = fit
        if note:
            done = sum(1 for t in tasks if t in fits)
            note(f"joint map: {done} of {len(tasks)} joint fits done ({task_id}"
                 + (f": {fit}" if isinstance(fit, str) else f", J = {fit.criterion:.4g} mm²") + ")")
        if isinstance(fit, str):
            return
        write_text(folder / f"{task_id}.json", json.dumps({"token": tokens[task_id], **fit.as_json()}, indent=1) + "\n")

    runner.run(joint_fit_task, tasks, on_result=store, desc="joint map fits")
    if isinstance(fits[ALL], str):
        raise MastswayInputError(f"joint map: {fits[ALL]}")
    return fits[ALL], [fits[f"without-{members[p.height, p.load].key}"] for p in points]
