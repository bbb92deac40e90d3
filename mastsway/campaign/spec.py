"""Campaign files: the configurations of a test matrix, their measurements and the fit settings.

A campaign is a TOML file (paths are relative to the file)::

    [campaign]
    name = "thesis demo"
    model = "mast.toml"                 # optional; the built-in mast when absent
    sets = ["solver.rtol=1e-4"]         # optional --set overrides of the model file
    base_parameters = "table-6.1"       # parameter set the fitted ones replace

    [fit]
    method = "refine"                   # grid | refine | grid+refine | global (mastsway fit --method)
    space = "thesis"                    # parameter space (mastsway fit --space)
    markers = ["mast_frame"]            # markers in criterion eq. 7.1
    window = 6.0                        # s after release (section 8.4: 6 s)
    fit_offset = true                   # profile out a reference offset per marker (mastsway fit --fit-offset)
    screen = 1.0                        # s, a grid's screening window (mastsway fit --screen; 0: exhaustive)

    [maps]
    parameters = ["kappa1", "kappa2", "kappa3", "c3"]
    forms = ["interpolation", "polynomial", "joint"]   # joint: the polynomial fitted to all recordings at once
    degree = 1                          # polynomial in h and m, per parameter

    [[configuration]]                   # one per (height, load), Table 5.1
    height = 11000.0                    # mm (fork height)
    load = 1000.0                       # kg
    measurement = "recordings/h11000_m1000.tsv"
    markers = { mast_frame = "MF_top" } # optional: model marker -> recording marker
    release_time = 6.0                  # optional: s from the recording's start (else detected)
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from mastsway.errors import MastswayInputError
from mastsway.model.parameters import is_parameter_name

FIT_METHODS = ("grid", "refine", "grid+refine", "global")
MAP_FORMS = ("interpolation", "polynomial", "joint")
MODEL_MARKERS = ("mast_frame", "middle_guide", "inner_guide")


@dataclass(frozen=True)
class Configuration:
    """One mast configuration: fork height (mm), load (kg) and its measured sway test.

    ``release_time`` (s from the recording's start) overrides the detected release.
    """

    height: float
    load: float
    measurement: Path
    markers: dict[str, str] = field(default_factory=dict)
    release_time: float | None = None

    @property
    def key(self) -> str:
        """Stable identifier, e.g. ``h11000_m1000`` (used for folders and task ids); unique in a
        campaign, since :func:`load_campaign` refuses two configurations with the same key."""
        return configuration_key(self.height, self.load)


def configuration_key(height: float, load: float) -> str:
    """``h<height mm>_m<load kg>`` with 6 significant digits (``h7000_m500``)."""
    return f"h{height:g}_m{load:g}"


@dataclass(frozen=True)
class FitSettings:
    """How each configuration is fitted (criterion eq. 7.1 over ``window`` s after release).

    ``fit_offset``: a constant reference offset per marker is a nuisance parameter of
    the criterion (:mod:`mastsway.identification.criterion`); on by default, since a
    campaign fits recordings, whose zero (the pre-pull equilibrium, averaged over
    about 1 s of noisy samples) is uncertain.

    ``screen`` (s): the grid's screening window (``mastsway fit --screen``; 0: every
    candidate simulated in full).  It changes what a grid costs, not its result (the
    screened grid's best candidate is the exhaustive grid's), so it is left out of a stored
    fit's fingerprint (:func:`~mastsway.campaign.runner.fit_fingerprint`).
    """

    method: str = "refine"
    space: str = "thesis"
    markers: tuple[str, ...] = ("mast_frame",)
    window: float = 6.0
    fit_offset: bool = True
    screen: float = 1.0


@dataclass(frozen=True)
class MapSettings:
    """Which parameters are mapped over (height, load) and with which forms."""

    parameters: tuple[str, ...] = ("kappa1", "kappa2", "kappa3", "c3")
    forms: tuple[str, ...] = MAP_FORMS
    degree: int = 1


@dataclass(frozen=True)
class Campaign:
    """A validated campaign file."""

    path: Path
    name: str
    configurations: tuple[Configuration, ...]
    fit: FitSettings
    maps: MapSettings
    model: Path | None = None
    sets: tuple[str, ...] = ()
    base_parameters: str = "table-6.1"

    @property
    def folder(self) -> Path:
        return self.path.parent


def load_campaign(path: str | Path) -> Campaign:
    """Read and validate a campaign TOML file; every problem is one-line MastswayInputError."""
    path = Path(path)
    if not path.exists():
        raise MastswayInputError(f"campaign {path}: file does not exist")
    from mastsway.files.inputs import read_text

    try:
        data = tomllib.loads(read_text(path, what="campaign file"))
    except tomllib.TOMLDecodeError as exc:
        raise MastswayInputError(f"campaign {path}: not valid TOML ({str(exc).splitlines()[0]})") from None
    return parse_campaign(data, path)


def parse_campaign(data: dict, path: Path) -> Campaign:
    """Validate the parsed TOML ``data`` of the campaign file ``path``."""
    _known_keys(data, {"campaign", "fit", "maps", "configuration"}, path.name)
    head = _table(data, "campaign", path)
    _known_keys(head, {"name", "model", "sets", "base_parameters"}, f"{path.name}: [campaign]")
    model = head.get("model")
    if model is not None and not isinstance(model, str):
        raise MastswayInputError(f"{path.name}: campaign.model = {model!r}: must be a file name")
    model_path = _existing(model, path, "campaign.model") if model else None
    configs = _configurations(data.get("configuration"), path)
    return Campaign(path=path.resolve(), name=str(head.get("name", path.stem)), configurations=configs,
                    fit=_fit(_table(data, "fit", path), path), maps=_maps(_table(data, "maps", path), path),
                    model=model_path, sets=tuple(_strings(head.get("sets", []), path, "campaign.sets")),
                    base_parameters=str(head.get("base_parameters", "table-6.1")))


def _table(data: dict, name: str, path: Path) -> dict:
    value = data.get(name, {})
    if not isinstance(value, dict):
        raise MastswayInputError(f"{path.name}: [{name}] must be a table")
    return value


def _known_keys(table: dict, known: set[str], where: str) -> None:
    unknown = sorted(set(table) - known)
    if unknown:
        raise MastswayInputError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")


def _existing(value: str, path: Path, field_name: str) -> Path:
    """The file ``value`` names (relative to the campaign file's folder, or absolute)."""
    target = path.parent / value
    if not target.is_file():
        raise MastswayInputError(f"{path.name}: {field_name} = {value!r}: file {target} does not exist")
    return target.resolve()


def _strings(value, path: Path, field_name: str) -> list[str]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise MastswayInputError(f"{path.name}: {field_name} = {value!r}: must be a list of strings")
    return value


def _number(entry: dict, name: str, where: str, minimum: float) -> float:
    value = entry.get(name)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MastswayInputError(f"{where}.{name} = {value!r}: must be a number")
    if value < minimum:
        raise MastswayInputError(f"{where}.{name} = {value!r}: must be >= {minimum:g}")
    return float(value)


def _configurations(entries, path: Path) -> tuple[Configuration, ...]:
    if not isinstance(entries, list) or not entries:
        raise MastswayInputError(f"{path.name}: no [[configuration]] entries (need height, load, measurement)")
    seen: dict[str, int] = {}
    configs = []
    for i, entry in enumerate(entries):
        where = f"{path.name}: configuration[{i}]"
        if not isinstance(entry, dict):
            raise MastswayInputError(f"{where}: must be a table (height, load, measurement)")
        _known_keys(entry, {"height", "load", "measurement", "markers", "release_time"}, where)
        height, load = _number(entry, "height", where, 1.0), _number(entry, "load", where, 0.0)
        key = configuration_key(height, load)
        if key in seen:   # equal to 6 digits: the same configuration (and the same key)
            first = entries[seen[key]]
            raise MastswayInputError(f"{where}: height = {height:.15g} mm, load = {load:.15g} kg duplicates "
                                     f"configuration[{seen[key]}] (height = {first['height']:.15g} mm, "
                                     f"load = {first['load']:.15g} kg; both key {key})")
        seen[key] = i
        if not isinstance(entry.get("measurement"), str):
            raise MastswayInputError(f"{where}.measurement: missing (path of the recording, relative to "
                                     f"{path.name})")
        measurement = _existing(entry["measurement"], path, f"configuration[{i}].measurement")
        markers = entry.get("markers", {})
        if not isinstance(markers, dict) or not all(isinstance(v, str) for v in markers.values()):
            raise MastswayInputError(f"{where}.markers = {markers!r}: must map model marker -> recording marker")
        bad = sorted(set(markers) - set(MODEL_MARKERS))
        if bad:
            raise MastswayInputError(f"{where}.markers: unknown model marker {bad[0]!r} "
                                     f"(known: {', '.join(MODEL_MARKERS)})")
        twice = sorted({v for v in markers.values() if list(markers.values()).count(v) > 1})
        if twice:
            raise MastswayInputError(f"{where}.markers: recorded marker {twice[0]!r} is given for "
                                     f"{' and '.join(k for k, v in markers.items() if v == twice[0])}")
        release = _number(entry, "release_time", where, 0.0) if "release_time" in entry else None
        configs.append(Configuration(height, load, measurement, dict(markers), release))
    return tuple(configs)


def _fit(table: dict, path: Path) -> FitSettings:
    where = f"{path.name}: fit"
    _known_keys(table, {"method", "space", "markers", "window", "fit_offset", "screen"}, where)
    method = str(table.get("method", FitSettings.method))
    if method not in FIT_METHODS:
        raise MastswayInputError(f"{where}.method = {method!r}: must be one of {', '.join(FIT_METHODS)}")
    markers = tuple(_strings(table.get("markers", list(FitSettings.markers)), path, "fit.markers"))
    bad = sorted(set(markers) - set(MODEL_MARKERS))
    if bad or not markers:
        raise MastswayInputError(f"{where}.markers = {list(markers)!r}: must name some of {', '.join(MODEL_MARKERS)}")
    window = _number(table, "window", where, 0.1) if "window" in table else FitSettings.window
    fit_offset = table.get("fit_offset", FitSettings.fit_offset)
    if not isinstance(fit_offset, bool):
        raise MastswayInputError(f"{where}.fit_offset = {fit_offset!r}: must be true or false")
    screen = _number(table, "screen", where, 0.0) if "screen" in table else FitSettings.screen
    return FitSettings(method, str(table.get("space", FitSettings.space)), markers, window, fit_offset, screen)


def _maps(table: dict, path: Path) -> MapSettings:
    where = f"{path.name}: maps"
    _known_keys(table, {"parameters", "forms", "degree"}, where)
    names = tuple(_strings(table.get("parameters", list(MapSettings.parameters)), path, "maps.parameters"))
    bad = sorted(n for n in names if not is_parameter_name(n))
    if bad or not names:
        raise MastswayInputError(f"{where}.parameters = {list(names)!r}: must name some of "
                                 f"kappa1..kappaN, c1..cN")
    forms = tuple(_strings(table.get("forms", list(MAP_FORMS)), path, "maps.forms"))
    bad = sorted(set(forms) - set(MAP_FORMS))
    if bad or not forms:
        raise MastswayInputError(f"{where}.forms = {list(forms)!r}: must name some of {', '.join(MAP_FORMS)}")
    degree = table.get("degree", MapSettings.degree)
    if not isinstance(degree, int) or isinstance(degree, bool) or not 1 <= degree <= 3:
        raise MastswayInputError(f"{where}.degree = {degree!r}: must be 1, 2 or 3")
    return MapSettings(names, forms, degree)
