"""Who and what the server lets in: the API key, the content type and size of a grasp request, its load.

Admission is layered so that refusing is cheap, and all of it happens before the body is read or a slot is
taken: :class:`AdmissionMiddleware` answers 401 (no or wrong key in the ``X-API-Key`` header), 415, 413 or
503 from the headers alone. Admitted, a request holds one of ``max_in_flight`` slots while its body is
read under two clocks (408 when it is too slow, :mod:`server.body`) and while it waits for one of
``workers`` inference threads (:mod:`server.scheduling`); a request whose client has gone is dropped from
that wait, and one still waiting at its deadline gets 503.
"""

from __future__ import annotations

import hmac
from typing import Annotated

import anyio
from fastapi import Depends, HTTPException, Security
from fastapi.responses import JSONResponse
from fastapi.security import APIKeyHeader
from starlette.datastructures import Headers
from starlette.types import ASGIApp, Receive, Scope, Send

from server.body import (
    BodyTimeout,
    BodyTooLarge,
    ClientDisconnected,
    drain,
    read_body,
    replay_then_wait,
    watch_disconnect,
)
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
    problem = key_problem(settings.api_key_value, api_key)
    if problem is not None:
        raise HTTPException(401, problem)


def key_problem(expected: str | None, given: str | None) -> str | None:
    """What is wrong with the key a request sent (None: nothing, or the server has no key)."""
    if expected is None:
        return None
    if not given:
        return f"missing API key: send it in the {API_KEY_HEADER} header"
    # Constant-time comparison so response timing reveals nothing about the key.
    if not hmac.compare_digest(given.encode(), expected.encode()):
        return f"wrong API key in the {API_KEY_HEADER} header"
    return None


# For a router's or route's ``dependencies=[...]``: it guards without handing the route a value.
ApiKeyDep = Depends(require_api_key)


def inference_limiter(settings: ServerSettings) -> anyio.CapacityLimiter:
    """The limiter that lets ``settings.workers`` requests decode and infer at once; others queue on it."""
    return anyio.CapacityLimiter(settings.workers)


class AdmissionMiddleware:
    """Admits a grasp request only if its headers carry the key, it is multipart, small enough, and the
    server has room for it; then reads its body under the body clocks and serves it while its client stays.

    Beyond ``max_in_flight`` requests a client gets 503 with Retry-After instead of joining a growing
    queue. The request's deadline (``request_deadline_s`` from its headers) is left in
    ``scope["state"]`` under :data:`DEADLINE_KEY` for the queue.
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
        deadline = anyio.current_time() + self.settings.request_deadline_s
        refusal = self._refusal(Headers(scope=scope))
        if refusal is not None:
            await self._refuse(refusal, scope, receive, send)
            return
        self.in_flight += 1
        self.metrics.in_flight.inc()
        try:
            settings = self.settings
            try:
                body = await read_body(
                    receive,
                    limit=settings.max_request_bytes,
                    total_s=settings.body_timeout_s,
                    idle_s=settings.idle_timeout_s,
                )
            except BodyTooLarge:
                await self._refuse(self._too_large(), scope, receive, send)
                return
            except BodyTimeout as slow:
                timeout = error_response(
                    408, f"{slow}: send the whole request at once", headers={"Connection": "close"}
                )
                await timeout(scope, receive, send)
                return
            scope.setdefault("state", {})[DEADLINE_KEY] = deadline
            await _serve_while_connected(self.app, body, scope, receive, send)
        except ClientDisconnected:
            return
        finally:
            self.in_flight -= 1
            self.metrics.in_flight.dec()

    async def _refuse(self, refusal: JSONResponse, scope: Scope, receive: Receive, send: Send) -> None:
        if not await drain(receive, budget=self.settings.max_request_bytes):
            refusal.headers["Connection"] = "close"
        await refusal(scope, receive, send)

    def _refusal(self, headers: Headers) -> JSONResponse | None:
        problem = key_problem(self.settings.api_key_value, headers.get(API_KEY_HEADER))
        if problem is not None:
            return error_response(401, problem)
        content_type = headers.get("content-type", "")
        if not content_type.lower().startswith("multipart/form-data"):
            return error_response(
                415,
                f"content type {content_type[:80] or 'none'!r} is not accepted: send multipart/form-data "
                "with the parts color, depth and meta",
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


# Where the admission middleware leaves a request's deadline (anyio clock) in ``scope["state"]``.
DEADLINE_KEY = "adqn_deadline"


async def _serve_while_connected(
    app: ASGIApp, body: bytes, scope: Scope, receive: Receive, send: Send
) -> None:
    """Run the app on the read body; if the client disconnects first, cancel what is left of its work.

    A request waiting for an inference thread is dropped from the queue at once; one already running
    on a thread finishes that step (threads cannot be interrupted) and goes no further.
    """
    gone = anyio.Event()
    async with anyio.create_task_group() as tasks:
        tasks.start_soon(watch_disconnect(receive, gone, tasks.cancel_scope.cancel))
        await app(scope, replay_then_wait(body, gone), send)
        tasks.cancel_scope.cancel()
