"""A campaign's stored fits as table rows: :class:`CampaignRow` and the reader of ``fits/<key>.json``.

Shared by the runner (which writes the fits), the joint fit (which reads their measured sway)
and the report (which tabulates them).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from mastsway.errors import MastswayInputError
from mastsway.files.inputs import read_text


@dataclass(frozen=True)
class CampaignRow:
    """One fitted configuration: height (mm), load (kg), parameters, 95 % intervals, J (mm^2, eq. 7.1)."""

    key: str
    height: float
    load: float
    parameters: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    criterion: float
    rms: float = float("nan")
    at_bound: tuple[str, ...] = ()       #: parameters fitted onto a bound of the space
    undetermined: tuple[str, ...] = ()   #: parameters the fit cannot determine (interval too wide)

    def flags(self, name: str) -> list[str]:
        """Why the value of parameter ``name`` is not an ordinary estimate: "at bound",
        "undetermined" (both, one or none)."""
        return [text for text, names in (("at bound", self.at_bound), ("undetermined", self.undetermined))
                if name in names]

    def mark(self, name: str) -> str:
        """The table mark of :meth:`flags`: ``FLAG_MARKS`` joined (``""`` for an ordinary value)."""
        return "".join(FLAG_MARKS[f] for f in self.flags(name))


#: marks of flagged values in every campaign table, explained by :data:`FLAG_LEGEND`
FLAG_MARKS = {"at bound": "‡", "undetermined": "?"}
FLAG_LEGEND = ("‡ on a bound of the parameter space (the fit wanted to go beyond it); "
               "? undetermined by the data (confidence interval wider than the fit's factor): "
               "these values are not estimates")


def row_from_json(d: dict) -> CampaignRow:
    """The row of a stored fit's JSON (parameters in file units, J in mm^2)."""
    return CampaignRow(d["key"], float(d["height"]), float(d["load"]), {k: float(v) for k, v in d["parameters"].items()},
                       {k: (float(v[0]), float(v[1])) for k, v in d.get("intervals", {}).items()},
                       float(d["criterion"]), float(d.get("rms", float("nan"))),
                       tuple(d.get("at_bound", ())), tuple(d.get("undetermined", ())))


def read_fit(path: Path) -> dict:
    """A stored fit ``fits/<key>.json``; one line naming the file (and the field of the wrong type)
    when it is damaged, cut off or not a fit (its contents are not echoed)."""
    try:
        d = json.loads(read_text(path, what="campaign fit"))
    except (MastswayInputError, json.JSONDecodeError, RecursionError) as exc:
        raise MastswayInputError(f"{path}: not a readable campaign fit ({type(exc).__name__}; damaged or cut "
                                 f"off? delete it and rerun `mastsway campaign run`)") from None
    wrong = fit_type_error(d)
    if wrong:
        raise MastswayInputError(f"{path}: not a readable campaign fit: {wrong} (delete it and rerun "
                                 f"`mastsway campaign run`)")
    return d


def _number(x, null: bool = False) -> bool:
    return (x is None and null) or (isinstance(x, (int, float)) and not isinstance(x, bool))


def _numbers(x, null: bool = False, length: int | None = None) -> bool:
    return isinstance(x, list) and (length is None or len(x) == length) and all(_number(v, null) for v in x)


def fit_type_error(d) -> str | None:
    """What is of the wrong type in a stored fit (``"height = '11 m': expected a number"``), or None."""
    def shown(field: str, value, want: str) -> str:
        text = json.dumps(value)
        return f"{field} = {text if len(text) <= 40 else text[:37] + '...'}: expected {want}"

    if not isinstance(d, dict):
        return shown("the file", d, "a JSON object")
    if not isinstance(d.get("key"), str):
        return shown("key", d.get("key"), "a text")
    for name in ("height", "load", "criterion"):
        if not _number(d.get(name)):
            return shown(name, d.get(name), "a number")
    if "rms" in d and not _number(d["rms"]):
        return shown("rms", d["rms"], "a number")
    if not (isinstance(d.get("parameters"), dict) and all(_number(v) for v in d["parameters"].values())):
        return shown("parameters", d.get("parameters"), "a table of numbers")
    intervals = d.get("intervals", {})
    if not (isinstance(intervals, dict) and all(_numbers(v, length=2) for v in intervals.values())):
        return shown("intervals", intervals, "a table of [low, high] numbers")
    for name in ("at_bound", "undetermined"):
        if not (isinstance(d.get(name, []), list) and all(isinstance(v, str) for v in d.get(name, []))):
            return shown(name, d.get(name), "a list of parameter names")
    traces = d.get("traces")
    if traces:
        for side in ("measured", "simulated"):
            tr = traces.get(side) if isinstance(traces, dict) else None
            if not (isinstance(tr, dict) and _numbers(tr.get("time"), null=True)
                    and all(_numbers(v, null=True, length=len(tr["time"])) for v in tr.values())):
                return shown(f"traces.{side}", tr, "a table of time and marker columns of equal length")
    chars = d.get("characteristics")
    if chars:
        for side in ("measured", "simulated"):
            ch = chars.get(side) if isinstance(chars, dict) else None
            if not (isinstance(ch, dict) and all(_numbers(v, null=True, length=3) for v in ch.values())):
                return shown(f"characteristics.{side}", ch, "a table of [f, zeta, A] per marker")
    return None
