r"""``pkpbo serve STUDY``: every passenger's page and the engineer's overview from one server.

* ``/p/<id>/`` is passenger ``<id>``'s page, ``/p/<id>/engineer`` their engineer page,
  ``/p/<id>/api/...`` their API: :func:`pkpbo.web.app.create_app` on their session,
  behind their own token (``tokens.json`` of the study). A passenger's token opens
  their own pages only: another passenger's answer 401, however it is sent.
* ``/`` is the overview (every passenger's answers, pending pair, recommended style, in a
  study with earlier passengers whom their model weighs, and links to their pages),
  ``/api/study`` its JSON; both need the engineer's token.

A passenger's session is opened (and its planning started) on the first request that
carries their token, so a study of many passengers costs nothing for those not riding.
Every request passes :class:`~pkpbo.web.security.SecurityMiddleware` (``Host``, origin,
content type, body size, the security headers).
"""

from __future__ import annotations

import os
import re
import threading
from collections.abc import Callable, Iterable
from pathlib import Path

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.middleware import Middleware
from starlette.requests import Request
from starlette.responses import JSONResponse, Response
from starlette.routing import Route

from botorch_pkpbo.session import SessionError
from pkpbo.participant_study import (
    ENGINEER,
    ID_PREFIX,
    PASSENGERS,
    overview_rows,
    study_config,
    study_tokens,
    weights_text,
)
from pkpbo.web.app import LOOPBACK_NAMES, create_app, static_page
from pkpbo.web.compute_slots import ComputeSlots
from pkpbo.web.owner import SessionOwner
from pkpbo.web.plots import recommendations_plot
from pkpbo.web.security import ASGIApp, Scope, SecurityMiddleware, TokenMiddleware, send_plain
from planner import DEFAULT_THETA_BOUNDS

#: Where passengers' pages live: ``/p/<id>/``.
PASSENGER_ROOT = "/p/"
#: What a passenger id looks like (``P001``): anything else is no passenger.
PASSENGER_ID = re.compile(rf"{ID_PREFIX}[0-9]+")


class PassengerApps:
    r"""Each passenger's app, behind their token; the session opened on first use.

    Args:
        folder: The study folder.
        owner_factory: ``path -> SessionOwner`` (the default opens the session's planner).
        allowed_hosts: Names the server answers to in ``Host`` (the passengers' apps check too).
    """

    def __init__(
        self, folder: Path, owner_factory: Callable[[Path], SessionOwner], allowed_hosts: Iterable[str]
    ) -> None:
        self.folder = folder
        self.owner_factory = owner_factory
        self.allowed_hosts = list(allowed_hosts)
        self.owners: dict[str, SessionOwner] = {}
        self._entries: dict[str, ASGIApp] = {}
        self._lock = threading.Lock()

    def entry(self, passenger: str) -> ASGIApp | None:
        r"""The passenger's token check in front of their app, or ``None`` if no such passenger."""
        if passenger not in self._entries:
            if not PASSENGER_ID.fullmatch(passenger):  # an id, never a path
                return None
            path = self.folder / PASSENGERS / f"{passenger}.pkpbo"
            token = study_tokens(self.folder).get(passenger) if path.is_file() else None
            if token is None:
                return None
            self._entries[passenger] = TokenMiddleware(self._opened_on_first_use(passenger, path), token)
        return self._entries[passenger]

    def _opened_on_first_use(self, passenger: str, path: Path) -> ASGIApp:
        app: list[ASGIApp] = []

        def open_once() -> ASGIApp:
            with self._lock:
                if not app:
                    owner = self.owner_factory(path)
                    self.owners[passenger] = owner
                    app.append(create_app(owner, allowed_hosts=self.allowed_hosts))  # the token is checked before
            return app[0]

        async def asgi(scope: Scope, receive: Callable, send: Callable) -> None:
            try:
                inner = app[0] if app else await run_in_threadpool(open_once)  # opening plans: off the event loop
            except SessionError as exc:  # e.g. the file is served elsewhere: nothing was opened
                await send_plain(send, 503, f"passenger {passenger}'s session cannot be opened: {exc}")
                return
            await inner(scope, receive, send)

        return asgi

    def close(self) -> None:
        r"""Close every opened session (their files' locks released)."""
        for owner in self.owners.values():
            owner.close()
        self.owners.clear()


def overview_app(folder: Path, token: str, allowed_hosts: Iterable[str]) -> Starlette:
    r"""The engineer's overview of the study, behind the engineer's token."""

    async def study(request: Request) -> Response:
        rows = await run_in_threadpool(overview_rows, folder)
        tokens = study_tokens(folder)
        for row in rows:
            row["page"] = f"{PASSENGER_ROOT}{row['passenger']}/?token={tokens[row['passenger']]}"
            row["engineer_page"] = f"{PASSENGER_ROOT}{row['passenger']}/engineer?token={tokens[row['passenger']]}"
            row["weighs"] = weights_text(row["weights"], row["answers"])
        earlier = bool(study_config(folder).get("earlier_passengers"))
        return JSONResponse({"study": folder.name, "earlier_passengers": earlier, "passengers": rows})

    async def recommendations(request: Request) -> Response:
        rows = await run_in_threadpool(overview_rows, folder)
        known = [(row["passenger"], row["recommended"]) for row in rows if row["recommended"] is not None]
        # every passenger of a study has the planner's default box (participant_study.add_passenger)
        svg = await run_in_threadpool(recommendations_plot, known, DEFAULT_THETA_BOUNDS.tolist())
        return Response(svg, media_type="image/svg+xml", headers={"Cache-Control": "no-store"})

    page = static_page
    routes = [
        Route("/", page("study.html")),
        Route("/plots/recommendations.svg", recommendations),
        Route("/study.js", page("study.js", "text/javascript")),
        Route("/favicon.svg", page("favicon.svg", "image/svg+xml")),
        Route("/favicon.ico", page("favicon.svg", "image/svg+xml")),
        Route("/api/study", study),
    ]
    middleware = [
        Middleware(SecurityMiddleware, allowed_hosts=allowed_hosts),
        Middleware(TokenMiddleware, token=token),
    ]
    return Starlette(routes=routes, middleware=middleware)


