"""Guards for a server bound off loopback: only allowed Host names, and the docs behind the API key.

A browser can be led to any address by DNS rebinding, so off loopback a request must name one of the
server's own host names; and the API's documentation (``/docs``, ``/redoc``, ``/openapi.json``), which maps
every route an attacker could probe, is served only with the key. On loopback neither applies.
"""

from __future__ import annotations

from starlette.datastructures import Headers
from starlette.types import ASGIApp, Receive, Scope, Send

from server.admission import API_KEY_HEADER, key_problem
from server.errors import error_response

DOCS_PATHS = frozenset({"/docs", "/docs/oauth2-redirect", "/redoc", "/openapi.json"})


class PublicBindGuard:
    """Refuses requests whose Host is not allowed (400) and unkeyed requests for the docs (401).

    Args:
        app: the app it guards.
        allowed_hosts: lower-case host names without port; None turns both checks off (loopback).
        api_key: the server's key, which the docs need off loopback.
    """

    def __init__(self, app: ASGIApp, *, allowed_hosts: frozenset[str] | None, api_key: str | None) -> None:
        self.app = app
        self.allowed_hosts = allowed_hosts
        self.api_key = api_key

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or self.allowed_hosts is None:
            await self.app(scope, receive, send)
            return
        headers = Headers(scope=scope)
        host = headers.get("host", "")
        if host_name(host) not in self.allowed_hosts:
            refusal = error_response(
                400,
                f"this server does not answer to the Host {host[:100]!r}: use one of its names "
                f"({', '.join(sorted(self.allowed_hosts))}) or add this one to ADQN_ALLOWED_HOSTS",
                headers={"Connection": "close"},
            )
            await refusal(scope, receive, send)
            return
        if scope["path"] in DOCS_PATHS:
            problem = key_problem(self.api_key, headers.get(API_KEY_HEADER))
            if problem is not None:
                await error_response(401, f"the API docs need the key off loopback: {problem}")(
                    scope, receive, send
                )
                return
        await self.app(scope, receive, send)


def host_name(host: str) -> str:
    """The name in a Host header, lower case, without its port (``[::1]:8000`` -> ``::1``)."""
    host = host.strip().lower()
    if host.startswith("["):
        return host[1 : host.find("]")] if "]" in host else host
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host
