"""Serve the tuner on a local port (uvicorn), print its URL, stop on Ctrl-C.

Bound to 127.0.0.1 by default; port 0 picks a free one.  The socket is bound
here, before the server starts, so the URL printed is the one that answers.
"""
from __future__ import annotations

import socket

from mastsway.errors import MastswayInputError


def bind(host: str, port: int) -> socket.socket:
    """A listening TCP socket on (``host``, ``port``); one line of error if it cannot be had."""
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
        family = infos[0][0]
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(infos[0][4])
    except OSError as exc:
        raise MastswayInputError(f"--host {host} --port {port}: cannot listen there "
                                 f"({exc.strerror or exc})") from None
    sock.listen(128)
    return sock


def url_of(sock: socket.socket) -> str:
    host, port = sock.getsockname()[:2]
    host = f"[{host}]" if ":" in host else host
    return f"http://{host}:{port}/"


def serve(app, sock: socket.socket) -> None:
    """Run ``app`` on ``sock`` until interrupted (uvicorn, one process, no reload)."""
    import uvicorn

    config = uvicorn.Config(app, log_level="warning", access_log=False, lifespan="off")
    uvicorn.Server(config).run(sockets=[sock])
