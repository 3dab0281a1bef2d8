"""Dependencies of the routes, as ``Annotated`` aliases so tests can swap them with dependency_overrides."""

from __future__ import annotations

import hmac
from dataclasses import dataclass
from typing import Annotated

import anyio
from fastapi import Depends, HTTPException, Request, Security
from fastapi.security import APIKeyHeader

from adqn.inference.model_card import ModelCard
from adqn.inference.predictor import Predictor
from hardware.transforms import Matrix4
from server.metrics import ServerMetrics
from server.settings import ServerSettings

API_KEY_HEADER = "X-API-Key"


@dataclass
class ServingState:
    """What the lifespan loads once and every request shares.

    Attributes:
        predictor: the one ONNX predictor; safe to call from several threads at once.
        card: its model card.
        T_flange_cam: the hand-eye calibration, or None when the server has none.
        limiter: bounds the inference threads (``settings.workers``).
    """

    predictor: Predictor
    card: ModelCard
    T_flange_cam: Matrix4 | None
    limiter: anyio.CapacityLimiter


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
    """The shared predictor."""
    return serving.predictor


SettingsDep = Annotated[ServerSettings, Depends(get_settings)]
MetricsDep = Annotated[ServerMetrics, Depends(get_metrics)]
ServingDep = Annotated[ServingState, Depends(get_serving)]
PredictorDep = Annotated[Predictor, Depends(get_predictor)]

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


ApiKeyDep = Depends(require_api_key)
