"""Who may talk to the tuner: a pure-ASGI middleware in front of every route (page,
static files, JSON API), as Jupyter guards its server.

Each request must pass, in this order (every refusal is ``{"error": "one line"}``):

1. **Host** -- the ``Host`` header is ``127.0.0.1:PORT``, ``localhost:PORT`` or
   ``[::1]:PORT``, else 403 (a DNS-rebound name reaching 127.0.0.1 is refused);
2. **token** -- the session's random token, from the cookie set on the first
   visit, ``?token=...``, ``Authorization: token ...`` or ``X-Mastsway-Token``,
   else 403.  A GET with a right ``?token=`` sets the cookie (HttpOnly,
   SameSite=Strict, named after the port) and answers a page that moves on to the
   same URL without the token;
3. for a state-changing method (POST, PUT, PATCH, DELETE): an ``Origin`` header,
   when present, is this server's own (``http://`` + the Host), else 403; the body
   is ``Content-Type: application/json``, else 415; and at most ``max_body`` bytes,
   else 413 -- a declared ``Content-Length`` over the limit is refused before any
   byte is read, a longer chunked body as soon as the limit is passed.

The body is read here (bounded) and handed to the application whole.
"""
from __future__ import annotations

import html
import json
import secrets
from http.cookies import SimpleCookie
from urllib.parse import parse_qsl, urlencode

MAX_BODY = 1 << 20          #: bytes of a request body (1 MiB)
UNSAFE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})
SECURITY_HEADERS = [(b"x-content-type-options", b"nosniff"), (b"x-frame-options", b"DENY"),
                    (b"referrer-policy", b"no-referrer"),
                    (b"content-security-policy", b"frame-ancestors 'none'")]


def cookie_name(port: int) -> str:
    """The token cookie of the tuner on ``port`` (cookies ignore ports: one name each)."""
    return f"mastsway-tune-{port}"


def allowed_hosts(port: int) -> frozenset[str]:
    return frozenset(f"{h}:{port}" for h in ("127.0.0.1", "localhost", "[::1]"))


class LocalGuard:
    """ASGI middleware: Host, token, Origin, content type and body size (module docstring)."""

    def __init__(self, app, token: str, port: int, max_body: int = MAX_BODY):
        if not token:
            raise ValueError("the tuner needs a token")
        self.app, self.token, self.port, self.max_body = app, token, port, max_body
        self.cookie = cookie_name(port)
        self.hosts = allowed_hosts(port)

    async def __call__(self, scope, receive, send):
        if scope["type"] == "lifespan":
            return await self.app(scope, receive, send)
        if scope["type"] != "http":            # no websockets here
            return await send({"type": "websocket.close", "code": 1008})
        headers = _headers(scope)
        host = headers.get("host", "").lower()
        if host not in self.hosts:
            return await _refuse(send, 403, f"host {host[:80]!r} refused: open the tuner at "
                                            f"http://127.0.0.1:{self.port}/")
        query = parse_qsl(scope.get("query_string", b"").decode("latin-1"), keep_blank_values=True)
        in_query = [v for k, v in query if k == "token"]
        if not self._authorised(headers, in_query):
            return await _refuse(send, 403, "no valid token: open the URL with ?token=... that "
                                            "`mastsway tune` printed")
        method = scope["method"]
        if in_query and method in ("GET", "HEAD"):
            return await self._redirect(scope, send, query)
        if method in UNSAFE_METHODS:
            origin = headers.get("origin")
            if origin is not None and origin.lower() != f"http://{host}":
                return await _refuse(send, 403, f"origin {origin[:80]!r} refused: requests come "
                                                f"from the tuner's own page only")
            media = headers.get("content-type", "").split(";", 1)[0].strip().lower()
            if media != "application/json":
                return await _refuse(send, 415, "the request body must be Content-Type: "
                                                "application/json")
            body = await self._read_body(headers, receive, send)
            if body is None:
                return
            receive = _replay(body, receive)
        return await self.app(scope, receive, _with_headers(send))

    def _authorised(self, headers: dict, in_query: list[str]) -> bool:
        given = list(in_query)
        auth = headers.get("authorization", "")
        if auth[:6].lower() == "token ":
            given.append(auth[6:].strip())
        if "x-mastsway-token" in headers:
            given.append(headers["x-mastsway-token"])
        cookies = SimpleCookie()
        try:
            cookies.load(headers.get("cookie", ""))
        except Exception:  # noqa: BLE001 - a malformed cookie header is just no cookie
            pass
        if self.cookie in cookies:
            given.append(cookies[self.cookie].value)
        expected = self.token.encode()
        return any(secrets.compare_digest(g.encode("utf-8", "replace"), expected) for g in given)

    async def _redirect(self, scope, send, query) -> None:
        """Set the cookie and move on to the same URL without the token.  A page that
        redirects (not a 303): Chromium withholds a SameSite=Strict cookie from a redirect,
        and from every reload after it, when the link was opened from another site."""
        rest = urlencode([(k, v) for k, v in query if k != "token"])
        location = "/" + scope["path"].lstrip("/") + (f"?{rest}" if rest else "")   # never //host
        cookie = f"{self.cookie}={self.token}; Path=/; HttpOnly; SameSite=Strict"
        target = html.escape(location, quote=True)
        body = (f'<!doctype html><meta http-equiv="refresh" content="0;url={target}">'
                f'<title>mastsway tune</title><a href="{target}">mastsway tune</a>\n').encode()
        await send({"type": "http.response.start", "status": 200,
                    "headers": [(b"content-type", b"text/html; charset=utf-8"),
                                (b"set-cookie", cookie.encode()), (b"cache-control", b"no-store"),
                                (b"content-length", str(len(body)).encode()), *SECURITY_HEADERS]})
        await send({"type": "http.response.body", "body": body})

    async def _read_body(self, headers, receive, send) -> bytes | None:
        """The whole body, or None after answering 413 (or when the client went away)."""
        declared = headers.get("content-length")
        if declared is not None:
            try:
                too_long = int(declared) > self.max_body
            except ValueError:
                return await _refuse(send, 400, "bad Content-Length")
            if too_long:
                return await _refuse(send, 413, self._too_large())
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return None
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_body:
                return await _refuse(send, 413, self._too_large())
            chunks.append(chunk)
            if not message.get("more_body", False):
                return b"".join(chunks)

    def _too_large(self) -> str:
        return f"request body over {self.max_body} bytes refused"


def _headers(scope) -> dict[str, str]:
    """Request headers by lower-case name (the last of a repeated one)."""
    return {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}


def _replay(body: bytes, receive):
    sent = False

    async def replay():
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()
    return replay


def _with_headers(send):
    async def sending(message):
        if message["type"] == "http.response.start":
            message = {**message, "headers": [*message.get("headers", []), *SECURITY_HEADERS]}
        await send(message)
    return sending


async def _refuse(send, status: int, message: str) -> None:
    body = json.dumps({"error": message}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode()),
                            (b"cache-control", b"no-store"), *SECURITY_HEADERS]})
    await send({"type": "http.response.body", "body": body})
    return None
