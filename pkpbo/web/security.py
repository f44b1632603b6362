r"""What keeps other web pages and other machines from driving ``pkpbo serve``.

:class:`SecurityMiddleware`, on every request, loopback too:

* ``Host`` must name this server (a name it was started on, or one of its addresses):
  a page of another site that rebinds its DNS name to 127.0.0.1 gets 421;
* a request that says where it comes from (``Origin``, ``Sec-Fetch-Site``) must come
  from this server's own pages (403); only a page navigation may come from elsewhere (a
  link in a message, a scanned QR code);
* a ``POST`` body must be ``application/json`` (415; a cross-site HTML form cannot send
  that) of at most :data:`MAX_BODY_BYTES` (413);
* every response carries a Content-Security-Policy without inline script and
  ``frame-ancestors 'none'``, ``X-Content-Type-Options: nosniff``,
  ``Referrer-Policy: no-referrer`` and ``Cache-Control: no-store``.

:class:`TokenMiddleware` (off loopback, and for every page of a study): every request
needs the token, as ``Authorization: Bearer TOKEN`` or as the HttpOnly,
``SameSite=Strict`` cookie that a page opened once with ``?token=TOKEN`` sets (for the
app's own path: a study's passenger's cookie is sent to their pages only), while the
server redirects to the same page without the token in the address bar.
"""

from __future__ import annotations

import json
import secrets
from collections.abc import Awaitable, Callable, Iterable
from typing import Any
from urllib.parse import parse_qs

#: Largest POST body accepted (the API's bodies are a few dozen bytes).
MAX_BODY_BYTES = 16 * 1024
TOKEN_COOKIE = "pkpbo_token"
PAGES = ("/", "/engineer")
CONTENT_SECURITY_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
    "img-src 'self' data:; connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; "
    "form-action 'none'"
)
SECURITY_HEADERS = [
    (b"content-security-policy", CONTENT_SECURITY_POLICY.encode()),
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"x-frame-options", b"DENY"),
    (b"cache-control", b"no-store"),
]
Scope = dict[str, Any]
ASGIApp = Callable[[Scope, Callable, Callable], Awaitable[None]]


def host_name(host_header: str) -> str:
    r"""The name of a ``Host`` header without its port (``[::1]:8000`` -> ``::1``)."""
    host = host_header.strip().lower()
    if host.startswith("["):
        return host[1 : host.find("]")] if "]" in host else host
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


