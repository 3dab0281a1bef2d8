"""One camera view from files: colour PNG, depth (16-bit PNG or float32 .npy) and the meta JSON.

The layout is the one ``adqn sim render`` writes and ``POST /v1/grasps`` takes: ``meta`` holds
``intrinsics`` (width, height, fx, fy, cx, cy), ``T_base_cam`` (4 x 4, metres) and, for a 16-bit depth
PNG, ``depth_scale`` (metres per unit; a RealSense D435 reports millimetres: 0.001).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from hardware.types import CameraIntrinsics, RGBDFrame


class FrameFileError(ValueError):
    """A view's files cannot be read as a frame; the message says what to fix."""


def read_frame(color_path: Path, depth_path: Path, meta_path: Path) -> RGBDFrame:
    """The frame the three files describe.

    Raises:
        FrameFileError: for an unreadable image, a colour image that is not 8-bit, a 16-bit depth PNG
            without ``depth_scale``, or meta lacking intrinsics or T_base_cam.
    """
    try:
        meta = json.loads(Path(meta_path).read_text())
    except json.JSONDecodeError as err:
        raise FrameFileError(f"{meta_path}: not JSON ({err.msg} at line {err.lineno})") from err
    missing = [key for key in ("intrinsics", "T_base_cam") if key not in meta]
    if missing:
        raise FrameFileError(f"{meta_path} lacks {', '.join(missing)}: see `adqn sim render` for the layout")
    bgr = cv2.imread(str(color_path), cv2.IMREAD_UNCHANGED)
    if bgr is None or bgr.dtype != np.uint8 or bgr.ndim != 3:
        raise FrameFileError(f"{color_path}: the colour image must be an 8-bit RGB PNG")
    color = np.ascontiguousarray(cv2.cvtColor(bgr[:, :, :3], cv2.COLOR_BGR2RGB), dtype=np.uint8)
    depth = _read_depth(Path(depth_path), meta.get("depth_scale"))
    try:
        intrinsics = CameraIntrinsics(**meta["intrinsics"])
        return RGBDFrame(
            color=color,
            depth=depth,
            intrinsics=intrinsics,
            T_base_cam=np.asarray(meta["T_base_cam"], dtype=np.float64),
            camera=Path(color_path).stem.removesuffix("_color"),
        )
    except (TypeError, ValueError) as err:
        raise FrameFileError(f"{meta_path} and the images do not make a frame: {err}") from err


def _read_depth(path: Path, depth_scale: object) -> np.ndarray:
    if path.suffix == ".npy":
        depth = np.load(path, allow_pickle=False)
        if depth.dtype != np.float32:
            raise FrameFileError(f"{path}: a .npy depth must be float32 metres, got {depth.dtype}")
        return depth
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
        raise FrameFileError(f"{path}: a depth PNG must be single-channel 16-bit")
    if not isinstance(depth_scale, int | float) or depth_scale <= 0:
        raise FrameFileError(
            "a 16-bit depth PNG needs meta.depth_scale (metres per unit; 0.001 for millimetres), got "
            f"{depth_scale!r}"
        )
    return (raw.astype(np.float32) * np.float32(depth_scale)).astype(np.float32)
