"""The ``mastsway`` executable: hands the command to a running command server, or runs it here.

Starting Python, numpy and numba and loading the cached kernels costs about a
second before any work (numba alone: ~0.5 s for even a one-line cached
kernel).  ``mastsway server start`` keeps one process with all of that loaded
(:mod:`mastsway.cli.server`); while it runs, this launcher passes each command
(arguments, working folder, environment and its own stdin/stdout/stderr) over
a Unix socket, the server forks a child that runs it exactly as
:func:`mastsway.cli.main` would, and the launcher exits with the child's exit
code.  Without a server, or with ``MASTSWAY_SERVER=0``, the command runs in
this process.  The socket's name carries a hash of the package's sources, so
a server started before the code changed is never used.

Only the standard library is imported here, so that handing over costs no
more than starting Python.
"""
from __future__ import annotations

import json
import os
import signal
import socket
import sys

from mastsway.command_socket import socket_path

def forward(argv: list[str]) -> int | None:
    """Run ``mastsway argv`` on the server; its exit code, or None when no server answers."""
    path = socket_path()
    if not path.exists():
        return None
    conn = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    try:
        conn.connect(str(path))
    except OSError:
        conn.close()
        return None
    request = json.dumps({"argv": argv, "cwd": os.getcwd(), "env": dict(os.environ)}).encode()
    with conn:
        try:
            socket.send_fds(conn, [request], [0, 1, 2])
        except OSError:                       # a closed standard stream: run here
            return None
        reply = conn.recv(4096)
        if not reply:
            return None                       # the server went away before forking: run here
        pid = json.loads(reply)["pid"]
        signal.signal(signal.SIGINT, lambda *_: os.kill(pid, signal.SIGINT))
        signal.signal(signal.SIGTERM, lambda *_: os.kill(pid, signal.SIGTERM))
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
