"""The app factory and its lifespan, which loads and warms up the model and logs what is being served.

What the app is made of lives beside it: admission (who and what gets in), errors (exception to HTTP
status), deps (what routes are handed), routes (one router per resource); serving it is server.runner.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from functools import partial

import anyio
from fastapi import FastAPI

from adqn import __version__
from adqn.inference.predictor import Predictor
from adqn.inference.selection import Selection, select_predictor
from server.admission import ADMITTED_PATHS, AdmissionMiddleware, inference_limiter
from server.cameras import load_calibrations
from server.decisions import DecisionRing
from server.deps import ServingState
from server.docs import add_offline_docs
from server.errors import add_error_handlers
from server.guards import PublicBindGuard
from server.identity import IdentityMiddleware, redact_access_log
from server.metrics import MetricsMiddleware, ServerMetrics
from server.routes import grasps, health, model, ui
from server.settings import ServerSettings
from server.workspace import ServedWorkspace, workspace_of

logger = logging.getLogger(__name__)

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
    app.state.serving = None  # the lifespan's ServingState once the model is loaded
    app.state.decisions = DecisionRing(settings.ui_decisions)  # what the operator page (/ui) shows
    for router in (grasps.router, model.router, health.router, ui.router):
        app.include_router(router)
    add_offline_docs(app)
    add_error_handlers(app)
    # Each add_middleware wraps the ones before: a request meets them from the last added to the first.
    app.add_middleware(AdmissionMiddleware, paths=ADMITTED_PATHS, settings=settings, metrics=metrics)
    app.add_middleware(
        PublicBindGuard, allowed_hosts=settings.host_allow_list(), api_key=settings.api_key_value
    )
    app.add_middleware(IdentityMiddleware)
    # Added last, so it is outermost and also counts the 400/401/408/413/415/503 answers of the guards.
    app.add_middleware(MetricsMiddleware, metrics=metrics, known_paths=ADMITTED_PATHS)
    redact_access_log()
    return app


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    """Load the model (and the camera calibrations), warm it up, serve, then drop it on shutdown.

    An exception here (a model that does not load, a broken calibration file) stops uvicorn starting.
    """
    settings: ServerSettings = app.state.settings
    started = time.perf_counter()
    logger.info("model: %s", settings.model)
    selection = await anyio.to_thread.run_sync(
        partial(select_predictor, settings.model, settings.backend, threads=settings.threads)
    )
    predictor = selection.predictor
    workspace = workspace_of(settings.cell, predictor.card.heightmap_spec)
    predictor.place(workspace.spec)
    _log_model(selection, workspace)
    cameras = load_calibrations(settings.calibration, cell=settings.cell)
    if settings.calibration or cameras.nominal:
        nominal = ", ".join(sorted(cameras.nominal))
        logger.info(
            "cameras: %s (calibration files: %s%s)",
            cameras.names(),
            ", ".join(map(str, settings.calibration)) or "none",
            f"; at the cell file's nominal pose: {nominal}" if nominal else "",
        )
    logger.info("address: %s", app.state.base_url or f"http://{url_host(settings.host)}:{settings.port}")
    await anyio.to_thread.run_sync(predictor.warm_up, settings.warmup_runs)
    app.state.serving = ServingState(
        predictor=predictor,
        cameras=cameras,
        limiter=inference_limiter(settings),
        workspace=workspace,
    )
    allowed = settings.host_allow_list()
    if allowed is not None:
        logger.info(
            "off loopback: answering Host names %s only; /docs needs the key", ", ".join(sorted(allowed))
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


def _log_model(selection: Selection, workspace: ServedWorkspace) -> None:
    """What an operator checks first when answers look wrong: which model, on what, over which grid."""
    predictor: Predictor = selection.predictor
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
    logger.info(
        "backend: %s (%s, %s); %s",
        predictor.backend_name,
        card.precision,
        predictor.backend.describe(),
        selection.reason,
    )
    spec = predictor.spec
    rows, cols = spec.shape
    logger.info(
        "workspace: x %.3f..%.3f m, y %.3f..%.3f m, turned %.1f deg, table at z %.3f m; heightmap %d x %d "
        "at %.1f mm, %d rotations (from %s)",
        spec.x_min,
        spec.x_max,
        spec.y_min,
        spec.y_max,
        math.degrees(workspace.yaw),
        spec.table_height,
        rows,
        cols,
        spec.resolution * 1000,
        predictor.num_rotations,
        workspace.cell or "the model card",
    )


def url_host(host: str) -> str:
    """``host`` as it goes in a URL (IPv6 addresses in brackets)."""
    return f"[{host}]" if ":" in host else host
