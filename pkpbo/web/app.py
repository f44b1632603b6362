r"""``pkpbo serve``: the passenger page, the engineer page and their JSON API (Starlette).

API (JSON; every answer names the pair it answers):

* ``GET /api/state`` -> ``{"answers", "planning", "pending": null | {"pair_id", "a", "b"},
  "driving", "progress", "error"}``; each ride has ``theta``, ``lap_time_s``,
  ``peak_braking_g``, ``peak_cornering_g`` and ``comfort`` (or ``error``).
* ``POST /api/answer`` ``{"pair_id": int, "winner": "a" | "b" | "none"}``: committed to
  the session file before the response; a pair that is not the pending one gets 409.
* ``POST /api/undo``; ``POST /api/driving`` ``{"pair_id", "ride": "a" | "b" | null}``.
* ``GET /api/engineer`` (profiles, best theta, prior, settings), ``GET /api/history``,
  ``GET /api/export`` (zip of ``learned_theta.json`` and ``history.csv``).

With a token, every request carries ``Authorization: Bearer TOKEN`` (pages and the
export link may pass ``?token=TOKEN``).
"""

from __future__ import annotations

import ipaddress
import json
import secrets
import socket
from importlib import resources
from typing import Any

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.middleware import Middleware
from starlette.middleware.base import BaseHTTPMiddleware
from starlette.requests import Request
from starlette.responses import HTMLResponse, JSONResponse, Response
from starlette.routing import Route

from botorch_pkpbo.session import AnswerError, ConcurrentAnswerError, SessionError
from pkpbo.web.owner import ConflictError, SessionOwner


class BadRequest(ValueError):
    r"""A request body that is not what the endpoint takes."""


def create_app(owner: SessionOwner, token: str | None = None) -> Starlette:
    r"""The ASGI app serving ``owner``'s session.

    Args:
        owner: The session's owner.
        token: If given, required as ``Authorization: Bearer TOKEN`` (or ``?token=``).

    Returns:
        A Starlette application.
    """

    async def state(request: Request) -> Response:
        return JSONResponse(owner.state())

    async def engineer_state(request: Request) -> Response:
        return JSONResponse(owner.engineer())

    async def history(request: Request) -> Response:
        return JSONResponse(await run_in_threadpool(owner.history))

    async def answer(request: Request) -> Response:
        body = await _json_body(request, {"pair_id": int, "winner": str})
        return JSONResponse(await run_in_threadpool(owner.answer, body["pair_id"], body["winner"]))

    async def undo(request: Request) -> Response:
        return JSONResponse(await run_in_threadpool(owner.undo))

    async def driving(request: Request) -> Response:
        body = await _json_body(request, {"pair_id": int, "ride": (str, type(None))})
        return JSONResponse(owner.set_driving(body["pair_id"], body["ride"]))

    async def export(request: Request) -> Response:
        content = await run_in_threadpool(owner.export)
        name = f"{owner.path.stem}-export.zip"
        return Response(content, media_type="application/zip",
                        headers={"Content-Disposition": f'attachment; filename="{name}"'})

    def page(name: str):
        html = resources.files("pkpbo.web").joinpath("pages", name).read_text(encoding="utf-8")  # read once

        async def serve_page(request: Request) -> Response:
            return HTMLResponse(html)
        return serve_page

    routes = [
        Route("/", page("passenger.html")),
        Route("/engineer", page("engineer.html")),
        Route("/api/state", state),
        Route("/api/engineer", engineer_state),
        Route("/api/history", history),
        Route("/api/answer", answer, methods=["POST"]),
        Route("/api/undo", undo, methods=["POST"]),
        Route("/api/driving", driving, methods=["POST"]),
        Route("/api/export", export),
    ]
    middleware = [Middleware(TokenMiddleware, token=token)] if token else []
    return Starlette(routes=routes, middleware=middleware, exception_handlers=_ERROR_HANDLERS)


class TokenMiddleware(BaseHTTPMiddleware):
    r"""Refuse (401) every request without ``Authorization: Bearer TOKEN`` or ``?token=TOKEN``."""

    def __init__(self, app: Any, token: str) -> None:
        super().__init__(app)
        self.token = token

    async def dispatch(self, request: Request, call_next: Any) -> Response:
        header = request.headers.get("authorization", "")
        given = header[7:] if header.lower().startswith("bearer ") else request.query_params.get("token", "")
        if not secrets.compare_digest(given.encode(), self.token.encode()):
            return JSONResponse({"error": "missing or wrong token: send Authorization: Bearer TOKEN"},
                                status_code=401)
        return await call_next(request)


async def _json_body(request: Request, fields: dict[str, type | tuple[type, ...]]) -> dict[str, Any]:
    try:
        body = json.loads(await request.body())
    except (ValueError, UnicodeDecodeError) as exc:
        raise BadRequest(f"the body is not JSON ({exc}).") from exc
    if not isinstance(body, dict):
        raise BadRequest("the body must be a JSON object.")
    for name, kind in fields.items():
        if name not in body:
            raise BadRequest(f"missing field {name!r}.")
        value = body[name]
        if isinstance(value, bool) or not isinstance(value, kind):  # JSON true is no pair id
            raise BadRequest(f"field {name!r} has the wrong type ({type(value).__name__}).")
    return body


def _error(status: int):
    async def handler(request: Request, exc: Exception) -> Response:
        return JSONResponse({"error": str(exc)}, status_code=status)
    return handler


_ERROR_HANDLERS = {
    BadRequest: _error(400),
    ConflictError: _error(409),
    ConcurrentAnswerError: _error(409),
    AnswerError: _error(400),
    SessionError: _error(503),  # the file refused a write (read-only, full disk): nothing was recorded
}


def is_loopback(host: str) -> bool:
    r"""Whether ``host`` names this machine only (``localhost``, ``127.0.0.0/8``, ``::1``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_port_free(host: str, port: int) -> None:
    r"""Raise ``ValueError`` (before anything starts) if ``host:port`` cannot be listened on."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as exc:
            raise ValueError(f"cannot listen on {host}:{port} ({exc.strerror}); choose another --port.") from exc


def serve(path: str, host: str = "127.0.0.1", port: int = 8000, token: str | None = None,
          precompute: bool = True) -> None:
    r"""Serve a session file until interrupted (``pkpbo serve``).

    Serving beyond loopback requires a token; without ``token`` one is generated and
    printed with the page's address. ``precompute``: see
    :class:`~pkpbo.web.owner.SessionOwner`.
    """
    import uvicorn

    if not is_loopback(host) and not token:
        token = secrets.token_urlsafe(16)
    check_port_free(host, port)
    owner = SessionOwner(path, precompute=precompute)
    try:
        suffix = f"?token={token}" if token else ""
        shown = socket.gethostname() if host in ("0.0.0.0", "::") else host
        print(f"serving {path}: passenger page http://{shown}:{port}/{suffix} , "
              f"engineer page http://{shown}:{port}/engineer{suffix}", flush=True)
        if host in ("0.0.0.0", "::"):
            print(f"(from another device use this machine's name or address on its network; "
                  f"here: http://127.0.0.1:{port}/{suffix})", flush=True)
        if token:
            print(f"token: {token} (every request needs Authorization: Bearer {token})", flush=True)
        uvicorn.run(create_app(owner, token), host=host, port=port, log_level="warning")
    finally:
        owner.close()
