"""Dependencies of the routes, as ``Annotated`` aliases so tests can swap them with dependency_overrides.

Routes name what they need (``PredictorDep``, ``CamerasDep``, ``SettingsDep``...), never ``app.state``:
overriding :func:`get_predictor`, say, serves another predictor without touching a route.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import anyio
from fastapi import Depends, Request

from adqn.inference.predictor import Predictor
from server.cameras import CameraCalibrations
from server.metrics import ServerMetrics
from server.settings import ServerSettings
from server.workspace import ServedWorkspace


@dataclass
class ServingState:
    """What the lifespan loads once and every request shares.

    Attributes:
        predictor: the one ONNX predictor; safe to call from several threads at once.
        cameras: the calibrated cameras (none when the server was started without calibration files).
        limiter: bounds the inference threads (``settings.workers``).
        workspace: the grid served over (the cell's, or the model card's) and where it lies.
    """

    predictor: Predictor
    cameras: CameraCalibrations
    limiter: anyio.CapacityLimiter
    workspace: ServedWorkspace


class NotReadyError(RuntimeError):
    """A request needs the model before the lifespan has loaded it."""


def get_settings(request: Request) -> ServerSettings:
    """The app's settings."""
    settings: ServerSettings = request.app.state.settings
    return settings


def get_metrics(request: Request) -> ServerMetrics:
    """The app's metrics."""
    metrics: ServerMetrics = request.app.state.metrics
    return metrics


def get_serving(request: Request) -> ServingState:
    """The loaded model and its companions.

    Raises:
        NotReadyError: if the model is not loaded (yet, or any more).
    """
    serving: ServingState | None = getattr(request.app.state, "serving", None)
    if serving is None:
        raise NotReadyError("the model is not loaded yet; retry when /readyz answers 200")
    return serving


def get_predictor(serving: Annotated[ServingState, Depends(get_serving)]) -> Predictor:
    """The shared predictor (its ``card`` is the served model's card)."""
    return serving.predictor


def get_cameras(serving: Annotated[ServingState, Depends(get_serving)]) -> CameraCalibrations:
    """The server's calibrated cameras, fixed and flange-mounted, by name."""
    return serving.cameras


def get_workspace(serving: Annotated[ServingState, Depends(get_serving)]) -> ServedWorkspace:
    """The workspace the server serves over; the predictor's grid is its ``spec``."""
    return serving.workspace


def get_inference_limiter(serving: Annotated[ServingState, Depends(get_serving)]) -> anyio.CapacityLimiter:
    """The limiter every CPU-bound job of a request (decoding, inference, drawing) runs under."""
    return serving.limiter


SettingsDep = Annotated[ServerSettings, Depends(get_settings)]
MetricsDep = Annotated[ServerMetrics, Depends(get_metrics)]
PredictorDep = Annotated[Predictor, Depends(get_predictor)]
CamerasDep = Annotated[CameraCalibrations, Depends(get_cameras)]
WorkspaceDep = Annotated[ServedWorkspace, Depends(get_workspace)]
InferenceLimiterDep = Annotated[anyio.CapacityLimiter, Depends(get_inference_limiter)]
