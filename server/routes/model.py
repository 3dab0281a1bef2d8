"""GET /v1/model: the model card of the model being served."""

from __future__ import annotations

from fastapi import APIRouter

from adqn.inference.model_card import ModelCard
from server.admission import ApiKeyDep
from server.deps import PredictorDep
from server.schemas import ErrorResponse

router = APIRouter(prefix="/v1/model", tags=["model"], dependencies=[ApiKeyDep])


@router.get(
    "",
    response_model=ModelCard,
    responses={
        401: {"model": ErrorResponse, "description": "missing or wrong X-API-Key"},
        503: {"model": ErrorResponse, "description": "the model is not loaded yet"},
    },
    summary="Model card",
)
async def get_model(predictor: PredictorDep) -> ModelCard:
    """The card of the served model: architecture, heightmap spec, tensors, sha256, training run."""
    return predictor.card
