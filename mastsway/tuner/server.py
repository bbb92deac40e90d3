"""Serve the tuner on a local port (uvicorn), print its URL, stop on Ctrl-C.

Bound to 127.0.0.1 only (other users of the machine still reach it: the token of
:mod:`mastsway.tuner.guard` keeps them out); port 0 picks a free one.  The socket
is bound here, before the server starts, so the URL printed is the one that answers.
"""
from __future__ import annotations

import secrets
import socket

from mastsway.errors import MastswayInputError

HOST = "127.0.0.1"


def new_token() -> str:
    """A fresh random token for one tuner session (256 bits, URL-safe)."""
    return secrets.token_urlsafe(32)


def bind(port: int) -> socket.socket:
    """A listening TCP socket on 127.0.0.1:``port``; one line of error if it cannot be had."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)   # a restart on the same --port
    try:
        sock.bind((HOST, port))
    except OSError as exc:
        sock.close()
        raise MastswayInputError(f"port {port}: cannot listen on {HOST} "
                                 f"({exc.strerror or exc})") from None
    sock.listen(128)
    return sock


def port_of(sock: socket.socket) -> int:
    return sock.getsockname()[1]


def url_of(sock: socket.socket, token: str) -> str:
    """The URL to open: its ``?token=`` lets the browser in (a cookie after the first visit)."""
    return f"http://{HOST}:{port_of(sock)}/?token={token}"


def serve(app, sock: socket.socket) -> None:
    """Run ``app`` on ``sock`` until interrupted (uvicorn, one process, no reload)."""
    import uvicorn

    config = uvicorn.Config(app, log_level="warning", access_log=False, lifespan="off",
                            server_header=False)
    uvicorn.Server(config).run(sockets=[sock])
