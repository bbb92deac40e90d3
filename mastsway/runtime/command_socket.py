"""Where the command server listens, and who may talk to it.

Shared by the launcher (:mod:`mastsway.__main__`, the client) and the server
(:mod:`mastsway.cli.server`); standard library only.  The socket lives in a
folder only its owner can enter (mode 0700, owned by the user: checked by both
sides, :func:`private_dir_problem`), and each side checks that the process at
the other end of the socket runs as the same user (``SO_PEERCRED``,
:func:`peer_uid`).  The socket's name carries :func:`server_key`: a hash of the
package's sources, Python's version and the installed distributions, so that a
server started before any of them changed is never used.
"""
from __future__ import annotations

import hashlib
import os
import socket
import stat
import struct
import sys
from pathlib import Path

from mastsway.runtime.kernel_cache import PACKAGE, cache_root, files_hash

MAX_MESSAGE = 1 << 20       #: bytes of one request (arguments and environment)
MAX_SOCKET_PATH = 100       #: characters of a socket path (Linux allows 107)


def installed_distributions() -> list[str]:
    """``name-version`` of every distribution installed in the ``site-packages`` (or
    ``dist-packages``) folders on ``sys.path`` (its ``.dist-info`` or ``.egg-info`` folder's
    name), sorted: numpy, scipy, llvmlite and the rest.  Not the script's or working
    folder: the key must not depend on where a command is started.

    Read from the folder listings: ``importlib.metadata`` would add ~0.15 s to every command."""
    names = set()
    for entry in sys.path:
        if os.path.basename(entry.rstrip("/")) not in ("site-packages", "dist-packages"):
            continue
        try:
            names.update(n.rsplit(".", 1)[0] for n in os.listdir(entry)
                         if n.endswith((".dist-info", ".egg-info")))
        except OSError:
            continue
    return sorted(names)


def server_key() -> str:
    """16 hex digits over the package's sources and data files, Python's version and the
    installed distributions' versions (:func:`installed_distributions`)."""
    return files_hash(sorted(p for p in PACKAGE.rglob("*") if p.suffix in (".py", ".toml")
                             and "__pycache__" not in p.parts),
                      "\n".join([sys.version, *installed_distributions()]))


def server_dir() -> Path:
    """Where servers put their sockets: ``$MASTSWAY_SERVER_DIR``, else ``servers`` in the
    kernel cache root."""
    if os.environ.get("MASTSWAY_SERVER_DIR"):
        return Path(os.environ["MASTSWAY_SERVER_DIR"])
    return cache_root() / "servers"


def socket_path(key: str | None = None) -> Path | None:
    """The socket of the server for these sources; None when there is no private place for it.

    A path too long for a Unix socket moves to ``$XDG_RUNTIME_DIR/mastsway`` (a per-user
    folder), its name then also naming the folder it replaces; never to a shared folder."""
    folder = server_dir()
    path = folder / f"server-{key or server_key()}.sock"
    if len(str(path)) <= MAX_SOCKET_PATH:
        return path
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if not runtime:
        return None
    tag = hashlib.sha256(str(folder.absolute()).encode()).hexdigest()[:8]
    path = Path(runtime) / "mastsway" / f"{path.stem}-{tag}.sock"
    return path if len(str(path)) <= MAX_SOCKET_PATH else None


def no_socket_reason() -> str:
    """Why :func:`socket_path` is None (one line)."""
    return (f"the socket path in {server_dir()} is too long for a Unix socket and $XDG_RUNTIME_DIR "
            f"gives no short private one; set MASTSWAY_SERVER_DIR to a shorter private folder")


def private_dir_problem(folder: Path) -> str | None:
    """Why ``folder`` may not hold the server's socket (one line), or None: it must be a real
    folder (not a link), owned by this user, that nobody else may enter (no group or other
    permission bits)."""
    try:
        st = os.lstat(folder)
    except FileNotFoundError:
        return f"{folder}: no such folder"
    except OSError as exc:
        return f"{folder}: {exc.strerror}"
    if not stat.S_ISDIR(st.st_mode):
        return f"{folder}: not a folder (a link or a file)"
    if st.st_uid != os.getuid():
        return f"{folder}: owned by uid {st.st_uid}, not by you (uid {os.getuid()})"
    if st.st_mode & 0o077:
        return f"{folder}: mode {stat.S_IMODE(st.st_mode):04o} lets others in (must be 0700)"
    return None


def make_private_dir(folder: Path) -> str | None:
    """Create ``folder`` (and its parents) with mode 0700 if it is missing; then as
    :func:`private_dir_problem` (an existing folder's mode is never changed)."""
    if not os.path.lexists(folder):
        try:
            folder.parent.mkdir(parents=True, exist_ok=True)
            os.mkdir(folder, 0o700)
            os.chmod(folder, 0o700)          # whatever the umask
        except FileExistsError:
            pass
        except OSError as exc:
            return f"{folder}: {exc.strerror}"
    return private_dir_problem(folder)


def peer_uid(conn: socket.socket) -> int:
    """The user id of the process at the other end of the Unix socket ``conn`` (``SO_PEERCRED``)."""
    creds = conn.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
    return struct.unpack("3i", creds)[1]


def peer_problem(conn: socket.socket) -> str | None:
    """Why the peer of ``conn`` may not be talked to (another user), or None."""
    uid = peer_uid(conn)
    return None if uid == os.getuid() else f"the process at the other end runs as uid {uid}, not as you " \
                                           f"(uid {os.getuid()})"


def connect(path: Path) -> tuple[socket.socket | None, str | None]:
    """A connection to the server at ``path`` after checking its folder and its peer:
    ``(conn, None)``; ``(None, None)`` when no server listens; ``(None, why)`` when one
    listens that may not be trusted (the request must not be sent)."""
    if not os.path.lexists(path):
        return None, None
    problem = private_dir_problem(path.parent)
    if problem:
        return None, f"socket folder {problem}"
    conn = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    try:
        conn.connect(str(path))
        problem = peer_problem(conn)
    except OSError:
        conn.close()
        return None, None
    if problem:
        conn.close()
        return None, f"{path}: {problem}"
    return conn, None
