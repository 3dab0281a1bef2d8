"""Every answer names the model that gave it, so a client notices when the model changes under it.

Once the model is loaded, each response carries ``X-Model-Sha256`` (the served ONNX file's sha256),
``X-Model-Id`` (the card's name and short sha) and ``X-ADQN-Version``; grasp answers repeat them in the
body's ``model``. :class:`adqn.client.GraspClient` checks them on every answer.
"""

from __future__ import annotations

import logging

from starlette.datastructures import MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from adqn import __version__

SHA256_HEADER = "X-Model-Sha256"
ID_HEADER = "X-Model-Id"
VERSION_HEADER = "X-ADQN-Version"
REDACTED = "<redacted>"


class IdentityMiddleware:
    """Adds the served model's identity headers to every response (none before the model is loaded)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_identity(message: Message) -> None:
            serving = getattr(scope["app"].state, "serving", None) if "app" in scope else None
            if message["type"] == "http.response.start" and serving is not None:
                headers = MutableHeaders(scope=message)
                card = serving.predictor.card
                headers[SHA256_HEADER] = card.onnx_sha256
                headers[ID_HEADER] = card.model_id
                headers[VERSION_HEADER] = __version__
            await send(message)

        await self.app(scope, receive, send_with_identity)


class RedactQueryStrings(logging.Filter):
    """Cuts the query string out of uvicorn's access log lines: a client may put a secret there."""

    def filter(self, record: logging.LogRecord) -> bool:
        # uvicorn logs (client, method, path with query string, HTTP version, status).
        args = record.args
        if isinstance(args, tuple) and len(args) == 5 and isinstance(args[2], str) and "?" in args[2]:
            path = args[2].split("?", 1)[0]
            record.args = (args[0], args[1], f"{path}?{REDACTED}", args[3], args[4])
        return True


def redact_access_log() -> None:
    """Install :class:`RedactQueryStrings` on uvicorn's access logger (once per process)."""
    access = logging.getLogger("uvicorn.access")
    if not any(isinstance(existing, RedactQueryStrings) for existing in access.filters):
        access.addFilter(RedactQueryStrings())
