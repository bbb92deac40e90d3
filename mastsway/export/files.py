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
from mastsway.files.jsonsafe import json_safe
from mastsway.files.outputs import check_output_file, staged_file

SUFFIXES = (".npz", ".mat", ".json")


def check_suffix(path: str | Path, option: str = "--out") -> None:
    """One-line error unless ``path`` ends in a known suffix and its folder exists and is writable."""
    path = Path(path)
    if path.suffix.lower() not in SUFFIXES:
        raise MastswayInputError(f"{option} {path}: unknown file type {path.suffix!r} "
                                 f"(known: {', '.join(SUFFIXES)})")
    check_output_file(path, option)


def write_arrays(path: str | Path, arrays: dict[str, np.ndarray], metadata: dict, option: str = "--out") -> None:
    """Write ``arrays`` (name -> ndarray) and ``metadata`` to ``path``, atomically
    (:func:`mastsway.files.outputs.staged_file`: never through a link at ``path``)."""
    check_suffix(path, option)
    path = Path(path)
    suffix = path.suffix.lower()
    meta = json.dumps(json_safe(metadata))
    with staged_file(path, option) as tmp:
        if suffix == ".npz":
            with tmp.open("wb") as fh:          # a file object: numpy appends no suffix
                np.savez(fh, metadata=np.array(meta), **arrays)
        elif suffix == ".mat":
            import scipy.io

            with tmp.open("wb") as fh:
                scipy.io.savemat(fh, {**arrays, "metadata": meta}, do_compression=True)
        else:
            doc = {**json_safe(metadata), "arrays": list(arrays),
                   **{k: json_safe(np.asarray(v).tolist()) for k, v in arrays.items()}}
            tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")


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
