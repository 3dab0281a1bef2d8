"""Exceptions to HTTP answers: the one place where a status code is chosen for an error.

The packages below (decoding, the predictor) raise typed exceptions that know nothing of HTTP; this module
maps each to a status and to the one error body every route and refusal shares,
``{"detail": "...", "errors": [...]}`` (:class:`server.schemas.ErrorResponse`).
"""

from __future__ import annotations

import logging
import re

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException

from adqn.inference.predictor import EmptyWorkspaceError
from server.decode import InputError, UnsupportedMediaTypeError
from server.deps import NotReadyError
from server.scheduling import DeadlineExceededError

logger = logging.getLogger(__name__)

# How long a client should wait before asking again while the model is loading.
NOT_READY_RETRY_AFTER_S = 1
# Digit runs longer than this are cut in error messages: a client's 4,000-digit number is not echoed back.
_LONG_DIGITS = re.compile(r"\d{13,}")
MAX_DETAIL_CHARS = 600


def shorten(text: str) -> str:
    """``text`` with long digit runs cut to their first six digits and a count, and at most
    :data:`MAX_DETAIL_CHARS` characters long."""
    text = _LONG_DIGITS.sub(lambda run: f"{run[0][:6]}...({len(run[0])} digits)", text)
    return text if len(text) <= MAX_DETAIL_CHARS else text[: MAX_DETAIL_CHARS - 3] + "..."


def error_response(
    status: int, detail: str, *, errors: list[str] | None = None, headers: dict[str, str] | None = None
) -> JSONResponse:
    """The error body every refusal of the server answers with.

    Args:
        status: the HTTP status code.
        detail: one sentence saying what is wrong and what to do.
        errors: one line per invalid field, for validation errors.
        headers: extra response headers (``Retry-After``, ``WWW-Authenticate``).

    Returns:
        The JSON response.
    """
    body = {"detail": shorten(detail), "errors": [shorten(line) for line in errors or []]}
    return JSONResponse(body, status_code=status, headers=headers)


def add_error_handlers(app: FastAPI) -> None:
    """Map every exception a route can raise to its status code and the shared error body.

    Bad content is 422 (415 for a part of an unsupported type), a model that is not loaded and a request
    still queued at its deadline are 503 with ``Retry-After``, HTTP exceptions keep their own status, and
    anything else is a logged 500 that leaks no internals. Every message goes through :func:`shorten`.
    """
    app.add_exception_handler(InputError, _input_error)
    app.add_exception_handler(EmptyWorkspaceError, _input_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(HTTPException, _http_error)
    app.add_exception_handler(NotReadyError, _not_ready)
    app.add_exception_handler(DeadlineExceededError, _deadline_exceeded)
    app.add_exception_handler(Exception, _internal_error)


async def _input_error(request: Request, exc: Exception) -> JSONResponse:
    status = 415 if isinstance(exc, UnsupportedMediaTypeError) else 422
    return error_response(status, str(exc))


async def _validation_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    lines = [describe_validation_error(error) for error in exc.errors()]
    return error_response(422, f"the request is invalid: {'; '.join(lines)}", errors=lines)


async def _http_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, HTTPException)
    return error_response(exc.status_code, str(exc.detail), headers=dict(exc.headers or {}))


async def _not_ready(request: Request, exc: Exception) -> JSONResponse:
    return error_response(503, str(exc), headers={"Retry-After": str(NOT_READY_RETRY_AFTER_S)})


async def _deadline_exceeded(request: Request, exc: Exception) -> JSONResponse:
    retry_after = request.app.state.settings.retry_after_s
    return error_response(503, str(exc), headers={"Retry-After": str(retry_after)})


async def _internal_error(request: Request, exc: Exception) -> JSONResponse:
    logger.exception("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    return error_response(500, "internal server error; the server log has the details")


def describe_validation_error(error: dict[str, object]) -> str:
    """One line for one of pydantic's validation errors: ``field.path: message``."""
    loc = error.get("loc", ())
    # Drop FastAPI's "body" prefix: the client knows these are body fields.
    parts = [str(p) for p in (loc if isinstance(loc, (list, tuple)) else ()) if p != "body"]
    return f"{'.'.join(parts) or 'request'}: {error.get('msg', 'invalid')}"
