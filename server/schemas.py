"""Request and response schemas of the HTTP API, kept apart from the internal types they carry."""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    SerializerFunctionWrapHandler,
    field_validator,
    model_serializer,
    model_validator,
)

from adqn.inference.model_card import ModelCard
from server.poses import check_pose

MAX_VIEWS = 8
MAX_IMAGE_SIDE = 4096
# The fields of view a real camera's intrinsics can give (a D435's colour camera: 69 x 42 deg).
MIN_FOV_DEG, MAX_FOV_DEG = 1.0, 170.0

Matrix4 = Annotated[
    list[list[float]],
    Field(description="4x4 row-major rigid transform (metres); the last row is [0, 0, 0, 1]"),
]
PrimitiveName = Literal["shift", "grasp"]
PoseSource = Literal["request", "calibration", "flange and calibration", "cell file", "flange and cell file"]
CameraName = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")]
ImagePoint = Annotated[list[float], Field(min_length=2, max_length=2)]
MAX_ROI_POINTS = 1000
RegionOfInterest = Annotated[
    list[ImagePoint] | Literal["mask"],
    Field(
        description="pixels to keep, all others are dropped before the heightmap is built: a polygon of "
        "(u, v) colour-image pixels, or 'mask' for an 8-bit grey PNG in the next `roi` part (non-zero: keep)"
    ),
]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class IntrinsicsIn(_Strict):
    """Pinhole intrinsics of the (undistorted) colour image; depth must be aligned to colour."""

    width: int = Field(gt=0, le=MAX_IMAGE_SIDE)
    height: int = Field(gt=0, le=MAX_IMAGE_SIDE)
    fx: float = Field(gt=0, allow_inf_nan=False)
    fy: float = Field(gt=0, allow_inf_nan=False)
    cx: float = Field(allow_inf_nan=False)
    cy: float = Field(allow_inf_nan=False)

    @model_validator(mode="after")
    def _principal_point_inside(self) -> IntrinsicsIn:
        if not (0.0 <= self.cx <= self.width and 0.0 <= self.cy <= self.height):
            raise ValueError(
                f"the principal point ({self.cx:.6g}, {self.cy:.6g}) lies outside the {self.width} x "
                f"{self.height} image: check that the intrinsics belong to this image size"
            )
        return self

    @model_validator(mode="after")
    def _plausible_focal_lengths(self) -> IntrinsicsIn:
        for name, focal, side, axis in (
            ("fx", self.fx, self.width, "horizontal"),
            ("fy", self.fy, self.height, "vertical"),
        ):
            fov = math.degrees(2.0 * math.atan(side / (2.0 * focal)))
            if not MIN_FOV_DEG <= fov <= MAX_FOV_DEG:
                raise ValueError(
                    f"{name} = {focal:.4g} px gives a {axis} field of view of {fov:.3g} deg over {side} px; "
                    f"a camera's lies within {MIN_FOV_DEG:g}-{MAX_FOV_DEG:g} deg: check the intrinsics "
                    "belong to this image (fx, fy in pixels)"
                )
        return self


class ViewIn(_Strict):
    """One camera view: its intrinsics, depth scale and camera pose (directly, via the flange, or by the
    name of a camera calibrated on the server), and optionally a region of interest."""

    intrinsics: IntrinsicsIn
    depth_scale: float = Field(
        0.001, gt=0, allow_inf_nan=False, description="metres per unit of a 16-bit depth PNG (.npy is metres)"
    )
    T_base_cam: Matrix4 | None = Field(None, description="camera optical frame in the robot base frame")
    T_base_flange: Matrix4 | None = Field(
        None, description="flange pose at capture time; the server applies its hand-eye calibration"
    )
    camera: CameraName | None = Field(
        None, description="a camera calibrated on the server (adqn serve --calibration NAME=FILE)"
    )
    roi: RegionOfInterest | None = None
    _pose_warnings: list[str] = PrivateAttr(default_factory=list)

    @field_validator("T_base_cam", "T_base_flange")
    @classmethod
    def _rigid(cls, value: list[list[float]] | None) -> list[list[float]] | None:
        return _check_rigid(value)

    @field_validator("roi")
    @classmethod
    def _polygon(cls, value: list[list[float]] | str | None) -> list[list[float]] | str | None:
        return _check_roi(value)

    @model_validator(mode="after")
    def _one_pose(self) -> ViewIn:
        _check_one_pose(self.T_base_cam, self.T_base_flange, self.camera)
        self.T_base_cam, self.T_base_flange = _repair(self, self._pose_warnings)
        return self

    def pose_warnings(self) -> list[str]:
        """What was done to make this view's pose rigid (re-orthonormalised rotations)."""
        return list(self._pose_warnings)


