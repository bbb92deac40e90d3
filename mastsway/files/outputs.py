"""Output files written all-or-nothing: the one helper every writer of mastsway uses.

Each output is first written to a temporary file in its own folder (so the
rename cannot cross file systems) and moved into place with :func:`os.replace`
only when everything it belongs to has succeeded.  Hence

* a failing command leaves the files of an earlier run as they were (no
  half-written CSV, no ``result.json`` cut off by a kill);
* a symlink at an output path is replaced by the new file, never written
  through (``os.replace`` renames over the link itself);
* a folder that cannot be written is found before any computation
  (:func:`check_output_file`, :func:`check_output_folder`) and reported as one
  line, not a traceback.

Use :func:`write_text` / :func:`write_bytes` for one file, or
:class:`StagedOutputs` for several files that must appear together::

    with StagedOutputs() as out:
        trace.to_csv(out.path("sway.csv"))     # writes a temporary sibling
        fig.savefig(out.path("sway.png"))
    # here both are in place; after an exception neither was touched

or :func:`staged_file` for one file written by a library that wants a path
(``savefig``, ``np.savez``, a zip builder).  Nothing here opens a target path
itself: the temporary file is created with ``O_EXCL`` (never through a link)
and only :func:`os.replace` touches the target's name.
"""
from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

from mastsway.errors import MastswayInputError


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()


def _reason(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def _temporary(target: Path, option: str) -> Path:
    """A new, empty temporary file next to ``target`` with the same suffix (plot formats
    are chosen by suffix), created exclusively (``O_EXCL``: no symlink is followed)."""
    folder = target.parent
    try:
        fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f".tmp{target.suffix}", dir=folder)
    except OSError as exc:
        raise MastswayInputError(f"{option} {target}: cannot write in folder {folder} ({_reason(exc)})") from None
    os.close(fd)
    os.chmod(name, 0o666 & ~_UMASK)   # mkstemp makes 0600; an output gets the usual mode
    return Path(name)


def check_output_file(path: str | Path | None, option: str) -> None:
    """Refuse, before any work, an output file whose folder is missing or not writable, or
    that names a folder; one line naming ``option`` (e.g. ``--out``) and the path."""
    if not path:
        return
    target = Path(path)
    if not target.parent.is_dir():
        raise MastswayInputError(f"{option} {path}: folder {target.parent} does not exist")
    if target.is_dir():
        raise MastswayInputError(f"{option} {path}: is a folder, expected a file")
    _temporary(target, option).unlink()


def check_output_folder(path: str | Path, option: str = "--out") -> Path:
    """Create the output folder ``path`` (and its parents) and check it can be written;
    every failure is one line naming ``option`` and the path."""
    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MastswayInputError(f"{option} {path}: cannot create the folder ({_reason(exc)})") from None
    _temporary(folder / "probe", option).unlink()
    return folder


class StagedOutputs:
    """Several output files committed together at the end of a ``with`` block.

    :meth:`path` hands out a temporary sibling of each target to write to;
    leaving the block normally moves every one into place (``os.replace``),
    leaving it by an exception deletes them and leaves the targets untouched.
    :meth:`folder` creates an output folder that is removed again (when it is
    still empty) if the block fails, so a failed command leaves nothing behind.
    """

    def __init__(self, option: str = "output"):
        self.option = option
        self._staged: list[tuple[Path, Path]] = []
        self._created: list[Path] = []

    def folder(self, path: str | Path, option: str | None = None) -> Path:
        """Create the folder ``path`` (and missing parents) for this group's files."""
        folder = Path(path)
        missing = [p for p in (folder, *folder.parents) if not p.exists()]
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise MastswayInputError(f"{option or self.option} {path}: cannot create the folder "
                                     f"({_reason(exc)})") from None
        self._created += missing                    # innermost first: the order to remove them in
        return folder

    def path(self, target: str | Path, option: str | None = None) -> Path:
        """The temporary file to write instead of ``target`` (same folder, same suffix)."""
        target = Path(target)
        tmp = _temporary(target, option or self.option)
        self._staged.append((tmp, target))
        return tmp

    def text(self, target: str | Path, text: str) -> None:
        self.path(target).write_text(text, encoding="utf-8")

    def __enter__(self) -> "StagedOutputs":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        staged, self._staged = self._staged, []
        created, self._created = self._created, []
        if exc_type is None:
            try:
                for tmp, target in staged:
                    os.replace(tmp, target)
                return
            except OSError as error:     # e.g. a folder appeared at a target's name meanwhile
                failure = MastswayInputError(f"{self.option} {target}: cannot write ({_reason(error)})")
        else:
            failure = None
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)
        for folder in created:
            try:
                folder.rmdir()                        # only if still empty
            except OSError:
                break
        if failure is not None:
            raise failure from None


@contextmanager
def staged_file(target: str | Path, option: str = "output") -> Iterator[Path]:
    """The temporary file to write instead of ``target``, moved into place when the block
    ends normally and deleted when it fails (for writers that want a path: ``savefig``,
    ``np.savez``, ``scipy.io.savemat``, an FMU builder)."""
    with StagedOutputs(option) as out:
        yield out.path(target)


def write_text(path: str | Path, text: str, option: str = "output") -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see the module docstring)."""
    with StagedOutputs(option) as out:
        out.text(path, text)
    return Path(path)


def write_bytes(path: str | Path, data: bytes, option: str = "output") -> Path:
    """Write ``data`` to ``path`` atomically."""
    with StagedOutputs(option) as out:
        out.path(path).write_bytes(data)
    return Path(path)
