"""Where numba caches the compiled kernels: a per-user folder keyed by their sources.

numba's own cache sits in ``__pycache__`` beside each module and notices only
changes to the file that holds a function, not to the kernels it inlines from
other modules: an edited ``physics/kernel.py`` left ``solvers/`` running the
old compiled code.  Its files inside an installed package also outlive
``pip uninstall`` and then shadow a later editable install.  So the cache lives
in ``$MASTSWAY_CACHE_DIR`` or ``$XDG_CACHE_HOME/mastsway`` (default
``~/.cache/mastsway``), in a folder named by a hash of every compiled source
of the package, of numba's and of Python's version: any change to any kernel
source compiles everything afresh, and old folders are never reused (one that
no process has used for :data:`KEEP_DAYS` days is removed by :func:`prune`).
Inside that folder a kernel is filed by its module's name
(:class:`PackageCacheLocator`), not, as numba files it, by a hash of the
folder the source lies in: the package installed by ``pip install .`` and the
same sources checked out for ``pip install -e .`` (the README's two commands)
share their compiled kernels instead of compiling them twice.

:func:`configure` runs when :mod:`mastsway.physics` is imported, before any
kernel is defined (every compiled module imports from it first).
"""
from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1]   #: the mastsway package folder
_state = {"dir": None, "fresh": False, "announce": False}


def compiled_sources() -> list[Path]:
    """The package's modules that use numba (their code may be inlined anywhere), sorted."""
    return sorted(p for p in PACKAGE.rglob("*.py") if "numba" in p.read_text(encoding="utf-8"))


def files_hash(paths, salt: str) -> str:
    """16 hex digits of sha256 over ``salt`` and the package files ``paths`` (names and bytes)."""
    h = hashlib.sha256(salt.encode())
    for path in paths:
        h.update(path.relative_to(PACKAGE).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def source_hash() -> str:
    """16 hex digits of sha256 over the compiled sources, numba's and Python's version."""
    import numba

    return files_hash(compiled_sources(), f"{numba.__version__} {sys.version}")


def cache_root() -> Path:
    """The per-user folder that holds one subfolder per source hash."""
    if os.environ.get("MASTSWAY_CACHE_DIR"):
        return Path(os.environ["MASTSWAY_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mastsway"


def configure() -> Path:
    """Point numba's cache at ``cache_root()/numba-<hash>``, its kernels filed by module
    (:class:`PackageCacheLocator`); returns that folder."""
    import numba

    numba.config.CACHE_LOCATOR_CLASSES = f"{__name__}.PackageCacheLocator,UserProvidedCacheLocator"

    folder = cache_root() / f"numba-{source_hash()}"
    try:
        _state["fresh"] = not folder.is_dir() or not any(folder.iterdir())
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:             # no writable home: numba then compiles without caching
        return folder
    numba.config.CACHE_DIR = str(folder)
    _state["dir"] = folder
    try:
        os.utime(folder)        # in use: its age counts from now
    except OSError:
        pass
    prune(folder.parent, keep=folder)
    if _state["fresh"] and _state["announce"]:
        print(f"mastsway: compiling kernels, once (about a minute, for every mast; cached in {folder})", file=sys.stderr)
    return folder


def _package_locator():
    """numba's locator of a user-given cache folder, filing this package's kernels by module."""
    from numba.core import config
    from numba.core.caching import UserProvidedCacheLocator

    class PackageCacheLocator(UserProvidedCacheLocator):
        """Files a kernel of this package under ``CACHE_DIR/<its module's package path>``
        (e.g. ``mastsway/physics``) wherever the package is installed.  Safe because the
        folder is keyed by the hash of every compiled source, and numba still checks each
        index against the hash of its own source file; other files are left to numba's
        locators (``None``)."""

        def __init__(self, py_func, py_file):
            super().__init__(py_func, py_file)
            package = py_func.__module__.rpartition(".")[0]
            self._cache_path = os.path.join(config.CACHE_DIR, *package.split("."))

        @classmethod
        def from_function(cls, py_func, py_file):
            if not getattr(py_func, "__module__", "").startswith(PACKAGE.name + "."):
                return None
            return super().from_function(py_func, py_file)

    return PackageCacheLocator


def __getattr__(name: str):
    # numba imports the locator by name (numba.config.CACHE_LOCATOR_CLASSES) when a kernel
    # is defined; built on first use so that importing this module does not import numba
    if name == "PackageCacheLocator":
        globals()[name] = _package_locator()
        return globals()[name]
    raise AttributeError(name)


KEEP_DAYS = 30   #: a kernel folder no process has used for this long is removed


def prune(root: Path, keep: Path, days: float = KEEP_DAYS) -> list[Path]:
    """Remove the ``numba-*`` folders under ``root`` (other than ``keep``) that no process has
    used for ``days`` days: those of earlier sources or versions, 15-30 MB each.  Returns them;
    a folder that cannot be removed is left."""
    import shutil
    import time

    limit = time.time() - days * 86400.0
    removed = []
    try:
        old = [p for p in root.glob("numba-*") if p != keep and p.is_dir() and p.stat().st_mtime < limit]
    except OSError:
        return removed
    for path in old:
        shutil.rmtree(path, ignore_errors=True)
        if not path.exists():
            removed.append(path)
    return removed


def announce_compilation() -> None:
    """Make :func:`configure` say on stderr when it will compile (the CLI turns this on)."""
    _state["announce"] = True


def is_fresh() -> bool:
    """True when this process found no compiled kernels for the current sources."""
    return _state["fresh"]