class GraspRequestMeta(_Strict):
    """The JSON ``meta`` part of a grasp request.

    One view: put ``intrinsics``, ``depth_scale`` and the pose at the top level. Several views: list them
    under ``views``, in the order of the repeated ``color`` and ``depth`` parts.
    """

    views: list[ViewIn] | None = Field(None, min_length=1, max_length=MAX_VIEWS)
    intrinsics: IntrinsicsIn | None = None
    depth_scale: float = Field(0.001, gt=0, allow_inf_nan=False)
    T_base_cam: Matrix4 | None = None
    T_base_flange: Matrix4 | None = None
    camera: CameraName | None = None
    roi: RegionOfInterest | None = None
    top_k: int = Field(10, ge=1, description="number of ranked actions to return")
    primitives: list[PrimitiveName] | None = Field(
        None,
        min_length=1,
        description="primitives to rank; default: those the model was trained for (grasp-only: grasp)",
    )
    min_score: float | None = Field(None, allow_inf_nan=False, description="drop actions scoring below this")
    _pose_warnings: list[str] = PrivateAttr(default_factory=list)

    @field_validator("T_base_cam", "T_base_flange")
    @classmethod
    def _rigid(cls, value: list[list[float]] | None) -> list[list[float]] | None:
        return _check_rigid(value)

    @field_validator("roi")
    @classmethod
    def _polygon(cls, value: list[list[float]] | str | None) -> list[list[float]] | str | None:
        return _check_roi(value)

    @model_validator(mode="after")
    def _views_or_single(self) -> GraspRequestMeta:
        fields = (self.intrinsics, self.T_base_cam, self.T_base_flange, self.camera, self.roi)
        single = any(value is not None for value in fields)
        if self.views is not None and single:
            raise ValueError("give either 'views' or the single-view fields (intrinsics, pose), not both")
        if self.views is None:
            if self.intrinsics is None:
                raise ValueError("give 'intrinsics' and a pose for one view, or a 'views' list for several")
            _check_one_pose(self.T_base_cam, self.T_base_flange, self.camera)
            self.T_base_cam, self.T_base_flange = _repair(self, self._pose_warnings)
        return self

    def pose_warnings(self) -> list[str]:
        """What was done to make the views' poses rigid, one line per repaired pose."""
        if self.views is None:
            return list(self._pose_warnings)
        return [f"view {i}: {line}" for i, view in enumerate(self.views) for line in view.pose_warnings()]

    def view_list(self) -> list[ViewIn]:
        """The views, whether given as a list or as single-view fields."""
        if self.views is not None:
            return self.views
        assert self.intrinsics is not None  # guaranteed by the validator
        # Only the fields the request set, so the view knows whether depth_scale was given or defaulted.
        given = {name: getattr(self, name) for name in _VIEW_FIELDS & self.model_fields_set}
        return [ViewIn(intrinsics=self.intrinsics, **given)]


_VIEW_FIELDS = frozenset(ViewIn.model_fields) - {"intrinsics"}


def _check_rigid(value: list[list[float]] | None) -> list[list[float]] | None:
    # Refuses what cannot be repaired; the model validator swaps in the repaired matrix and says so.
    if value is not None:
        check_pose(value, name="pose")
    return value


def _repair(view: ViewIn | GraspRequestMeta, warnings: list[str]) -> tuple[Matrix4 | None, Matrix4 | None]:
    """The view's (T_base_cam, T_base_flange) with rounded rotations re-orthonormalised; ``warnings``
    gets a line per repaired pose."""
    repaired = []
    for name in ("T_base_cam", "T_base_flange"):
        value = getattr(view, name)
        checked = None if value is None else check_pose(value, name=name)
        if checked is not None and checked.warning is not None:
            warnings.append(checked.warning)
        repaired.append(None if checked is None else checked.matrix)
    return repaired[0], repaired[1]


def _check_one_pose(T_base_cam: object, T_base_flange: object, camera: str | None) -> None:
    if camera is not None and T_base_cam is not None:
        raise ValueError(
            f"camera {camera!r} takes its pose from the server's calibration: leave T_base_cam out, or "
            "leave camera out to send the pose"
        )
    if camera is None and (T_base_cam is None) == (T_base_flange is None):
        raise ValueError(
            "give exactly one of T_base_cam or T_base_flange for each view (or name a calibrated camera)"
        )


def _check_roi(value: list[list[float]] | str | None) -> list[list[float]] | str | None:
    if isinstance(value, list):
        if not 3 <= len(value) <= MAX_ROI_POINTS:
            raise ValueError(f"a region of interest is a polygon of 3 to {MAX_ROI_POINTS} (u, v) points")
        if not all(math.isfinite(c) for point in value for c in point):
            raise ValueError("the region of interest's points must be finite pixel coordinates")
    return value


class PoseOut(BaseModel):
    """TCP pose in the robot base frame."""

    position: list[float] = Field(description="x, y, z (m)")
    quat_xyzw: list[float] = Field(description="orientation quaternion (x, y, z, w), top-down approach")


class ImagePixelOut(BaseModel):
    """Where an action's position lies in one view's colour image."""

    view: int = Field(description="index of the view, in request order")
    u: float | None = Field(description="column (px, OpenCV: pixel centres at integers); None: behind it")
    v: float | None = Field(description="row (px); None when the position is behind the camera")
    in_image: bool = Field(description="whether (u, v) lies inside the image")


