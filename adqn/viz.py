"""Pictures for people: depth images, heightmaps, Q maps and actions drawn on them (RGB uint8 arrays).

Also the one writer of depth as a 16-bit PNG (the file and wire format: uint16 units of ``depth_scale``
metres, 0 = invalid) beside the PNG writer, since both end up on disk next to each other.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from adqn.actions import Action, Primitive
from adqn.perception.frame_check import FrameCheck
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from hardware.types import RGBDFrame

DEPTH_SCALE = 0.001  # m per unit of a 16-bit depth PNG: millimetres, as a RealSense D435 reports them
GRASP_COLOR = (40, 200, 60)
SHIFT_COLOR = (240, 120, 20)
OK_COLOR, FIX_COLOR = (40, 200, 40), (230, 40, 40)


def write_png(path: Path, rgb: NDArray[np.uint8]) -> Path:
    """Write an RGB (or grey) uint8 image as PNG."""
    path.parent.mkdir(parents=True, exist_ok=True)
    image = rgb if rgb.ndim == 2 else cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    if not cv2.imwrite(str(path), image):
        raise OSError(f"could not write {path}")
    return path


def write_depth_png(path: Path, depth: NDArray[np.floating], *, depth_scale: float = DEPTH_SCALE) -> Path:
    """Write depth in metres as a 16-bit single-channel PNG of ``depth_scale`` metre units.

    Invalid pixels (0, NaN, negative) and depths beyond the format's range (65535 units) are written as
    0, never clipped to a false depth.
    """
    if depth_scale <= 0:
        raise ValueError(f"depth_scale must be positive, got {depth_scale}")
    d = np.asarray(depth, dtype=np.float64)
    units = np.round(np.where(np.isfinite(d), d, 0.0) / depth_scale)
    units[(units < 0) | (units > np.iinfo(np.uint16).max)] = 0
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), units.astype(np.uint16)):
        raise OSError(f"could not write {path}")
    return path


def colorize(
    values: NDArray[np.floating], *, lo: float | None = None, hi: float | None = None
) -> NDArray[np.uint8]:
    """False-colour (turbo) RGB image of a 2-D array; NaN and non-finite values are black."""
    v = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(v)
    lo = float(v[finite].min()) if lo is None and finite.any() else (lo or 0.0)
    hi = float(v[finite].max()) if hi is None and finite.any() else (hi or 1.0)
    scaled = np.zeros(v.shape, np.uint8)
    if hi > lo:
        scaled[finite] = np.clip((v[finite] - lo) / (hi - lo) * 255, 0, 255).astype(np.uint8)
    rgb = cv2.cvtColor(cv2.applyColorMap(scaled, cv2.COLORMAP_TURBO), cv2.COLOR_BGR2RGB)
    rgb[~finite] = 0
    return np.asarray(rgb, dtype=np.uint8)


def depth_preview(
    depth: NDArray[np.floating], *, lo: float | None = None, hi: float | None = None, ticks: int = 5
) -> NDArray[np.uint8]:
    """A depth image in false colour with a colour bar on its right labelled in metres.

    Args:
        depth: H x W depth in metres; 0 or NaN is invalid (black).
        lo: depth of the bar's bottom colour (default: the nearest valid depth).
        hi: depth of the bar's top colour (default: the farthest valid depth).
        ticks: labelled depths along the bar, ``lo`` to ``hi``.
    """
    d = np.where(np.asarray(depth, dtype=np.float64) > 0, depth, np.nan)
    finite = np.isfinite(d)
    lo = float(d[finite].min()) if lo is None and finite.any() else (0.0 if lo is None else lo)
    hi = float(d[finite].max()) if hi is None and finite.any() else (1.0 if hi is None else hi)
    hi = max(hi, lo + 1e-3)  # a flat scene still gets a readable bar
    image = colorize(d, lo=lo, hi=hi)
    rows = image.shape[0]
    margin = max(8, rows // 24)
    bar_rows = rows - 2 * margin
    # The bar's top row is the farthest depth, matching "up is far" in the label order.
    ramp = np.linspace(hi, lo, bar_rows)[:, None].repeat(max(12, rows // 24), axis=1)
    bar = colorize(ramp, lo=lo, hi=hi)
    scale = max(0.35, rows / 1200)
    font = cv2.FONT_HERSHEY_SIMPLEX
    values = [hi - (hi - lo) * i / max(ticks - 1, 1) for i in range(ticks)]
    labels = [f"{value:.3f} m" for value in values]
    text_width = max(cv2.getTextSize(label, font, scale, 1)[0][0] for label in labels)
    x = 8 + bar.shape[1]
    panel = np.full((rows, x + 7 + text_width + 8, 3), 255, np.uint8)
    panel[margin : margin + bar_rows, 8:x] = bar
    for i, label in enumerate(labels):
        row = margin + round((bar_rows - 1) * i / max(ticks - 1, 1))
        cv2.line(panel, (x, row), (x + 4, row), (0, 0, 0), 1)
        cv2.putText(panel, label, (x + 7, row + 4), font, scale, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([image, panel], axis=1)


def heightmap_image(heightmaps: Heightmaps, *, scale: int = 2) -> NDArray[np.uint8]:
    """Colour heightmap beside the depth heightmap (0-0.15 m), unobserved pixels black."""
    color = heightmaps.color.copy()
    color[~heightmaps.valid] = 0
    depth = colorize(np.where(heightmaps.valid, heightmaps.depth, np.nan), lo=0.0, hi=0.15)
    pair = np.concatenate([color, np.full((color.shape[0], 4, 3), 255, np.uint8), depth], axis=1)
    return np.asarray(cv2.resize(pair, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST), np.uint8)


def draw_actions(
    image: NDArray[np.uint8],
    actions: Sequence[Action],
    *,
    resolution: float,
    scale: int = 1,
    label: bool = True,
) -> NDArray[np.uint8]:
    """Draw grasps (a bar along the closing axis with jaw ticks) and shifts (an arrow) on a heightmap image.

    Args:
        image: RGB image of the heightmap grid, ``scale`` image pixels per heightmap pixel.
        actions: ranked actions, best first (drawn thicker).
        resolution: metres per heightmap pixel.
        scale: image pixels per heightmap pixel.
        label: number the actions by rank.
    """
    out = image.copy()
    for rank, action in enumerate(actions):
        centre = np.array([action.col + 0.5, action.row + 0.5]) * scale
        direction = np.array([math.cos(action.yaw), math.sin(action.yaw)])  # (col, row): x, y
        if action.primitive is Primitive.GRASP:
            half = 0.5 * (action.width or 0.085) / resolution * scale
            a, b = centre - direction * half, centre + direction * half
            cv2.line(out, _pt(a), _pt(b), GRASP_COLOR, 2 if rank == 0 else 1)
            normal = np.array([-direction[1], direction[0]]) * 4 * scale
            for end in (a, b):
                cv2.line(out, _pt(end - normal), _pt(end + normal), GRASP_COLOR, 1)
        else:
            push = action.push if action.push is not None else direction * 0.10
            length = float(np.hypot(push[0], push[1])) / resolution * scale
            cv2.arrowedLine(
                out, _pt(centre), _pt(centre + direction * length), SHIFT_COLOR, 2 if rank == 0 else 1
            )
        if label:
            cv2.putText(
                out, str(rank + 1), _pt(centre + 3), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 255), 1
            )
    return out


def _pt(xy: NDArray[np.float64]) -> tuple[int, int]:
    return round(float(xy[0])), round(float(xy[1]))


def project(frame: RGBDFrame, points_base: NDArray[np.float64]) -> NDArray[np.float64]:
    """Pixel (u, v) of each base-frame point in the frame's image (NaN behind the camera)."""
    T_cam_base = np.linalg.inv(frame.T_base_cam)
    cam = points_base @ T_cam_base[:3, :3].T + T_cam_base[:3, 3]
    K = frame.intrinsics
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K.fx * cam[:, 0] / cam[:, 2] + K.cx
        v = K.fy * cam[:, 1] / cam[:, 2] + K.cy
    behind = cam[:, 2] <= 0
    return np.where(behind[:, None], np.nan, np.stack([u, v], axis=1))


