"""Where the command server listens: its socket, named by a hash of the package's sources.

Shared by the launcher (:mod:`mastsway.launcher`, the client) and the server
(:mod:`mastsway.cli.server`); standard library only.
"""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from mastsway.kernel_cache import cache_root, files_hash

PACKAGE = Path(__file__).resolve().parent
MAX_MESSAGE = 1 << 20       #: bytes of one request (arguments and environment)


def server_key() -> str:
    """16 hex digits over the package's sources, its data files and Python's version."""
    return files_hash(sorted(p for p in PACKAGE.rglob("*") if p.suffix in (".py", ".toml")
                             and "__pycache__" not in p.parts), sys.version)


def server_dir() -> Path:
    """Where servers put their sockets: ``$MASTSWAY_SERVER_DIR``, else the kernel cache root."""
    if os.environ.get("MASTSWAY_SERVER_DIR"):
        return Path(os.environ["MASTSWAY_SERVER_DIR"])
    return cache_root()


def socket_path(key: str | None = None) -> Path:
    """The socket of the server for these sources (in the temp folder if the path is too long
    for a Unix socket)."""
    path = server_dir() / f"server-{key or server_key()}.sock"
    if len(str(path)) > 100:
        path = Path(tempfile.gettempdir()) / f"mastsway-{os.getuid()}-{path.name}"
    return path
