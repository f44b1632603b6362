r"""``pkpbo serve``: the passenger page, the engineer page and their JSON API (Starlette).

API (JSON; every answer names the pair it answers):

* ``GET /api/state`` -> ``{"answers", "planning", "pending": null | {"pair_id", "a", "b"},
  "driving", "progress", "error"}``; each ride has ``theta``, ``lap_time_s``,
  ``peak_braking_g``, ``peak_cornering_g`` and ``comfort`` (or ``error``).
* ``POST /api/answer`` ``{"pair_id": int, "winner": "a" | "b" | "none"}``: committed to
  the session file before the response; a pair that is not the pending one gets 409.
* ``POST /api/undo`` ``{"pair_id": int}``: withdraws the last answer if it is that
  pair's (409 otherwise); ``POST /api/driving`` ``{"pair_id", "ride": "a" | "b" | null}``.
* ``GET /api/engineer`` (profiles, best theta, prior, settings), ``GET /api/history``,
  ``GET /api/export`` (zip of ``learned_theta.json`` and ``history.csv``);
* ``GET /plots/pair-speed.svg``, ``/plots/pair-gg.svg``, ``/plots/best-speed.svg``: the
  engineer page's plots (:mod:`pkpbo.web.plots`).

``GET /api/state`` also names ``last_answer_id``, the pair an undo withdraws. Every
request is checked (:mod:`pkpbo.web.security`): its ``Host`` and origin, ``POST``
bodies as ``application/json`` of at most 16 KB. With a token (off loopback), every
request carries ``Authorization: Bearer TOKEN`` or the cookie a page opened once with
``?token=TOKEN`` received.
"""

from __future__ import annotations

import ipaddress
import json
import secrets
import socket
from collections.abc import Iterable
from importlib import resources
from typing import Any

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.middleware import Middleware
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Route

from botorch_pkpbo.session import AnswerError, ConcurrentAnswerError, SessionError
from pkpbo.web.owner import ConflictError, SessionOwner
from pkpbo.web.plots import Series, gg_plot, speed_plot
from pkpbo.web.security import MAX_BODY_BYTES, SecurityMiddleware, TokenMiddleware

#: What ``Host`` may say on loopback.
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")


def _pair_series(engineer: dict[str, Any]) -> list[Series]:
    profiles = engineer["profiles"] if engineer["pending"] else {}
    return [
        Series(f"ride {k.upper()}", profiles[k], color)
        for k, color in (("a", "#1f77b4"), ("b", "#ff7f0e"))
        if k in profiles
    ]


def _best_series(engineer: dict[str, Any]) -> list[Series]:
    def after(entry: dict[str, Any]) -> str:
        return f"after {entry['answers']} answer{'' if entry['answers'] == 1 else 's'}"

    best = engineer["best"]
    out = (
        [Series(f"previous best ({after(best[0])})", best[0]["profile"], "#888", dashed=True)] if len(best) > 1 else []
    )
    if best:
        out.append(Series(f"best ({after(best[-1])})", best[-1]["profile"], "#2ca02c"))
    return out


#: The engineer page's plots: ``/plots/<name>.svg``.
PLOTS = {
    "pair-speed": lambda e: speed_plot(_pair_series(e), "pending pair"),
    "pair-gg": lambda e: gg_plot(_pair_series(e), "pending pair: g-g"),
    "best-speed": lambda e: speed_plot(_best_series(e), "best theta so far"),
}


class BadRequest(ValueError):
    r"""A request body that is not what the endpoint takes."""


class BodyTooLarge(BadRequest):
    r"""A request body beyond :data:`~pkpbo.web.security.MAX_BODY_BYTES`."""


