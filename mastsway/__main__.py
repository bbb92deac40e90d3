"""The ``mastsway`` executable (the installed script and ``python -m mastsway``): hands the
command to a running command server, or runs it here.

Starting Python, numpy and numba and loading the cached kernels costs about a
second before any work (numba alone: ~0.5 s for even a one-line cached
kernel).  ``mastsway server start`` keeps one process with all of that loaded
(:mod:`mastsway.cli.server`); while it runs, this launcher passes each command
(arguments, working folder, environment and its own stdin/stdout/stderr) over
a Unix socket, the server forks a child that runs it exactly as
:func:`mastsway.cli.main` would, and the launcher exits with the child's exit
code.  Without a server, or with ``MASTSWAY_SERVER=0``, the command runs in
this process.  The socket's name carries a hash of the package's sources and
the installed distributions, so a server started before either changed is
never used.  Nothing is sent before the socket's folder (0700, the user's) and
the server's user id (``SO_PEERCRED``) are checked: a socket that fails either
is named in one line on stderr and the command runs here.  The child takes
this process's umask and resource limits; a killed launcher makes the server
end the child's process group.

Only the standard library is imported here, so that handing over costs no
more than starting Python.
"""
from __future__ import annotations

import json
import os
import resource
import signal
import socket
import sys

from mastsway.runtime.command_socket import connect, socket_path


def _umask() -> int:
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


def _rlimits() -> dict[str, list[int]]:
    """This process's resource limits, ``{"RLIMIT_NOFILE": [soft, hard], ...}``."""
    return {name: list(resource.getrlimit(getattr(resource, name)))
            for name in dir(resource) if name.startswith("RLIMIT_")}


def _signal_group(pid: int, sig: int) -> None:
    try:
        os.killpg(pid, sig)
    except OSError:
        pass


def forward(argv: list[str]) -> int | None:
    """Run ``mastsway argv`` on the server; its exit code, or None when no server answers
    (or the one that answers may not be trusted)."""
    path = socket_path()
    if path is None:
        return None
    conn, problem = connect(path)
    if problem:
        print(f"mastsway: not using the command server: {problem}", file=sys.stderr)
    if conn is None:
        return None
    request = json.dumps({"argv": argv, "cwd": os.getcwd(), "env": dict(os.environ),
                          "umask": _umask(), "rlimits": _rlimits()}).encode()
    with conn:
        try:
            socket.send_fds(conn, [request], [0, 1, 2])
        except OSError:                       # a closed standard stream: run here
            return None
        reply = conn.recv(4096)
        if not reply:
            return None                       # the server went away before forking: run here
        pid = json.loads(reply)["pid"]        # the leader of the command's process group
        signal.signal(signal.SIGINT, lambda *_: _signal_group(pid, signal.SIGINT))
        signal.signal(signal.SIGTERM, lambda *_: _signal_group(pid, signal.SIGTERM))
        reply = conn.recv(4096)
    if not reply:
        print("mastsway: error: the command server's process ended without an exit code",
              file=sys.stderr)
        return 1
    return int(json.loads(reply)["exit"])


def main() -> None:
    argv = sys.argv[1:]
    if os.environ.get("MASTSWAY_SERVER", "1") != "0" and argv[:1] != ["server"]:
        code = forward(argv)
        if code is not None:
            sys.exit(code)
    from mastsway.cli import main as cli_main

    cli_main(prog_name="mastsway")


if __name__ == "__main__":  # pragma: no cover
    main()
