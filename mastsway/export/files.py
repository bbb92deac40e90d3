"""Matrix files by suffix: ``.npz`` (numpy), ``.mat`` (MATLAB, scipy.io.savemat), ``.json``.

Every file holds the named arrays and a ``metadata`` entry (names, units, the
linearisation point): a JSON string in ``.npz`` and ``.mat``; in ``.json`` the
metadata fields sit at the top level beside the arrays, whose names ``arrays`` lists.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mastsway.errors import MastswayInputError
from mastsway.jsonsafe import json_safe

SUFFIXES = (".npz", ".mat", ".json")


def check_suffix(path: str | Path, option: str = "--out") -> None:
    """One-line error unless ``path`` ends in a known suffix and its folder exists."""
    path = Path(path)
    if path.suffix.lower() not in SUFFIXES:
        raise MastswayInputError(f"{option} {path}: unknown file type {path.suffix!r} "
                                 f"(known: {', '.join(SUFFIXES)})")
    if not path.resolve().parent.is_dir():
        raise MastswayInputError(f"{option} {path}: folder {path.parent} does not exist")


def write_arrays(path: str | Path, arrays: dict[str, np.ndarray], metadata: dict) -> None:
    """Write ``arrays`` (name -> ndarray) and ``metadata`` to ``path``."""
    check_suffix(path)
    path = Path(path)
    suffix = path.suffix.lower()
    meta = json.dumps(json_safe(metadata))
    if suffix == ".npz":
        np.savez(path, metadata=np.array(meta), **arrays)
    elif suffix == ".mat":
        import scipy.io

        scipy.io.savemat(path, {**arrays, "metadata": meta}, do_compression=True)
    else:
        doc = {**json_safe(metadata), "arrays": list(arrays),
               **{k: json_safe(np.asarray(v).tolist()) for k, v in arrays.items()}}
        path.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")


def read_arrays(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """(arrays, metadata) of a file written by :func:`write_arrays`."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        with np.load(path) as z:
            return {k: z[k] for k in z.files if k != "metadata"}, json.loads(str(z["metadata"]))
    if suffix == ".mat":
        import scipy.io

        d = scipy.io.loadmat(path)
        return ({k: v for k, v in d.items() if not k.startswith("__") and k != "metadata"},
                json.loads(str(d["metadata"][0])))
    doc = json.loads(path.read_text(encoding="utf-8"))
    names = doc.pop("arrays")
    return ({k: np.array(doc.pop(k), dtype=float) for k in names}, doc)