#: Fits and ride plans of all passengers at once, at most (the machine's cores, 2 here):
#: more only share the cores and starve the threads that answer requests.
COMPUTE_SLOTS = max(1, min(2, os.cpu_count() or 1))


def shared_slot_owners(precompute: bool = True, slots: int = COMPUTE_SLOTS) -> Callable[[Path], SessionOwner]:
    r"""``path -> SessionOwner`` with ``precompute``, all sharing ``slots`` compute slots
    (``0``: no limit)."""
    if slots < 0:
        raise ValueError(f"compute slots must be 0 (no limit) or more, got {slots}.")
    shared = ComputeSlots(slots) if slots else None

    def open_owner(path: Path) -> SessionOwner:
        return SessionOwner(path, precompute=precompute, compute_slots=shared)

    return open_owner


class StudyApp:
    r"""The study's ASGI app: ``/p/<id>/...`` to that passenger, the rest to the overview.

    Args:
        folder: The study folder (``pkpbo study new``).
        allowed_hosts: Names the server answers to in ``Host``.
        owner_factory: ``path -> SessionOwner`` for a passenger's session file
            (:func:`shared_slot_owners` by default).
    """

    def __init__(
        self,
        folder: Path,
        allowed_hosts: Iterable[str] = LOOPBACK_NAMES,
        owner_factory: Callable[[Path], SessionOwner] | None = None,
    ) -> None:
        hosts = list(allowed_hosts)
        owner_factory = owner_factory or shared_slot_owners()
        tokens = study_tokens(folder)
        self.passengers = PassengerApps(folder, owner_factory, hosts)
        self.overview = overview_app(folder, tokens[ENGINEER], hosts)
        self.security = SecurityMiddleware(self._route, hosts)

    async def __call__(self, scope: Scope, receive: Callable, send: Callable) -> None:
        if scope["type"] != "http":
            await self.overview(scope, receive, send)  # lifespan
            return
        await self.security(scope, receive, send)

    async def _route(self, scope: Scope, receive: Callable, send: Callable) -> None:
        path = scope["path"]
        if not path.startswith(PASSENGER_ROOT):
            await self.overview(scope, receive, send)
            return
        passenger, slash, rest = path[len(PASSENGER_ROOT) :].partition("/")
        entry = await run_in_threadpool(self.passengers.entry, passenger)
        if entry is None:
            await send_plain(send, 404, f"this study has no passenger {passenger!r}.")
            return
        if not slash:  # /p/P001 -> /p/P001/: the page's relative links need the slash
            query = scope.get("query_string", b"")
            location = f"{path}/" + (f"?{query.decode('latin-1')}" if query else "")
            await send_plain(send, 308, "", [(b"location", location.encode())], content_type=b"text/plain")
            return
        root = scope.get("root_path", "") + PASSENGER_ROOT + passenger
        child = {**scope, "root_path": root, "path": "/" + rest, "raw_path": ("/" + rest).encode()}
        await entry(child, receive, send)

    def close(self) -> None:
        r"""Close every passenger's opened session."""
        self.passengers.close()


def study_addresses(folder: Path, base: str) -> list[str]:
    r"""The lines ``pkpbo serve STUDY`` prints: the overview and each passenger's page."""
    tokens = study_tokens(folder)
    lines = [f"overview (engineer): {base}/?token={tokens[ENGINEER]}"]
    for name in sorted(t for t in tokens if t != ENGINEER):
        lines.append(f"  passenger {name}: {base}{PASSENGER_ROOT}{name}/?token={tokens[name]}")
    return lines


def serve_study(
    folder: Path, host: str = "127.0.0.1", port: int = 8000, precompute: bool = True, slots: int | None = None
) -> None:
    r"""Serve a study until interrupted (``pkpbo serve STUDY``): tokens on loopback too,
    as passengers share the server; ``slots``: see :func:`shared_slot_owners`
    (:data:`COMPUTE_SLOTS` if ``None``)."""
    import uvicorn

    from pkpbo.web.app import base_url, check_port_free, served_names

    check_port_free(host, port)
    names, shown = served_names(host)
    app = StudyApp(folder, names, shared_slot_owners(precompute, COMPUTE_SLOTS if slots is None else slots))
    base = base_url(shown, port)
    try:
        print(f"serving study {folder}:", flush=True)
        for line in study_addresses(folder, base):
            print(line, flush=True)
        print("passengers added later are served at once: pkpbo study add prints their page.", flush=True)
        uvicorn.run(app, host=host, port=port, log_level="warning")
    finally:
        app.close()