def create_app(
    owner: SessionOwner, token: str | None = None, allowed_hosts: Iterable[str] = LOOPBACK_NAMES
) -> Starlette:
    r"""The ASGI app serving ``owner``'s session.

    Args:
        owner: The session's owner.
        token: If given, required on every request (:class:`~pkpbo.web.security.TokenMiddleware`).
        allowed_hosts: The names and addresses (no port) the server answers to in ``Host``
            (:class:`~pkpbo.web.security.SecurityMiddleware`).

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
        body = await _json_body(request, {"pair_id": int})
        return JSONResponse(await run_in_threadpool(owner.undo, body["pair_id"]))

    async def driving(request: Request) -> Response:
        body = await _json_body(request, {"pair_id": int, "ride": (str, type(None))})
        return JSONResponse(owner.set_driving(body["pair_id"], body["ride"]))

    async def plot(request: Request) -> Response:
        name = request.path_params["name"]
        if name not in PLOTS:
            return JSONResponse({"error": f"no plot {name!r}; there are {sorted(PLOTS)}."}, status_code=404)
        svg = await run_in_threadpool(PLOTS[name], owner.engineer())
        return Response(svg, media_type="image/svg+xml")

    async def export(request: Request) -> Response:
        content = await run_in_threadpool(owner.export)
        name = f"{owner.path.stem}-export.zip"
        return Response(
            content, media_type="application/zip", headers={"Content-Disposition": f'attachment; filename="{name}"'}
        )

    page = static_page
    routes = [
        Route("/", page("passenger.html")),
        Route("/engineer", page("engineer.html")),
        Route("/passenger.js", page("passenger.js", "text/javascript")),
        Route("/engineer.js", page("engineer.js", "text/javascript")),
        Route("/favicon.svg", page("favicon.svg", "image/svg+xml")),
        Route("/favicon.ico", page("favicon.svg", "image/svg+xml")),
        Route("/api/state", state),
        Route("/api/engineer", engineer_state),
        Route("/api/history", history),
        Route("/api/answer", answer, methods=["POST"]),
        Route("/api/undo", undo, methods=["POST"]),
        Route("/api/driving", driving, methods=["POST"]),
        Route("/api/export", export),
        Route("/plots/{name}.svg", plot),
    ]
    middleware = [Middleware(SecurityMiddleware, allowed_hosts=allowed_hosts)]
    if token:
        middleware.append(Middleware(TokenMiddleware, token=token))
    return Starlette(routes=routes, middleware=middleware, exception_handlers=_ERROR_HANDLERS)


def static_page(name: str, media_type: str = "text/html"):
    r"""An endpoint serving ``pkpbo/web/pages/<name>`` (read once)."""
    content = resources.files("pkpbo.web").joinpath("pages", name).read_bytes()

    async def serve_page(request: Request) -> Response:
        return Response(content, media_type=media_type)

    return serve_page


async def _limited_body(request: Request) -> bytes:
    r"""The body, read no further than :data:`MAX_BODY_BYTES` (a body sent without its
    length is cut off there too)."""
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > MAX_BODY_BYTES:
            raise BodyTooLarge(f"the body is larger than {MAX_BODY_BYTES} bytes.")
        chunks.append(chunk)
    return b"".join(chunks)


async def _json_body(request: Request, fields: dict[str, type | tuple[type, ...]]) -> dict[str, Any]:
    raw = await _limited_body(request)
    try:
        body = json.loads(raw)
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
    BodyTooLarge: _error(413),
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


def lan_address() -> str | None:
    r"""This machine's address on its local network (the one a phone there reaches), or
    ``None`` without a network. No packet is sent: a UDP socket is only pointed at a
    private address to learn which interface the machine would use."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.connect(("10.255.255.255", 1))
            address = probe.getsockname()[0]
        except OSError:
            return None
    return None if ipaddress.ip_address(address).is_loopback else address


def served_names(host: str) -> tuple[list[str], str]:
    r"""``(names the server answers to, the name to print)`` for the interface ``host``."""
    if is_loopback(host):
        return [*LOOPBACK_NAMES, host], host
    names = [*LOOPBACK_NAMES, socket.gethostname(), f"{socket.gethostname()}.local"]
    if host in ("0.0.0.0", "::"):
        address = lan_address()
        names += [address] if address else []
        return names, address or "127.0.0.1"
    return [*names, host], host


def base_url(shown: str, port: int) -> str:
    r"""``http://<shown>:<port>`` for the printed name of :func:`served_names` (an IPv6
    address in brackets)."""
    return f"http://{f'[{shown}]' if ':' in shown else shown}:{port}"


def print_qr_code(url: str) -> None:
    r"""The URL as a QR code in the terminal, for a phone's camera (if ``segno`` is installed)."""
    try:
        import segno
    except ImportError:
        print("(install the 'web' extra for a QR code of this address)", flush=True)
        return
    segno.make(url, error="m").terminal(compact=True)


def serve(
    path: str, host: str = "127.0.0.1", port: int = 8000, token: str | None = None, precompute: bool = True
) -> None:
    r"""Serve a session file until interrupted (``pkpbo serve``).

    Serving beyond loopback requires a token; without ``token`` one is generated. The
    printed passenger address (this machine's address on its network, and as a QR code)
    carries it once: the page stores it in a cookie and drops it from the address bar.
    ``precompute``: see :class:`~pkpbo.web.owner.SessionOwner`.
    """
    import uvicorn

    if not is_loopback(host) and not token:
        token = secrets.token_urlsafe(16)
    check_port_free(host, port)
    names, shown = served_names(host)
    owner = SessionOwner(path, precompute=precompute)
    try:
        suffix = f"?token={token}" if token else ""
        base = base_url(shown, port)
        passenger = f"{base}/{suffix}"
        print(f"serving {path}: passenger page {passenger} , engineer page {base}/engineer{suffix}", flush=True)
        if not is_loopback(host):
            print_qr_code(passenger)
            print(f"token: {token} (API clients send Authorization: Bearer {token})", flush=True)
        uvicorn.run(create_app(owner, token, names), host=host, port=port, log_level="warning")
    finally:
        owner.close()
