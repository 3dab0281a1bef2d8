"""Pictures for people: depth images, heightmaps, Q maps and actions drawn on them (RGB uint8 arrays)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from adqn.actions import Action, Primitive
from adqn.perception.heightmap import Heightmaps

GRASP_COLOR = (40, 200, 60)
SHIFT_COLOR = (240, 120, 20)


def write_png(path: Path, rgb: NDArray[np.uint8]) -> Path:
    """Write an RGB (or grey) uint8 image as PNG."""
    path.parent.mkdir(parents=True, exist_ok=True)
    image = rgb if rgb.ndim == 2 else cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    if not cv2.imwrite(str(path), image):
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


def depth_image(depth: NDArray[np.float32]) -> NDArray[np.uint8]:
    """A camera depth image in false colour; invalid (0) pixels black."""
    d = np.where(depth > 0, depth, np.nan)
    return colorize(d)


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
