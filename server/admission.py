"""Who and what the server lets in: the API key, the content type and size of a grasp request, its load.

Admission is layered so that refusing is cheap: :class:`AdmissionMiddleware` answers 415, 413 or 503 from
the headers (and at most ``max_request_bytes`` of body) before anything is parsed; a route's
:data:`ApiKeyDep` answers 401; past those, at most ``max_in_flight`` requests are held, of which
``workers`` decode and infer at once (:func:`inference_limiter`) while the rest wait their turn.
"""

from __future__ import annotations

import hmac
from typing import Annotated

import anyio
from fastapi import Depends, HTTPException, Security
from fastapi.responses import JSONResponse
from fastapi.security import APIKeyHeader
from starlette.datastructures import Headers
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from server.deps import SettingsDep
from server.errors import error_response
from server.metrics import ServerMetrics
from server.settings import ServerSettings

API_KEY_HEADER = "X-API-Key"
# The inference routes: admission control (content type, size, requests in flight) guards these.
ADMITTED_PATHS = frozenset({"/v1/grasps", "/v1/grasps/visualize"})

_api_key_scheme = APIKeyHeader(
    name=API_KEY_HEADER, auto_error=False, description="required when the server has an API key configured"
)


def require_api_key(
    settings: SettingsDep, api_key: Annotated[str | None, Security(_api_key_scheme)] = None
) -> None:
    """Refuse the request unless it carries the configured API key (no key configured: allow all).

    Raises:
        HTTPException: 401 when the key is missing or wrong.
    """
    expected = settings.api_key_value
    if expected is None:
        return
    if api_key is None:
        raise HTTPException(401, f"missing API key: send it in the {API_KEY_HEADER} header")
    # Constant-time comparison so response timing reveals nothing about the key.
    if not hmac.compare_digest(api_key.encode(), expected.encode()):
        raise HTTPException(401, f"wrong API key in the {API_KEY_HEADER} header")


# For a router's or route's ``dependencies=[...]``: it guards without handing the route a value.
ApiKeyDep = Depends(require_api_key)


def inference_limiter(settings: ServerSettings) -> anyio.CapacityLimiter:
    """The limiter that lets ``settings.workers`` requests decode and infer at once; others queue on it."""
    return anyio.CapacityLimiter(settings.workers)


class AdmissionMiddleware:
    """Admits a grasp request only if it is multipart, small enough and the server has room for it.

    Checks run before the body is parsed, so a flood of oversized or excess requests costs little: beyond
    ``max_in_flight`` requests a client gets 503 with Retry-After instead of joining a growing queue.
    """

    def __init__(
        self, app: ASGIApp, *, paths: frozenset[str], settings: ServerSettings, metrics: ServerMetrics
    ) -> None:
        self.app = app
        self.paths = paths
        self.settings = settings
        self.metrics = metrics
        # Only the event loop thread touches this counter, so it needs no lock.
        self.in_flight = 0

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] != "POST" or scope["path"] not in self.paths:
            await self.app(scope, receive, send)
            return
        limit = self.settings.max_request_bytes
        refusal = self._refusal(Headers(scope=scope))
        if refusal is not None:
            await _drain(receive, budget=limit)
            await refusal(scope, receive, send)
            return
        self.in_flight += 1
        self.metrics.in_flight.inc()
        try:
            body = await _read_body(receive, limit=limit)
            if body is None:
                await _drain(receive, budget=limit)
                await self._too_large()(scope, receive, send)
            else:
                await self.app(scope, _replay(body, receive), send)
        except _ClientDisconnected:
            return
        finally:
            self.in_flight -= 1
            self.metrics.in_flight.dec()

    def _refusal(self, headers: Headers) -> JSONResponse | None:
        content_type = headers.get("content-type", "")
        if not content_type.lower().startswith("multipart/form-data"):
            return error_response(
                415,
                f"content type {content_type or 'none'!r} is not accepted: send multipart/form-data with the "
                "parts color, depth and meta",
            )
        length = headers.get("content-length")
        if length is not None and (not length.isdigit() or int(length) > self.settings.max_request_bytes):
            return self._too_large()
        if self.in_flight >= self.settings.max_in_flight:
            self.metrics.rejected.inc()
            return error_response(
                503,
                f"the server is busy ({self.in_flight} requests in flight): retry after Retry-After seconds",
                headers={"Retry-After": str(self.settings.retry_after_s)},
            )
        return None

    def _too_large(self) -> JSONResponse:
        limit = self.settings.max_request_bytes
        return error_response(
            413, f"the request is larger than {limit} bytes: send smaller images (PNG/JPEG compress well)"
        )


class _ClientDisconnected(Exception):
    """The client went away before its request body arrived."""


async def _read_body(receive: Receive, *, limit: int) -> bytes | None:
    """The whole body, or None once it exceeds ``limit`` bytes."""
    chunks: list[bytes] = []
    size = 0
    while True:
        message = await receive()
        if message["type"] != "http.request":
            raise _ClientDisconnected
        chunk = message.get("body", b"")
        size += len(chunk)
        if size > limit:
            return None
        chunks.append(chunk)
        if not message.get("more_body", False):
            return b"".join(chunks)


async def _drain(receive: Receive, *, budget: int) -> None:
    # Read (and drop) what the client is still sending before answering: closing a connection with
    # unread data makes the kernel reset it, and the client would see a reset instead of the answer.
    size = 0
    while size <= budget:
        message = await receive()
        if message["type"] != "http.request" or not message.get("more_body", False):
            return
        size += len(message.get("body", b""))


def _replay(body: bytes, receive: Receive) -> Receive:
    """A ``receive`` that hands the app the already-read body, then defers to the real one."""
    sent = False

    async def replay() -> Message:
        nonlocal sent
        if sent:
            return await receive()
        sent = True
        return {"type": "http.request", "body": body, "more_body": False}

    return replay
