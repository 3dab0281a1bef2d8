"""Operations endpoints: liveness, readiness and Prometheus metrics."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, Response
from prometheus_client import CONTENT_TYPE_LATEST

from server.admission import ApiKeyDep
from server.deps import MetricsDep
from server.schemas import ErrorResponse, StatusResponse

router = APIRouter(tags=["operations"])


@router.get("/healthz", response_model=StatusResponse, summary="Liveness")
async def healthz() -> StatusResponse:
    """200 while the process serves HTTP at all."""
    return StatusResponse(status="ok")


@router.get(
    "/readyz",
    response_model=StatusResponse,
    responses={503: {"model": StatusResponse, "description": "the model is not loaded and warmed up yet"}},
    summary="Readiness",
)
async def readyz(request: Request) -> Response:
    """200 once the model is loaded and warmed up, 503 before."""
    if getattr(request.app.state, "serving", None) is None:
        return JSONResponse(StatusResponse(status="loading").model_dump(), status_code=503)
    return JSONResponse(StatusResponse(status="ready").model_dump())


@router.get(
    "/metrics",
    response_class=Response,
    responses={
        200: {"content": {CONTENT_TYPE_LATEST.split(";")[0]: {}}, "description": "Prometheus text format"},
        401: {"model": ErrorResponse, "description": "missing or wrong X-API-Key"},
    },
    dependencies=[ApiKeyDep],
    summary="Prometheus metrics",
)
async def metrics(metrics: MetricsDep) -> Response:
    """Request counts and latency by route and status, stage timings and requests in flight."""
    return Response(content=metrics.render(), media_type=CONTENT_TYPE_LATEST)
