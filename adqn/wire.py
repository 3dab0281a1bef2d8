"""The grasp server's wire format as the client writes and reads it: file parts and ``meta`` of a
request, actions and image pixels of an answer."""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from adqn.actions import Action, Primitive
from hardware.types import RGBDFrame

FilePart = tuple[str, tuple[str, bytes, str]]


def encode_frames(frames: Sequence[RGBDFrame]) -> tuple[list[FilePart], dict[str, Any]]:
    """Multipart file parts (colour PNG, depth .npy) and the ``meta`` views for a grasp request."""
    if len(frames) == 0:
        raise ValueError("a grasp request needs at least one RGB-D frame")
    files: list[FilePart] = []
    views = []
    for i, frame in enumerate(frames):
        ok, png = cv2.imencode(".png", cv2.cvtColor(frame.color, cv2.COLOR_RGB2BGR))
        if not ok:
            raise ValueError(f"could not encode the colour image of frame {i} as PNG")
        depth = io.BytesIO()
        np.save(depth, np.ascontiguousarray(frame.depth, dtype=np.float32), allow_pickle=False)
        files.append(("color", (f"color_{i}.png", png.tobytes(), "image/png")))
        files.append(("depth", (f"depth_{i}.npy", depth.getvalue(), "application/x-npy")))
        views.append(view_meta(frame))
    return files, {"views": views}


def view_meta(frame: RGBDFrame) -> dict[str, Any]:
    """One view's ``meta`` fields of a grasp request: the intrinsics and T_base_cam of ``frame``.

    As the single-view form of ``meta`` (with ``depth_scale`` added for a 16-bit depth PNG), or as one
    entry of its ``views`` list.
    """
    k = frame.intrinsics
    intrinsics = {"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy}
    return {"intrinsics": intrinsics, "T_base_cam": frame.T_base_cam.tolist()}


def action_from_json(data: dict[str, Any]) -> Action:
    """An :class:`Action` from one entry of the response's ``actions``."""
    row, col = data["pixel"]
    push = data.get("push")
    return Action(
        primitive=Primitive(data["primitive"]),
        score=float(data["score"]),
        row=int(row),
        col=int(col),
        rotation=int(data["rotation"]),
        yaw=float(data["yaw"]),
        position=np.asarray(data["pose"]["position"], dtype=np.float64),
        quat_xyzw=np.asarray(data["pose"]["quat_xyzw"], dtype=np.float64),
        width=None if data.get("width") is None else float(data["width"]),
        push=None if push is None else np.asarray(push, dtype=np.float64),
    )


def view_fields(
    count: int,
    cameras: Sequence[str | None] | None,
    rois: Sequence[Sequence[tuple[float, float]] | None] | None,
) -> list[dict[str, Any]]:
    """Per frame, the meta fields that name its calibrated camera or give its region of interest."""
    for name, given in (("cameras", cameras), ("rois", rois)):
        if given is not None and len(given) != count:
            raise ValueError(f"{name} has {len(given)} entries for {count} frame(s): give one per frame")
    views: list[dict[str, Any]] = [{} for _ in range(count)]
    for view, camera in zip(views, cameras or [None] * count, strict=True):
        if camera is not None:
            view["camera"] = camera
    for view, roi in zip(views, rois or [None] * count, strict=True):
        if roi is not None:
            view["roi"] = [[float(u), float(v)] for u, v in roi]
    return views


def image_pixels(action: dict[str, Any]) -> list[tuple[float, float] | None]:
    """An action's (u, v) per view from the response, None where it lies behind the camera."""
    return [
        None if pixel["u"] is None else (float(pixel["u"]), float(pixel["v"]))
        for pixel in action.get("image_pixels", [])
    ]
