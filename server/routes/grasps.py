"""POST /v1/grasps and /v1/grasps/visualize: RGB-D views in, ranked shift/grasp actions out."""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import partial
from typing import Annotated, Any

import anyio
from fastapi import APIRouter, Depends, File, Form, UploadFile
from fastapi.responses import Response
from pydantic import Json

from adqn.actions import Action, Primitive
from adqn.inference.predictor import Prediction, Predictor
from hardware.transforms import Matrix4
from server.admission import ApiKeyDep
from server.decode import InputError, UploadedPart, build_frames
from server.deps import HandEyeDep, InferenceLimiterDep, MetricsDep, PredictorDep, SettingsDep
from server.schemas import (
    ActionOut,
    ErrorResponse,
    GraspRequestMeta,
    GraspResponse,
    HeightmapSpecOut,
    ModelRef,
    PoseOut,
    TimingsOut,
)
from server.visualize import encode_png, render_prediction

ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    code: {"model": ErrorResponse, "description": text}
    for code, text in {
        400: "the multipart body could not be parsed",
        401: "missing or wrong X-API-Key (servers with an API key only)",
        413: "request larger than the server's limit",
        415: "not multipart/form-data, or a part of an unsupported type",
        422: "the content is unusable; the message says what to fix",
        503: "too many requests in flight (see Retry-After), or the model is not loaded",
    }.items()
}

COLOR_DOC = "colour image per view, 8-bit RGB PNG or JPEG; repeat the field for several views"
DEPTH_DOC = (
    "depth per view aligned to its colour image: 16-bit PNG (times depth_scale) or .npy float32 metres; "
    "0 or NaN marks invalid pixels; repeat in the same order as color"
)
META_DOC = (
    "JSON: {intrinsics: {fx, fy, cx, cy, width, height}, depth_scale, T_base_cam | T_base_flange, "
    "top_k, primitives, min_score} for one view, or {views: [{intrinsics, depth_scale, T_base_cam | "
    "T_base_flange}, ...], top_k, ...} for several, in the order of the color/depth parts"
)

router = APIRouter(prefix="/v1/grasps", tags=["grasps"], dependencies=[ApiKeyDep])

ColorParts = Annotated[list[UploadFile], File(description=COLOR_DOC)]
DepthParts = Annotated[list[UploadFile], File(description=DEPTH_DOC)]
MetaPart = Annotated[Json[GraspRequestMeta], Form(description=META_DOC)]


@dataclass(frozen=True)
class GraspInference:
    """What answering a grasp request takes, gathered from the app's dependencies.

    Attributes:
        predictor: the served predictor (:data:`server.deps.PredictorDep`).
        T_flange_cam: the hand-eye calibration for views that give only the flange pose, or None.
        limiter: the worker threads every CPU-bound step runs on (:func:`server.admission.inference_limiter`).
        max_top_k: the most actions one answer may hold.
    """

    predictor: Predictor
    T_flange_cam: Matrix4 | None
    limiter: anyio.CapacityLimiter
    max_top_k: int

    async def predict(
        self, meta: GraspRequestMeta, colors: list[UploadFile], depths: list[UploadFile]
    ) -> Prediction:
        """Decode the request's views and rank actions on them, on the worker threads.

        Raises:
            InputError: if ``meta.top_k`` is over the server's limit or a part cannot be decoded.
        """
        if meta.top_k > self.max_top_k:
            raise InputError(
                f"top_k is {meta.top_k} but this server returns at most {self.max_top_k} actions"
            )
        color_parts = [await _read(f"color {i}", part) for i, part in enumerate(colors)]
        depth_parts = [await _read(f"depth {i}", part) for i, part in enumerate(depths)]
        job = partial(self._decode_and_predict, meta, color_parts, depth_parts)
        # Decoding and inference are CPU-bound: run them on the bounded worker threads, not the event loop.
        return await anyio.to_thread.run_sync(job, limiter=self.limiter)

    def _decode_and_predict(
        self, meta: GraspRequestMeta, colors: list[UploadedPart], depths: list[UploadedPart]
    ) -> Prediction:
        start = time.perf_counter()
        frames = build_frames(meta, colors, depths, T_flange_cam=self.T_flange_cam)
        decode_s = time.perf_counter() - start
        prediction = self.predictor.predict(
            frames, top_k=meta.top_k, primitives=tuple(meta.primitives), min_score=meta.min_score
        )
        prediction.timings["decode"] = decode_s
        return prediction


def get_grasp_inference(
    predictor: PredictorDep, hand_eye: HandEyeDep, limiter: InferenceLimiterDep, settings: SettingsDep
) -> GraspInference:
    """The request's :class:`GraspInference`, from the predictor, calibration, limiter and settings."""
    return GraspInference(
        predictor=predictor, T_flange_cam=hand_eye, limiter=limiter, max_top_k=settings.max_top_k
    )


GraspInferenceDep = Annotated[GraspInference, Depends(get_grasp_inference)]


@router.post("", response_model=GraspResponse, responses=ERROR_RESPONSES, summary="Rank grasps and shifts")
async def post_grasps(
    inference: GraspInferenceDep, metrics: MetricsDep, color: ColorParts, depth: DepthParts, meta: MetaPart
) -> GraspResponse:
    """Ranked shift and grasp actions with TCP poses in the base frame for one scene."""
    start = time.perf_counter()
    prediction = await inference.predict(meta, color, depth)
    metrics.observe_stages(prediction.timings)
    card = inference.predictor.card
    spec = card.heightmap_spec
    timings = dict(prediction.timings, total=time.perf_counter() - start)
    return GraspResponse(
        model=ModelRef(id=card.model_id, sha256=card.onnx_sha256),
        timings=TimingsOut.model_validate(timings),
        actions=[
            _action_out(rank, action, table_height=spec.table_height)
            for rank, action in enumerate(prediction.actions)
        ],
        heightmap_spec=HeightmapSpecOut(**spec.model_dump(), rows=spec.height, cols=spec.width),
    )


@router.post(
    "/visualize",
    response_class=Response,
    responses={**ERROR_RESPONSES, 200: {"content": {"image/png": {}}, "description": "the picture"}},
    summary="Draw the heightmap, Q maps and top actions",
)
async def post_visualize(
    inference: GraspInferenceDep, metrics: MetricsDep, color: ColorParts, depth: DepthParts, meta: MetaPart
) -> Response:
    """A PNG of the colour and depth heightmaps with the best Q map of each primitive and the top actions."""
    prediction = await inference.predict(meta, color, depth)
    metrics.observe_stages(prediction.timings)
    png = await anyio.to_thread.run_sync(
        lambda: encode_png(render_prediction(prediction)), limiter=inference.limiter
    )
    return Response(content=png, media_type="image/png")


async def _read(name: str, upload: UploadFile) -> UploadedPart:
    return UploadedPart(name=name, data=await upload.read(), content_type=upload.content_type)


def _action_out(rank: int, action: Action, *, table_height: float) -> ActionOut:
    is_grasp = action.primitive is Primitive.GRASP
    return ActionOut(
        rank=rank,
        primitive=action.primitive.value,
        score=float(action.score),
        pose=PoseOut(
            position=[float(v) for v in action.position], quat_xyzw=[float(v) for v in action.quat_xyzw]
        ),
        pixel=[int(action.row), int(action.col)],
        rotation=int(action.rotation),
        yaw=float(action.yaw),
        width=None if action.width is None else float(action.width),
        approach_height=float(action.position[2] - table_height) if is_grasp else None,
        push=None if action.push is None else [float(v) for v in action.push],
        end_position=[float(v) for v in action.end_position],
    )
