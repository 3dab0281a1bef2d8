"""POST /v1/grasps and /v1/grasps/visualize: RGB-D views in, ranked shift/grasp actions out."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Annotated, Any, Literal, TypeVar

import anyio
import numpy as np
from fastapi import APIRouter, Depends, File, Form, Query, Request, UploadFile
from fastapi.responses import Response
from numpy.typing import NDArray
from pydantic import Json

from adqn import __version__
from adqn.actions import Action, Primitive, trained_primitives
from adqn.inference.predictor import Prediction, Predictor
from adqn.perception.frame_check import CameraTable
from adqn.perception.heightmap import Heightmaps, make_heightmaps
from adqn.perception.leveling import LeveledFrames, level_frames
from hardware.transforms import Matrix4
from hardware.types import RGBDFrame
from server.admission import DEADLINE_KEY, ApiKeyDep
from server.cameras import CameraCalibrations
from server.decisions import DecisionsDep
from server.decode import InputError, UploadedPart, build_frames
from server.deps import (
    CamerasDep,
    InferenceLimiterDep,
    MetricsDep,
    PredictorDep,
    SettingsDep,
    WorkspaceDep,
)
from server.errors import shorten
from server.plausibility import (
    check_camera_sees_workspace,
    check_coverage,
    check_pixel_budget,
)
from server.roi import region_masks
from server.scheduling import run_in_turn
from server.schemas import (
    ActionOut,
    ErrorResponse,
    GraspRequestMeta,
    GraspResponse,
    HeightmapSpecOut,
    ImagePixelOut,
    ModelRef,
    PoseOut,
    TimingsOut,
    ViewOut,
)
from server.settings import ServerSettings
from server.trust import check_warnings, frame_problems, image_pixels, request_warnings, view_reports
from server.visualize import encode_png, render_on_camera, render_prediction
from server.workspace import ServedWorkspace

T = TypeVar("T")
Mask = NDArray[np.bool_]

ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    code: {"model": ErrorResponse, "description": text}
    for code, text in {
        400: "the multipart body could not be parsed, or (off loopback) the Host is not an allowed name",
        401: "missing or wrong X-API-Key (servers with an API key only), checked before the body is read",
        408: "the body did not arrive within the server's body or idle timeout",
        413: "request larger than the server's limit",
        415: "not multipart/form-data, or a part of an unsupported type",
        422: "the content is unusable (too many pixels, implausible intrinsics or pose, too little of the "
        "workspace covered...); the message says what to fix",
        503: "too many requests in flight, or one waited past its deadline (see Retry-After), or the model "
        "is not loaded",
    }.items()
}

COLOR_DOC = "colour image per view, 8-bit RGB(A) PNG or JPEG; repeat the field for several views"
DEPTH_DOC = (
    "depth per view aligned to its colour image: 16-bit PNG (times depth_scale) or .npy float32 metres; "
    "0 or NaN marks invalid pixels; repeat in the same order as color"
)
META_DOC = (
    "JSON: {intrinsics: {fx, fy, cx, cy, width, height}, depth_scale, T_base_cam | T_base_flange | camera, "
    "roi, top_k, primitives, min_score} for one view, or {views: [{intrinsics, depth_scale, T_base_cam | "
    "T_base_flange | camera, roi}, ...], top_k, ...} for several, in the order of the color/depth parts"
)
ON_DOC = (
    "heightmap: the heightmaps and Q maps (the grid's rows along base +y, columns along +x); camera: the "
    "colour image of the view given by `view`, as the camera saw it"
)
ROI_DOC = (
    "region-of-interest mask per view whose roi is 'mask': 8-bit grey PNG, non-zero keeps; in view order"
)

router = APIRouter(prefix="/v1/grasps", tags=["grasps"], dependencies=[ApiKeyDep])

ColorParts = Annotated[list[UploadFile], File(description=COLOR_DOC)]
DepthParts = Annotated[list[UploadFile], File(description=DEPTH_DOC)]
MetaPart = Annotated[Json[GraspRequestMeta], Form(description=META_DOC)]
RoiParts = Annotated[list[UploadFile] | None, File(description=ROI_DOC)]


@dataclass(frozen=True)
class Answer:
    """A ranked prediction with what the response says about how far to trust it.

    Attributes:
        prediction: the ranked actions, heightmaps and stage timings.
        frames: the decoded views, leveled if the server levels (actions' image pixels project with these).
        views: how each view was used.
        warnings: what may make the actions wrong, one line each.
        fitted: per view, its table plane as leveling fitted it (None where the server does not level),
            for a later frame check of the view to use.
    """

    prediction: Prediction
    frames: list[RGBDFrame]
    views: list[ViewOut]
    warnings: list[str]
    fitted: list[CameraTable | None]


@dataclass(frozen=True)
class GraspInference:
    """What answering a grasp request takes, gathered from the app's dependencies.

    Attributes:
        predictor: the served predictor (:data:`server.deps.PredictorDep`).
        cameras: the calibrated cameras, for views that name one or send only the flange pose.
        limiter: the worker threads every CPU-bound step runs on (:func:`server.admission.inference_limiter`).
        settings: the server's limits (top_k, pixel budget, coverage, deadline).
        deadline: when the request stops being worth starting (anyio's clock), or None.
        workspace: the grid served over; views are turned into its frame, actions back out of it.
    """

    predictor: Predictor
    cameras: CameraCalibrations
    limiter: anyio.CapacityLimiter
    settings: ServerSettings
    deadline: float | None
    workspace: ServedWorkspace

    async def in_turn(self, job: Callable[[], T]) -> T:
        """Run ``job`` on an inference thread when its turn in the queue comes, before the deadline."""
        return await run_in_turn(
            job, limiter=self.limiter, deadline=self.deadline, deadline_s=self.settings.request_deadline_s
        )

    async def predict(
        self,
        meta: GraspRequestMeta,
        colors: list[UploadFile],
        depths: list[UploadFile],
        rois: list[UploadFile] | None = None,
        *,
        checks: bool = True,
    ) -> Answer:
        """Decode the request's views and rank actions on them, on the worker threads (``checks``: with
        the frame checks behind the answer's warnings, where the settings allow them).

        The cheap checks (top_k, the pixel budget, each camera seeing the workspace) come first, on the
        event loop, so a request they refuse never waits for or takes an inference thread.

        Raises:
            InputError: if ``meta.top_k`` is over the server's limit, the request is over the pixel budget,
                a view's camera is unknown or does not see the workspace, a part cannot be decoded, or the
                views cover too little of the heightmap (with what ``adqn check-frame`` finds wrong).
            DeadlineExceededError: if no inference thread came free before the request's deadline.
        """
        limits = self.settings
        if meta.top_k > limits.max_top_k:
            raise InputError(
                shorten(f"top_k is {meta.top_k} but this server returns at most {limits.max_top_k} actions")
            )
        served_primitives(meta, self.predictor.card.method)
        views = meta.view_list()
        check_pixel_budget(views, budget=limits.max_request_pixels)
        # In the grid's frame from here on (the base frame itself unless the workspace is turned).
        poses = [
            self.workspace.to_grid(self.cameras.camera_pose(view, index=index))
            for index, view in enumerate(views)
        ]
        for index, (view, pose) in enumerate(zip(views, poses, strict=True)):
            check_camera_sees_workspace(index, view.intrinsics, pose, self.predictor.spec)
        color_parts = [await _read(f"color {i}", part) for i, part in enumerate(colors)]
        depth_parts = [await _read(f"depth {i}", part) for i, part in enumerate(depths)]
        roi_parts = [await _read(f"roi {i}", part) for i, part in enumerate(rois or [])]
        parts = _Parts(color_parts, depth_parts, roi_parts)
        # Decoding and inference are CPU-bound: run them on the bounded worker threads, not the event loop.
        job = partial(self._decode_and_predict, meta, poses, parts, checks=checks and limits.frame_checks)
        return await self.in_turn(job)

    def _decode_and_predict(
        self, meta: GraspRequestMeta, poses: list[Matrix4], parts: _Parts, *, checks: bool
    ) -> Answer:
        start = time.perf_counter()
        views = meta.view_list()
        keep = region_masks(views, parts.rois)
        frames = build_frames(meta, parts.colors, parts.depths, poses=poses, keep=keep)
        decoded = time.perf_counter()
        leveled = level_frames(frames, self.predictor.spec, on=self.settings.level_table)
        frames = leveled.frames
        heightmaps = make_heightmaps(frames, self.predictor.spec)
        self._check_coverage(heightmaps, leveled, keep, checks=checks)
        mapped = time.perf_counter()
        primitives = served_primitives(meta, self.predictor.card.method)
        prediction = self.predictor.predict_heightmaps(
            heightmaps, top_k=meta.top_k, primitives=primitives, min_score=meta.min_score
        )
        predicted = time.perf_counter()
        warnings = request_warnings(meta, parts.depths, self.cameras, leveled)
        warnings += check_warnings(leveled, self.predictor.spec, keep, heightmaps, checks=checks)
        prediction.timings.update(
            decode=decoded - start, heightmap=mapped - decoded, checks=time.perf_counter() - predicted
        )
        reports = view_reports(views, parts.depths, self.cameras, leveled)
        return Answer(
            prediction=prediction, frames=frames, views=reports, warnings=warnings, fitted=leveled.fitted()
        )

    def _check_coverage(
        self, heightmaps: Heightmaps, leveled: LeveledFrames, keep: list[Mask | None], *, checks: bool
    ) -> None:
        """Refuse too little coverage, saying what the frame checks find wrong with the views."""
        try:
            check_coverage(heightmaps, views=len(leveled.frames), minimum=self.settings.min_coverage)
        except InputError as error:
            problems = frame_problems(leveled, self.predictor.spec, keep) if checks else []
            if not problems:
                raise
            raise InputError(shorten(f"{error}. Found: {'; '.join(problems)}")) from error


@dataclass(frozen=True)
class _Parts:
    """A request's file parts, read."""

    colors: list[UploadedPart]
    depths: list[UploadedPart]
    rois: list[UploadedPart]


def served_primitives(meta: GraspRequestMeta, method: str) -> tuple[str, ...]:
    """The primitives to rank: the request's, or the model's own; one the model never trained is refused.

    A grasp-only model's shift head was never trained, so its scores mean nothing: asking for them is an
    error, and by default only grasps are ranked.

    Raises:
        InputError: if the request asks for a primitive the model was not trained for.
    """
    trained = trained_primitives(method)
    if meta.primitives is None:
        return trained
    untrained = [name for name in meta.primitives if name not in trained]
    if untrained:
        raise InputError(
            f"this model ({method}) was trained for {', '.join(trained)} only; it cannot rank "
            f"{', '.join(untrained)}: leave primitives out or ask for {list(trained)}"
        )
    return tuple(meta.primitives)


def get_grasp_inference(
    request: Request,
    predictor: PredictorDep,
    cameras: CamerasDep,
    limiter: InferenceLimiterDep,
    settings: SettingsDep,
    workspace: WorkspaceDep,
) -> GraspInference:
    """The request's :class:`GraspInference`, from the predictor, cameras, limiter and settings, with
    the deadline the admission middleware set."""
    deadline = request.scope.get("state", {}).get(DEADLINE_KEY)
    return GraspInference(
        predictor=predictor,
        cameras=cameras,
        limiter=limiter,
        settings=settings,
        deadline=deadline,
        workspace=workspace,
    )


GraspInferenceDep = Annotated[GraspInference, Depends(get_grasp_inference)]


@router.post("", response_model=GraspResponse, responses=ERROR_RESPONSES, summary="Rank grasps and shifts")
async def post_grasps(
    inference: GraspInferenceDep,
    metrics: MetricsDep,
    decisions: DecisionsDep,
    color: ColorParts,
    depth: DepthParts,
    meta: MetaPart,
    roi: RoiParts = None,
) -> GraspResponse:
    """Ranked shift and grasp actions with TCP poses in the base frame for one scene, with the coverage,
    how each view was used and warnings that say how far to trust them."""
    start = time.perf_counter()
    answer = await inference.predict(meta, color, depth, roi)
    prediction = answer.prediction
    metrics.observe_stages(prediction.timings)
    card = inference.predictor.card
    spec = inference.workspace.spec
    timings = dict(prediction.timings, total=time.perf_counter() - start)
    encoding = time.perf_counter()
    pixels = image_pixels(prediction.actions, answer.frames)
    response = GraspResponse(
        model=ModelRef(id=card.model_id, sha256=card.onnx_sha256, version=__version__),
        timings=TimingsOut.model_validate(timings),
        actions=[
            _action_out(
                rank, inference.workspace.to_base(action), table_height=spec.table_height, pixels=pixels[rank]
            )
            for rank, action in enumerate(prediction.actions)
        ],
        heightmap_spec=HeightmapSpecOut(**spec.model_dump(), rows=spec.height, cols=spec.width),
        coverage=prediction.heightmaps.coverage,
        views=answer.views,
        warnings=answer.warnings,
    )
    # The operator page's copy: references to this request's arrays, no drawing here (server.decisions).
    now = time.perf_counter()
    decisions.record(
        prediction,
        model_id=card.model_id,
        timings=dict(prediction.timings, encode=now - encoding, total=now - start),
    )
    return response


@router.post(
    "/visualize",
    response_class=Response,
    responses={**ERROR_RESPONSES, 200: {"content": {"image/png": {}}, "description": "the picture"}},
    summary="Draw the top actions on the heightmaps and Q maps, or on a view's camera image",
)
async def post_visualize(
    inference: GraspInferenceDep,
    metrics: MetricsDep,
    color: ColorParts,
    depth: DepthParts,
    meta: MetaPart,
    roi: RoiParts = None,
    on: Annotated[Literal["heightmap", "camera"], Query(description=ON_DOC)] = "heightmap",
    view: Annotated[int, Query(ge=0, description="with on=camera: the view whose image is drawn on")] = 0,
) -> Response:
    """A PNG of the colour and depth heightmaps with the best Q map of each primitive and the top actions
    (``on=heightmap``), or of one view's colour image with the workspace, the top actions where they lie
    in it and the frame check's verdict (``on=camera``, as ``adqn check-frame --overlay`` draws it)."""
    if on == "camera" and view >= len(meta.view_list()):
        raise InputError(f"view {view} was asked to be drawn on, but the request has {len(meta.view_list())}")
    answer = await inference.predict(meta, color, depth, roi, checks=False)
    prediction = answer.prediction
    metrics.observe_stages(prediction.timings)
    if on == "camera":
        frame, spec = answer.frames[view], inference.workspace.spec
        draw = partial(render_on_camera, frame, spec, prediction.actions, fitted=answer.fitted[view])
        png = await inference.in_turn(lambda: encode_png(draw()))
    else:
        png = await inference.in_turn(lambda: encode_png(render_prediction(prediction)))
    return Response(content=png, media_type="image/png")


async def _read(name: str, upload: UploadFile) -> UploadedPart:
    return UploadedPart(name=name, data=await upload.read(), content_type=upload.content_type)


def _action_out(rank: int, action: Action, *, table_height: float, pixels: list[ImagePixelOut]) -> ActionOut:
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
        image_pixels=pixels,
    )