class ActionOut(BaseModel):
    """One ranked action."""

    rank: int = Field(description="0 is the best")
    primitive: PrimitiveName
    score: float = Field(description="Q value")
    pose: PoseOut = Field(description="grasp: TCP target; shift: where the closed fingers touch down")
    pixel: list[int] = Field(description="(row, col) on the heightmap")
    rotation: int = Field(description="rotation index k; yaw = k * 2 pi / rotations")
    yaw: float = Field(description="rad, direction of the jaws' closing axis (grasp) or of the push")
    width: float | None = Field(None, description="grasp: jaw opening before closing (m)")
    approach_height: float | None = Field(None, description="grasp: TCP height above the table (m)")
    push: list[float] | None = Field(None, description="shift: push vector (m)")
    end_position: list[float] = Field(description="shift: where the push ends; grasp: the grasp position")
    image_pixels: list[ImagePixelOut] = Field(
        default_factory=list, description="the pose's position projected into each view's colour image"
    )


class TimingsOut(BaseModel):
    """Where the request's time went (seconds)."""

    decode: float
    heightmap: float
    inference: float
    ranking: float
    checks: float = Field(0.0, description="the frame checks behind the answer's warnings")
    total: float


class ModelRef(BaseModel):
    """Which model answered (the same values come in every answer's X-Model-* headers)."""

    id: str = Field(description="the model card's name and the first 12 hex digits of the sha256")
    sha256: str = Field(description="sha256 of the served ONNX file")
    version: str = Field(description="the adqn version serving it")


class HeightmapSpecOut(BaseModel):
    """The heightmap grid the actions refer to."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    resolution: float
    table_height: float
    max_height: float
    rows: int
    cols: int


class PlacementOut(BaseModel):
    """Where the workspace lies over the cell's table or bin, in the base frame."""

    x: float = Field(description="centre of the workspace footprint (m)")
    y: float = Field(description="centre of the workspace footprint (m)")
    yaw: float = Field(description="the grid's turn about that centre (rad, about base +z)")


class WorkspaceOut(HeightmapSpecOut):
    """The workspace the server serves over: bounds (before the turn), table height, grid, placement."""

    placement: PlacementOut
    cell: str | None = Field(description="the cell config it comes from; None: the model card's workspace")


class CameraOut(BaseModel):
    """A camera calibrated on the server (``adqn serve --calibration``)."""

    name: str = Field(description="what a view names in 'camera'")
    kind: Literal["eye-to-hand", "eye-in-hand"] = Field(
        description="eye-to-hand: fixed, T_base_cam from the file; eye-in-hand: on the flange, views send "
        "T_base_flange"
    )
    file: str = Field(description="the calibration file")


class ServedModelOut(ModelCard):
    """The served model's card, with the workspace and the cameras it is served with."""

    workspace: WorkspaceOut
    cameras: list[CameraOut] = Field(default_factory=list)


class LevelingOut(BaseModel):
    """What leveling the view on its table did before fusion (``adqn serve --level-table``)."""

    applied: bool = Field(description="whether the view's pose was corrected before fusion")
    reason: str = Field(description="what was corrected, or why the pose sent (or calibrated) was kept")
    tilt_deg: float | None = Field(description="the rotation that levels the view's table plane, deg")
    height_mm: float | None = Field(
        description="the camera height change that puts the plane at the table height, mm (+ raises)"
    )
    inliers: float | None = Field(description="share of the view's depth points on the plane")


class ViewOut(BaseModel):
    """How the server used one view."""

    view: int = Field(description="index of the view, in request order")
    camera: str | None = Field(description="the calibrated camera it named, if any")
    pose_from: PoseSource = Field(description="where T_base_cam came from")
    depth_scale: float | None = Field(
        description="metres per unit applied to its 16-bit depth PNG; None for .npy depth (metres)"
    )
    roi: bool = Field(description="whether a region of interest dropped pixels outside it")
    leveling: LevelingOut | None = Field(
        None, description="what leveling on the table did; absent where the server does not level"
    )

    @model_serializer(mode="wrap")
    def _without_absent_leveling(self, handler: SerializerFunctionWrapHandler):
        # A server that does not level answers as before leveling existed (no "leveling": null). No
        # return annotation: pydantic would take it for the response's schema.
        data = handler(self)
        if data.get("leveling") is None:
            data.pop("leveling", None)
        return data


class GraspResponse(BaseModel):
    """Ranked actions for one scene, with what says how far to trust them."""

    model: ModelRef
    timings: TimingsOut
    actions: list[ActionOut]
    heightmap_spec: HeightmapSpecOut
    coverage: float = Field(description="fraction of the workspace heightmap the views observed")
    views: list[ViewOut] = Field(default_factory=list)
    warnings: list[str] = Field(
        default_factory=list,
        description="what may make these actions wrong (low coverage, a repaired pose, a depth scale or "
        "table that does not fit the model...): empty when nothing was found",
    )


class ErrorResponse(BaseModel):
    """Every 4xx/5xx answer: what went wrong and what to change."""

    detail: str
    errors: list[str] = Field(default_factory=list, description="one line per invalid field, when known")


class StatusResponse(BaseModel):
    """Liveness or readiness."""

    status: str
