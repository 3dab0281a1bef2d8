"""What an answer says about how far to trust it: coverage, how each view was used, warnings, and where
each action lies in each camera image.

The warnings come from the checks that exist already: ``adqn check-frame``'s per-view checks
(:func:`adqn.perception.frame_check.check_frame`: a depth scale off by a driver's factor, a pose without
the camera's tilt, a table off the model's height, the robot in view) and the coverage the server
measures; plus what the server did to the request (a re-orthonormalised pose, a defaulted depth scale, a
view leveled on its table, or left unleveled and why).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from adqn.actions import Action
from adqn.perception.frame_check import check_frame
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from adqn.perception.leveling import LeveledFrames, ViewLeveling
from adqn.viz import project
from hardware.types import RGBDFrame
from server.cameras import CameraCalibrations
from server.decode import UploadedPart, is_png
from server.plausibility import coverage_warning
from server.schemas import GraspRequestMeta, ImagePixelOut, LevelingOut, ViewIn, ViewOut


def frame_problems(
    leveled: LeveledFrames,
    spec: HeightmapSpec,
    keep: Sequence[NDArray[np.bool_] | None] | None = None,
) -> list[str]:
    """What ``adqn check-frame`` finds wrong with each frame to fuse, one line per problem naming the view.

    A view with a region of interest (``keep``) is checked over the region's bounding box, so the pixels
    it dropped do not read as missing depth. A view leveling fitted the table of already is checked on
    that fit (:meth:`adqn.perception.leveling.LeveledFrames.fitted`): the crop draws the same points, so
    fitting them again would find the same plane.
    """
    frames = leveled.frames
    keeps = list(keep) if keep is not None else [None] * len(frames)
    return [
        f"view {index} ({frame.camera}): {problem}"
        for index, (frame, region, fitted) in enumerate(zip(frames, keeps, leveled.fitted(), strict=True))
        for problem in check_frame(_cropped(frame, region), spec, fitted=fitted).problems
    ]


def check_warnings(
    leveled: LeveledFrames,
    spec: HeightmapSpec,
    keep: Sequence[NDArray[np.bool_] | None],
    heightmaps: Heightmaps,
    *,
    checks: bool,
) -> list[str]:
    """What the frame checks find wrong with each view (with ``checks``: :func:`frame_problems`), and
    the views' fused coverage where it is low."""
    low = coverage_warning(heightmaps, views=len(leveled.frames))
    coverage = [] if low is None else [low]
    if not checks:
        return coverage
    # One view's frame check already names its coverage; several views' fused coverage is new.
    return frame_problems(leveled, spec, keep) + (coverage if len(leveled.frames) > 1 else [])


def _cropped(frame: RGBDFrame, keep: NDArray[np.bool_] | None) -> RGBDFrame:
    """``frame`` cut to the bounding box of ``keep`` (the same camera, its principal point moved)."""
    if keep is None or not keep.any():
        return frame
    rows, cols = np.nonzero(keep)
    top, bottom, left, right = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    k = frame.intrinsics
    intrinsics = dataclasses.replace(
        k, width=int(right - left), height=int(bottom - top), cx=k.cx - left, cy=k.cy - top
    )
    return dataclasses.replace(
        frame,
        color=np.ascontiguousarray(frame.color[top:bottom, left:right]),
        depth=np.ascontiguousarray(frame.depth[top:bottom, left:right]),
        intrinsics=intrinsics,
    )


def request_warnings(
    meta: GraspRequestMeta,
    depths: Sequence[UploadedPart],
    cameras: CameraCalibrations,
    leveled: LeveledFrames,
) -> list[str]:
    """What the server assumed or changed in the request: repaired poses, defaulted depth scales, nominal
    camera poses, views the server levels but left at their believed pose (and why)."""
    warnings = meta.pose_warnings() + _leveling_warnings(leveled)
    for index, (view, depth) in enumerate(zip(meta.view_list(), depths, strict=True)):
        nominal = cameras.nominal_camera(view)
        if nominal is not None:
            warnings.append(
                f"view {index}: camera {nominal!r} is placed at its nominal pose from the cell file, not a "
                f"measured one: calibrate it (adqn calibrate) and start the server with --calibration "
                f"{nominal}=FILE"
            )
        if is_png(depth) and "depth_scale" not in view.model_fields_set:
            warnings.append(
                f"view {index}: depth_scale not given, so {view.depth_scale:g} m per unit of its 16-bit "
                "PNG was assumed (a RealSense D400's default): send the camera's depth scale"
            )
    return warnings


def _leveling_warnings(leveled: LeveledFrames) -> list[str]:
    """A line per view that leveling left at its believed pose, saying why (none where it is off)."""
    return [
        f"view {index} ({view.camera}): not leveled on the table, {view.reason}"
        for index, view in leveled.kept()
    ]


def view_reports(
    views: Sequence[ViewIn],
    depths: Sequence[UploadedPart],
    cameras: CameraCalibrations,
    leveled: LeveledFrames,
) -> list[ViewOut]:
    """How each view was used: its camera, where its pose came from, the depth scale applied, its ROI,
    and what leveling on the table did to it (where the server levels)."""
    leveling = [_leveling_out(v) for v in leveled.views] if leveled.on else [None] * len(views)
    return [
        ViewOut(
            view=index,
            camera=view.camera,
            pose_from=cameras.pose_source(view),
            depth_scale=view.depth_scale if is_png(depth) else None,
            roi=view.roi is not None,
            leveling=leveling[index],
        )
        for index, (view, depth) in enumerate(zip(views, depths, strict=True))
    ]


def _leveling_out(view: ViewLeveling) -> LevelingOut:
    return LevelingOut(
        applied=view.applied,
        reason=view.reason,
        tilt_deg=view.tilt_deg,
        height_mm=view.height_mm,
        inliers=view.inliers,
    )


def image_pixels(actions: Sequence[Action], frames: Sequence[RGBDFrame]) -> list[list[ImagePixelOut]]:
    """Per action, its base-frame position projected into every view's colour image."""
    if not actions:
        return []
    positions = np.stack([np.asarray(action.position, dtype=np.float64) for action in actions])
    per_view = [project(frame, positions) for frame in frames]
    return [
        [_pixel(index, uv[rank], frames[index]) for index, uv in enumerate(per_view)]
        for rank in range(len(actions))
    ]


def _pixel(index: int, uv: np.ndarray, frame: RGBDFrame) -> ImagePixelOut:
    if not np.isfinite(uv).all():
        return ImagePixelOut(view=index, u=None, v=None, in_image=False)
    u, v = float(uv[0]), float(uv[1])
    k = frame.intrinsics
    # Pixel centres at integers: the image spans -0.5 .. width - 0.5.
    inside = -0.5 <= u < k.width - 0.5 and -0.5 <= v < k.height - 0.5
    return ImagePixelOut(view=index, u=u, v=v, in_image=inside)
