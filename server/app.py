"""The app factory, its lifespan (load and warm up the model), error mapping and the uvicorn runners.

HTTP status codes are chosen here, at the edge: the packages below raise typed exceptions.
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from functools import partial
from types import TracebackType

import anyio
import onnxruntime
import uvicorn
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.datastructures import Headers
from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from adqn import __version__
from adqn.inference.predictor import EmptyWorkspaceError, Predictor
from server.decode import InputError, UnsupportedMediaTypeError
from server.deps import NotReadyError, ServingState
from server.docs import add_offline_docs
from server.metrics import MetricsMiddleware, ServerMetrics
from server.preflight import bind_listening_socket
from server.routes import grasps, health, model
from server.settings import ServerSettings, load_hand_eye

logger = logging.getLogger(__name__)

# The inference routes: admission control (content type, size, requests in flight) guards these.
ADMITTED_PATHS = frozenset({"/v1/grasps", "/v1/grasps/visualize"})

DESCRIPTION = """Ranked shift and grasp actions, with TCP poses in the robot base frame, from RGB-D views.

POST a multipart/form-data body to /v1/grasps with one `color` part (PNG or JPEG), one `depth` part
(16-bit PNG with `depth_scale`, or .npy float32 metres) and one JSON `meta` part per request. For several
views, repeat `color` and `depth` in the same order as `meta.views`.
"""


def create_app(settings: ServerSettings) -> FastAPI:
    """The grasp server app; the model is loaded and warmed up in its lifespan, not here."""
    app = FastAPI(
        title="ADQN grasp server",
        version=__version__,
        description=DESCRIPTION,
        lifespan=_lifespan,
        # Served from this server by add_offline_docs: FastAPI's own pages load their assets from a CDN.
        docs_url=None,
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.base_url = None  # set by whoever binds the socket; the log names the real address
    app.state.metrics = metrics = ServerMetrics()
    app.state.serving = None
    for router in (grasps.router, model.router, health.router):
        app.include_router(router)
    add_offline_docs(app)
    _add_error_handlers(app)
    app.add_middleware(AdmissionMiddleware, paths=ADMITTED_PATHS, settings=settings, metrics=metrics)
    # Added last, so it is outermost and also counts the 413/415/503 answers of the admission check.
    app.add_middleware(MetricsMiddleware, metrics=metrics, known_paths=ADMITTED_PATHS)
    return app


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    settings: ServerSettings = app.state.settings
    started = time.perf_counter()
    logger.info("model: %s", settings.model)
    predictor = await anyio.to_thread.run_sync(partial(Predictor, settings.model, threads=settings.threads))
    _log_model(predictor, settings)
    T_flange_cam = None if settings.calibration is None else load_hand_eye(settings.calibration)
    if settings.calibration is not None:
        logger.info("hand-eye calibration: %s", settings.calibration)
    logger.info("address: %s", app.state.base_url or f"http://{_url_host(settings.host)}:{settings.port}")
    await anyio.to_thread.run_sync(predictor.warm_up, settings.warmup_runs)
    app.state.serving = ServingState(
        predictor=predictor,
        card=predictor.card,
        T_flange_cam=T_flange_cam,
        limiter=anyio.CapacityLimiter(settings.workers),
    )
    logger.info(
        "ready in %.1f s (model loaded, %d warm-up inference%s)",
        time.perf_counter() - started,
        settings.warmup_runs,
        "" if settings.warmup_runs == 1 else "s",
    )
    try:
        yield
    finally:
        app.state.serving = None


def _log_model(predictor: Predictor, settings: ServerSettings) -> None:
    """What an operator checks first when answers look wrong: which model, on what, over which grid."""
    card = predictor.card
    trained = "not recorded" if card.actions is None else f"{card.actions} actions"
    logger.info(
        "model card: %s, preset %s, method %s, sha256 %s, trained %s",
        card.name,
        card.preset,
        card.method,
        card.onnx_sha256[:12],
        trained,
    )
    threads = "onnxruntime's default" if settings.threads is None else str(settings.threads)
    logger.info(
        "backend: onnxruntime %s, providers %s, intra-op threads %s",
        onnxruntime.__version__,
        ", ".join(predictor.providers),
        threads,
    )
    spec = predictor.spec
    rows, cols = spec.shape
    logger.info(
        "workspace: x %.3f..%.3f m, y %.3f..%.3f m, table at z %.3f m; heightmap %d x %d at %.1f mm, "
        "%d rotations",
        spec.x_min,
        spec.x_max,
        spec.y_min,
        spec.y_max,
        spec.table_height,
        rows,
        cols,
        spec.resolution * 1000,
        predictor.num_rotations,
    )


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def _error(
    status: int, detail: str, *, errors: list[str] | None = None, headers: dict[str, str] | None = None
):
    return JSONResponse({"detail": detail, "errors": errors or []}, status_code=status, headers=headers)


def _add_error_handlers(app: FastAPI) -> None:
    async def input_error(request: Request, exc: Exception) -> JSONResponse:
        status = 415 if isinstance(exc, UnsupportedMediaTypeError) else 422
        return _error(status, str(exc))

    async def validation_error(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, RequestValidationError)
        lines = [_describe(error) for error in exc.errors()]
        return _error(422, f"the request is invalid: {'; '.join(lines)}", errors=lines)

    async def http_error(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, HTTPException)
        return _error(exc.status_code, str(exc.detail), headers=dict(exc.headers or {}))

    async def not_ready(request: Request, exc: Exception) -> JSONResponse:
        return _error(503, str(exc), headers={"Retry-After": "1"})

    async def internal_error(request: Request, exc: Exception) -> JSONResponse:
        logger.exception("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
        return _error(500, "internal server error; the server log has the details")

    app.add_exception_handler(InputError, input_error)
    app.add_exception_handler(EmptyWorkspaceError, input_error)
    app.add_exception_handler(RequestValidationError, validation_error)
    app.add_exception_handler(HTTPException, http_error)
    app.add_exception_handler(NotReadyError, not_ready)
    app.add_exception_handler(Exception, internal_error)


def _describe(error: dict[str, object]) -> str:
    loc = error.get("loc", ())
    # Drop FastAPI's "body" prefix: the client knows these are body fields.
    parts = [str(p) for p in (loc if isinstance(loc, (list, tuple)) else ()) if p != "body"]
    return f"{'.'.join(parts) or 'request'}: {error.get('msg', 'invalid')}"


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
            return _error(
                415,
                f"content type {content_type or 'none'!r} is not accepted: send multipart/form-data with the "
                "parts color, depth and meta",
            )
        length = headers.get("content-length")
        if length is not None and (not length.isdigit() or int(length) > self.settings.max_request_bytes):
            return self._too_large()
        if self.in_flight >= self.settings.max_in_flight:
            self.metrics.rejected.inc()
            return _error(
                503,
                f"the server is busy ({self.in_flight} requests in flight): retry after Retry-After seconds",
                headers={"Retry-After": str(self.settings.retry_after_s)},
            )
        return None

    def _too_large(self) -> JSONResponse:
        limit = self.settings.max_request_bytes
        return _error(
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
    sent = False

    async def replay() -> Message:
        nonlocal sent
        if sent:
            return await receive()
        sent = True
        return {"type": "http.request", "body": body, "more_body": False}

    return replay


def run_server(settings: ServerSettings, *, sock: socket.socket | None = None) -> bool:
    """Serve until interrupted (``adqn serve``), logging through the caller's logging configuration.

    Args:
        settings: the server's settings.
        sock: a socket already bound to ``settings.host:settings.port`` (see
            :func:`server.preflight.bind_listening_socket`); bound here when None.

    Returns:
        False if the server did not start (its log says why), True after a clean shutdown.

    Raises:
        PortUnavailableError: if ``sock`` is None and the address cannot be bound.
    """
    sock = sock or bind_listening_socket(settings.host, settings.port)
    app = create_app(settings)
    host, port = sock.getsockname()[:2]
    app.state.base_url = f"http://{_url_host(host)}:{port}"
    # log_config=None: uvicorn's records go to the handlers the CLI configured, in the same format.
    config = uvicorn.Config(app, log_config=None, log_level=logging.getLogger().getEffectiveLevel())
    server = uvicorn.Server(config)
    try:
        server.run(sockets=[sock])
    except SystemExit:
        # uvicorn exits when the lifespan fails (the model did not load); its log has said why.
        return False
    finally:
        sock.close()
    return True


class BackgroundServer:
    """An app served by uvicorn on a loopback socket in a daemon thread (tests, benchmarks, embedding).

    The socket is bound before the thread starts, so the port is known and free of races.
    """

    def __init__(
        self, app: ASGIApp, *, host: str = "127.0.0.1", port: int = 0, startup_timeout: float = 60.0
    ) -> None:
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._socket.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._socket.bind((host, port))
        self.host, self.port = self._socket.getsockname()[:2]
        self._server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="on"))
        if isinstance(app, FastAPI):
            app.state.base_url = self.base_url
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._exit_code: int | str | None = None
        self._startup_timeout = startup_timeout

    def _run(self) -> None:
        try:
            self._server.run(sockets=[self._socket])
        except SystemExit as exit_:
            # uvicorn exits when startup fails; in a thread that only ends the thread, so remember why.
            self._exit_code = exit_.code

    @property
    def base_url(self) -> str:
        """http://host:port of the running server."""
        return f"http://{self.host}:{self.port}"

    def start(self) -> BackgroundServer:
        """Start serving and wait until the lifespan has finished (the model is loaded).

        Raises:
            RuntimeError: if the server does not come up (its log says why).
        """
        self._thread.start()
        deadline = time.monotonic() + self._startup_timeout
        while not self._server.started and self._thread.is_alive() and time.monotonic() < deadline:
            time.sleep(0.02)
        if not self._server.started:
            self.stop()
            raise RuntimeError(
                f"the server on {self.base_url} did not start (exit code {self._exit_code}); see its log"
            )
        return self

    def stop(self) -> None:
        """Ask uvicorn to shut down and wait for the thread."""
        self._server.should_exit = True
        if self._thread.is_alive():
            self._thread.join(timeout=10.0)
        self._socket.close()

    def __enter__(self) -> BackgroundServer:
        return self.start()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()
