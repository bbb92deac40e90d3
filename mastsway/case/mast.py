"""A mast model, loaded and validated once: the typed face of :mod:`mastsway.model.loader`."""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

from mastsway.model.loader import MastModel, load_model


@dataclass(frozen=True, eq=False)
class Mast:
    """A validated mast model file (thesis units mm, kg, N, s) with its field overrides applied.

    model: the loaded model (its ``[solver]`` table holds the file's settings; a case's own are
    its :class:`~mastsway.case.solver_settings.SolverSettings`); digest: a hash of its content.
    Two masts are equal when their content is.
    """

    model: MastModel = field(repr=False)
    digest: str

    @classmethod
    def load(cls, path: str | Path | None = None, sets: tuple[str, ...] | list[str] = (),
             mast: str | None = None) -> "Mast":
        """Load and validate a model file (None: the built-in mast ``mast``, default the thesis
        mast) with ``sets`` (``NAME=VALUE`` model fields) applied."""
        return cls.of(load_model(path, list(sets), mast=mast))

    @classmethod
    def of(cls, model: MastModel) -> "Mast":
        """The mast of a loaded model (its parameter overrides are not part of it)."""
        bare = MastModel(model.data, model.source, {})
        text = json.dumps(bare.data, sort_keys=True, default=repr)
        return cls(bare, hashlib.sha256(f"{bare.source}\0{text}".encode()).hexdigest()[:24])

    def __eq__(self, other) -> bool:
        return isinstance(other, Mast) and other.digest == self.digest

    def __hash__(self) -> int:
        return hash(self.digest)

    @property
    def source(self) -> str:
        """The file it came from (or the built-in mast's label)."""
        return self.model.source

    @property
    def name(self) -> str:
        """The mast's name ([mast] name, else the file)."""
        return self.model.name

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The revolute joints j1..jN."""
        return self.model.joint_names

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """kappa1..kappaN (N mm/rad), c1..cN (N mm s/rad)."""
        return self.model.parameter_names

    @property
    def criterion(self) -> dict:
        """The file's ``[criterion]`` defaults (marker, window_s in s)."""
        return dict(self.model.data.get("criterion", {}))
