"""The tuner's web application (Starlette): the page and its JSON API.

Routes (JSON bodies; values in file units, see :mod:`mastsway.tuner.session`):

==========================  ====================================================
``GET /``                   the page (``static/index.html``), ``/static/*`` its files
``GET /api/state``          set-up, sliders, measured sway, recording error if any
``POST /api/recording``     ``{"path", "marker_map", "axis", "release_time", "sway_csv"}``
``POST /api/simulate``      ``{"parameters": {...}}`` -> simulated sway, J, RMS, offsets
``POST /api/analysis``      ``{"parameters": {...}}`` -> f/zeta/A, dJ/d ln p (normalised)
``POST /api/save``          ``{"parameters": {...}, "name": "file", "overwrite": false}``
                            -> the TOML written; 409 if it exists and not overwrite
``POST /api/refine``        ``{"parameters": {...}}`` -> starts "fit from here"
``GET /api/refine``         its progress (poll); ``POST /api/refine/cancel``
==========================  ====================================================

Every request passes :class:`~mastsway.tuner.guard.LocalGuard` first (Host,
token, Origin, JSON content type, body size).  Bad input (a value outside the
bounds, a recording that does not load, JSON nested deeper than
:data:`MAX_DEPTH`) is answered 400 with ``{"error": "one line"}``, which the page
shows and the terminal prints as ``mastsway: error: ...``; nothing a request
sends can stop the server.
"""
from __future__ import annotations

import json
import traceback
from importlib import resources

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.middleware import Middleware
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from mastsway.errors import MastswayError, MastswayInputError
from mastsway.files.jsonsafe import json_safe
from mastsway.tuner.guard import MAX_BODY, LocalGuard
from mastsway.tuner.session import RecordingRequest, SaveConflict, TuneSession

STATIC = resources.files("mastsway.tuner") / "static"
MAX_DEPTH = 16      #: nesting of a request's JSON (the API needs 2)


def create_app(session: TuneSession, token: str, port: int, max_body: int = MAX_BODY) -> Starlette:
    """The ASGI application serving ``session`` (shared by every tab) at
    ``http://127.0.0.1:port/`` to holders of ``token``."""

    def respond(call, *args) -> JSONResponse:
        try:
            return JSONResponse(json_safe(call(*args)))
        except SaveConflict as exc:
            session.log(f"mastsway: error: {exc}")
            return JSONResponse({"error": str(exc)}, status_code=409)
        except MastswayError as exc:
            session.log(f"mastsway: error: {exc}")
            return JSONResponse({"error": str(exc)}, status_code=400)
        except Exception as exc:  # noqa: BLE001 - a request must never take the server down
            traceback.print_exc()
            return JSONResponse({"error": f"internal error: {type(exc).__name__}: {exc}"},
                                status_code=500)

    async def body(request: Request) -> dict:
        try:
            data = json.loads(await request.body())
        except RecursionError:
            raise MastswayInputError(f"the request's JSON is nested deeper than {MAX_DEPTH} "
                                     f"levels") from None
        except ValueError:
            raise MastswayInputError("the request is not JSON") from None
        if _depth(data) > MAX_DEPTH:
            raise MastswayInputError(f"the request's JSON is nested deeper than {MAX_DEPTH} levels")
        if not isinstance(data, dict):
            raise MastswayInputError("the request must be a JSON object")
        return data

    def parameters_of(data: dict) -> dict:
        params = data.get("parameters", {})
        if not isinstance(params, dict):
            raise MastswayInputError("parameters must be an object {name: value}")
        return params

    def endpoint(method):
        async def handler(request: Request) -> JSONResponse:
            try:
                data = await body(request)
            except MastswayInputError as exc:
                return JSONResponse({"error": str(exc)}, status_code=400)
            return await run_in_threadpool(respond, method, data)
        return handler

    async def index(_: Request):
        return FileResponse(str(STATIC / "index.html"), headers={"Cache-Control": "no-store"})

    async def state(_: Request):
        return await run_in_threadpool(respond, session.describe)

    async def refine_status(_: Request):
        return await run_in_threadpool(respond, session.refine_status)

    async def refine_cancel(_: Request):
        return await run_in_threadpool(respond, session.cancel_refine)

    def load_recording(data: dict) -> dict:
        path = data.get("path")
        if not isinstance(path, str) or not path.strip():
            raise MastswayInputError("recording: give the path of a recording file")
        release = data.get("release_time")
        try:
            release = None if release in (None, "") else float(release)
        except (TypeError, ValueError):
            raise MastswayInputError(f"release time {release!r}: not a number") from None
        error = session.load(RecordingRequest(path.strip(), data.get("marker_map") or None,
                                              str(data.get("axis") or "x"), release,
                                              bool(data.get("sway_csv"))))
        if error:
            raise MastswayInputError(error)
        return session.describe()

    routes = [
        Route("/", index),
        Route("/api/state", state),
        Route("/api/recording", endpoint(load_recording), methods=["POST"]),
        Route("/api/simulate", endpoint(lambda d: session.simulate(parameters_of(d))),
              methods=["POST"]),
        Route("/api/analysis", endpoint(lambda d: session.analysis(parameters_of(d))),
              methods=["POST"]),
        Route("/api/save", endpoint(lambda d: session.save(parameters_of(d), str(d.get("name", "")),
                                                           overwrite=d.get("overwrite") is True)),
              methods=["POST"]),
        Route("/api/refine", endpoint(lambda d: session.start_refine(parameters_of(d))),
              methods=["POST"]),
        Route("/api/refine", refine_status, methods=["GET"]),
        Route("/api/refine/cancel", refine_cancel, methods=["POST"]),
        Mount("/static", StaticFiles(directory=str(STATIC)), name="static"),
    ]
    return Starlette(routes=routes, middleware=[
        Middleware(LocalGuard, token=token, port=port, max_body=max_body)])


def _depth(data) -> int:
    """How deeply ``data`` (parsed JSON) nests lists and objects, without recursion."""
    deepest, todo = 0, [(data, 1)]
    while todo:
        item, level = todo.pop()
        if isinstance(item, (dict, list)):
            deepest = max(deepest, level)
            if level > MAX_DEPTH:
                break
            todo += [(v, level + 1) for v in (item.values() if isinstance(item, dict) else item)]
    return deepest