def draw_overlay(
    frame: RGBDFrame, spec: HeightmapSpec, check: FrameCheck, actions: Sequence[Action]
) -> NDArray[np.uint8]:
    """The colour image with the workspace at the table's height (green if the check passed, red if
    not), the top actions (grasps green, shifts orange, the best largest) and the verdict."""
    image = np.ascontiguousarray(frame.color.copy())
    z = spec.table_height
    corners = np.array(
        [
            [spec.x_min, spec.y_min, z],
            [spec.x_max, spec.y_min, z],
            [spec.x_max, spec.y_max, z],
            [spec.x_min, spec.y_max, z],
        ]
    )
    pixels = project(frame, corners)
    if np.isfinite(pixels).all():
        cv2.polylines(image, [pixels.round().astype(np.int32)], True, OK_COLOR if check.ok else FIX_COLOR, 2)
    for rank, action in enumerate(actions):
        uv = project(frame, np.asarray(action.position, dtype=np.float64)[None])[0]
        if not np.isfinite(uv).all():
            continue
        colour = GRASP_COLOR if action.primitive is Primitive.GRASP else SHIFT_COLOR
        centre = (int(np.rint(uv[0])), int(np.rint(uv[1])))
        cv2.circle(image, centre, max(3, 9 - 2 * rank), colour, 2)
        cv2.circle(image, centre, 1, colour, -1)  # the point itself: a ring alone leaves it unmarked
        cv2.putText(
            image, str(rank + 1), (centre[0] + 8, centre[1] - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1
        )
    cv2.putText(
        image,
        check.verdict()[:90],
        (8, 20),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.45,
        OK_COLOR if check.ok else FIX_COLOR,
        1,
    )
    return image
