"""GET /v1/model: the model card of the model being served, with the workspace and cameras it serves."""

from __future__ import annotations

from fastapi import APIRouter

from server.admission import ApiKeyDep
from server.cameras import CameraCalibrations
from server.deps import CamerasDep, PredictorDep, WorkspaceDep
from server.schemas import CameraOut, ErrorResponse, PlacementOut, ServedModelOut, WorkspaceOut
from server.workspace import ServedWorkspace

router = APIRouter(prefix="/v1/model", tags=["model"], dependencies=[ApiKeyDep])


@router.get(
    "",
    response_model=ServedModelOut,
    responses={
        401: {"model": ErrorResponse, "description": "missing or wrong X-API-Key"},
        503: {"model": ErrorResponse, "description": "the model is not loaded yet"},
    },
    summary="Model card, workspace and cameras",
)
async def get_model(predictor: PredictorDep, workspace: WorkspaceDep, cameras: CamerasDep) -> ServedModelOut:
    """The card of the served model (architecture, the heightmap grid it was trained on, tensors, sha256,
    training run), the workspace it is served over (bounds, table height, resolution, placement) and the
    calibrated cameras requests may name."""
    return ServedModelOut(
        **predictor.card.model_dump(),
        workspace=workspace_out(workspace),
        cameras=cameras_out(cameras),
    )


def workspace_out(workspace: ServedWorkspace) -> WorkspaceOut:
    """The served workspace as the API shows it."""
    spec = workspace.spec
    return WorkspaceOut(
        **spec.model_dump(),
        rows=spec.height,
        cols=spec.width,
        placement=PlacementOut(
            x=(spec.x_min + spec.x_max) / 2, y=(spec.y_min + spec.y_max) / 2, yaw=workspace.yaw
        ),
        cell=None if workspace.cell is None else str(workspace.cell),
    )


def cameras_out(cameras: CameraCalibrations) -> list[CameraOut]:
    """The calibrated cameras, fixed ones first."""
    return [
        CameraOut(
            name=name,
            kind="eye-to-hand" if name in cameras.fixed else "eye-in-hand",
            file=str(cameras.files.get(name, "")),
        )
        for name in [*cameras.fixed, *cameras.flange]
    ]