async def send_plain(
    send: Callable,
    status: int,
    message: str,
    headers: Iterable[tuple[bytes, bytes]] = (),
    content_type: bytes = b"application/json",
) -> None:
    r"""A short reply (JSON ``{"error": message}`` or an HTML page) with the security headers."""
    if content_type == b"application/json":
        body = json.dumps({"error": message}).encode()
    else:
        body = message.encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [
                (b"content-type", content_type),
                (b"content-length", str(len(body)).encode()),
                *headers,
                *SECURITY_HEADERS,
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


class SecurityMiddleware:
    r"""Host, Origin, content-type and body-size checks, and the security headers (ASGI)."""

    def __init__(self, app: ASGIApp, allowed_hosts: Iterable[str]) -> None:
        r"""
        Args:
            app: The application.
            allowed_hosts: Names and addresses (without port) this server answers to.
        """
        self.app = app
        self.allowed_hosts = {host_name(h) for h in allowed_hosts}

    async def __call__(self, scope: Scope, receive: Callable, send: Callable) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        refusal = self.refusal(scope, headers)
        if refusal is not None:
            await send_plain(send, *refusal)
            return

        async def send_with_headers(message: dict[str, Any]) -> None:
            if message["type"] == "http.response.start":
                known = {k.lower() for k, _ in message.get("headers", [])}
                message = {
                    **message,
                    "headers": [*message.get("headers", []), *[(k, v) for k, v in SECURITY_HEADERS if k not in known]],
                }
            await send(message)

        await self.app(scope, receive, send_with_headers)

    def refusal(self, scope: Scope, headers: dict[str, str]) -> tuple[int, str] | None:
        r"""``(status, message)`` if the request is refused, else ``None``."""
        host = headers.get("host", "")
        if host_name(host) not in self.allowed_hosts:
            return 421, (
                f"this server does not answer to the name {host_name(host)!r}; open the address pkpbo serve printed."
            )
        navigation = scope["method"] in ("GET", "HEAD") and headers.get("sec-fetch-mode") == "navigate"
        origin = headers.get("origin")
        if origin is not None and not navigation and origin != f"{scope.get('scheme', 'http')}://{host}":
            return 403, "requests from other web sites are refused; use the page pkpbo serve printed."
        site = headers.get("sec-fetch-site")
        if site is not None and site not in ("same-origin", "none") and not navigation:
            return 403, "requests from other web sites are refused; use the page pkpbo serve printed."
        if scope["method"] == "POST":
            media = headers.get("content-type", "").split(";")[0].strip().lower()
            if media != "application/json":
                return 415, "send the body as application/json."
            length = headers.get("content-length")
            if length is not None and (not length.isdigit() or int(length) > MAX_BODY_BYTES):
                return 413, f"the body is larger than {MAX_BODY_BYTES} bytes."
        return None


class TokenMiddleware:
    r"""Refuse (401) every request without the token (header or cookie); a page opened
    with ``?token=TOKEN`` gets the cookie and is redirected to its address without it."""

    def __init__(self, app: ASGIApp, token: str) -> None:
        self.app = app
        self.token = token.encode()

    async def __call__(self, scope: Scope, receive: Callable, send: Callable) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        query = {k: v[0] for k, v in parse_qs(scope.get("query_string", b"").decode("latin-1")).items()}
        path, root = scope["path"], scope.get("root_path", "")
        if path in PAGES and "token" in query and self._matches(query["token"]):
            # under a study server the app is mounted at root (/p/<id>): the cookie is that passenger's only
            cookie = f"{TOKEN_COOKIE}={query['token']}; HttpOnly; SameSite=Strict; Path={root}/"
            await send_plain(
                send,
                303,
                "",
                [(b"location", (root + path).encode()), (b"set-cookie", cookie.encode())],
                content_type=b"text/plain",
            )
            return
        if self._matches_any(headers):
            await self.app(scope, receive, send)
            return
        if path in PAGES:
            await send_plain(send, 401, UNAUTHORIZED_PAGE, content_type=b"text/html; charset=utf-8")
        else:
            await send_plain(
                send,
                401,
                "missing or wrong token: send Authorization: Bearer TOKEN",
                [(b"www-authenticate", b'Bearer realm="pkpbo"')],
            )

    def _matches(self, given: str) -> bool:
        return secrets.compare_digest(given.encode(), self.token)

    def _matches_any(self, headers: dict[str, str]) -> bool:
        return any(self._matches(given) for given in self._given(headers))

    @staticmethod
    def _given(headers: dict[str, str]) -> list[str]:
        r"""Every credential sent: the bearer token, else each token cookie (a study's
        overview and a passenger's page each set one, on their own paths)."""
        authorization = headers.get("authorization", "")
        if authorization.lower().startswith("bearer "):
            return [authorization[7:]]
        cookies = (part.strip().partition("=") for part in headers.get("cookie", "").split(";"))
        return [value for name, _, value in cookies if name == TOKEN_COOKIE]


UNAUTHORIZED_PAGE = """<!doctype html><html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1"><title>pkpbo: open the full link</title>
</head><body style="font: 18px system-ui, sans-serif; margin: 2em; max-width: 32em">
<h1>Open the full link</h1>
<p>This page needs the link that <code>pkpbo serve</code> printed (or its QR code), which carries a
one-time key. Ask the engineer for it, open it once, and this device is let in.</p>
</body></html>"""
