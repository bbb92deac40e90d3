"""A campaign's stored fits as table rows: :class:`CampaignRow` and the reader of ``fits/<key>.json``.

Shared by the runner (which writes the fits), the joint fit (which reads their measured sway)
and the report (which tabulates them).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from mastsway.errors import MastswayInputError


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
    """A stored fit ``fits/<key>.json``; one line naming the file when it is damaged, cut off or
    not a fit (its contents are not echoed)."""
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
        row_from_json(d)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError,
            IndexError) as exc:
        raise MastswayInputError(f"{path}: not a readable campaign fit ({type(exc).__name__}; damaged or cut "
                                 f"off? delete it and rerun `mastsway campaign run`)") from None
    return d
