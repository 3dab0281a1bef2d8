"""Colour and depth heightmaps from one or more RGB-D frames, and the network's input normalisation.

Points from every frame are fused in the base frame, cropped to the workspace footprint and height
range, and projected straight down onto the grid of ``HeightmapSpec``: the highest point of a pixel sets
its height and its colour. Heights are metres above the table (the table itself is 0).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from adqn.perception.grid import HeightmapSpec
from adqn.perception.pointcloud import PointCloud, fuse_frames
from hardware.types import RGBDFrame

# Input normalisation of the network, recorded in every ONNX model card. Colour uses the ImageNet
# statistics on RGB / 255. Depth has mean 0 on purpose: the zero padding added around a rotated
# heightmap then reads as bare table, not as a raised surface.
COLOR_MEAN = (0.485, 0.456, 0.406)
COLOR_STD = (0.229, 0.224, 0.225)
DEPTH_MEAN = 0.0
DEPTH_STD = 0.03

# Points down to this far below the table top still count as table (depth noise); lower ones (the floor
# seen past the table edge, outliers) are dropped.
BELOW_TABLE_MARGIN = 0.01
# A cell higher than this above the table shows something (an object), not the table.
OBJECT_HEIGHT = 0.01


def input_normalization() -> dict[str, object]:
    """The input normalisation as plain JSON, for model cards."""
    return {
        "color": {"mean": list(COLOR_MEAN), "std": list(COLOR_STD), "scale": "rgb / 255"},
        "valid_mask": "channel 3 of the colour input: 1 observed, 0 unobserved or padding",
        "depth": {"mean": DEPTH_MEAN, "std": DEPTH_STD, "unit": "m above the table"},
        "unobserved_color": "0 after normalisation, the same as padding",
    }


@dataclass(frozen=True)
class Heightmaps:
    """Colour and depth heightmaps on one grid.

    Attributes:
        color: H x W x 3 uint8 RGB of the highest point per pixel (0 where unobserved).
        valid: H x W bool, True where some frame observed the pixel (table included).
        depth: H x W float32 height above the table in metres (0 on the table and where unobserved).
        spec: the grid.
    """

    color: NDArray[np.uint8]
    valid: NDArray[np.bool_]
    depth: NDArray[np.float32]
    spec: HeightmapSpec

    def __post_init__(self) -> None:
        shape = self.spec.shape
        if self.color.shape != (*shape, 3) or self.valid.shape != shape or self.depth.shape != shape:
            raise ValueError(
                f"heightmaps must be {shape} (colour {shape} x 3) to match the spec, got colour "
                f"{self.color.shape}, valid {self.valid.shape}, depth {self.depth.shape}"
            )

    @property
    def coverage(self) -> float:
        """Fraction of pixels observed."""
        return float(self.valid.mean())

    def color_input(self) -> NDArray[np.float32]:
        """The network's colour input: 4 x H x W float32, normalised RGB and the valid mask.

        Unobserved pixels get 0 in the RGB channels, so they look exactly like the zero padding around a
        rotated heightmap.
        """
        mean = np.asarray(COLOR_MEAN, dtype=np.float32)
        std = np.asarray(COLOR_STD, dtype=np.float32)
        rgb = ((self.color.astype(np.float32) / np.float32(255.0) - mean) / std).astype(np.float32)
        rgb[~self.valid] = 0.0
        mask = self.valid.astype(np.float32)[None]
        return np.ascontiguousarray(np.concatenate([rgb.transpose(2, 0, 1), mask], axis=0))

    def depth_input(self) -> NDArray[np.float32]:
        """The network's depth input: 1 x H x W float32, (height - DEPTH_MEAN) / DEPTH_STD."""
        return ((self.depth - DEPTH_MEAN) / DEPTH_STD).astype(np.float32)[None]


def make_heightmaps(
    frames: Sequence[RGBDFrame], spec: HeightmapSpec, *, fill_holes: bool = True, hole_radius_px: int = 2
) -> Heightmaps:
    """Fuse RGB-D frames into colour and depth heightmaps.

    Hole filling: an unobserved pixel is a hole when a morphological closing of the observed mask with a
    (2 r + 1) square (r = ``hole_radius_px``) covers it, i.e. it lies in a gap at most 2 r pixels wide
    between observed pixels (sparse sampling by a distant or low-resolution camera, depth dropouts,
    thin occlusion shadows). A hole takes the lower median of the observed heights in its (2 r + 1)
    window, and the colour of that pixel: a height actually observed, never a blend of an object's top
    and the table, and on a tie the lower one, since a hole beside an edge usually hides the lower
    surface. Large unobserved regions (wide shadows, out of view) are not closed and stay
    ``valid=False``.

    Args:
        frames: captures with their camera poses in the base frame; frames with no valid depth add nothing.
        spec: the heightmap grid and height range.
        fill_holes: whether to fill small holes.
        hole_radius_px: r above (pixels).

    Returns:
        The heightmaps; all-unobserved when no frame saw the workspace.

    Raises:
        ValueError: if no frame is given or ``hole_radius_px`` is negative.
    """
    if len(frames) == 0:
        raise ValueError("make_heightmaps needs at least one RGB-D frame")
    if hole_radius_px < 0:
        raise ValueError(f"hole_radius_px must be >= 0, got {hole_radius_px}")
    return cloud_heightmaps(fuse_frames(frames), spec, fill_holes=fill_holes, hole_radius_px=hole_radius_px)


def cloud_heightmaps(
    cloud: PointCloud, spec: HeightmapSpec, *, fill_holes: bool = True, hole_radius_px: int = 2
) -> Heightmaps:
    """:func:`make_heightmaps` of a base-frame point cloud already fused (for a caller that needs the
    points too)."""
    color, valid, depth = _project(cloud, spec)
    if fill_holes and hole_radius_px > 0 and valid.any():
        _fill_small_holes(color, valid, depth, radius=hole_radius_px)
    return Heightmaps(color=color, valid=valid, depth=depth, spec=spec)


def _project(
    cloud: PointCloud, spec: HeightmapSpec
) -> tuple[NDArray[np.uint8], NDArray[np.bool_], NDArray[np.float32]]:
    rows_n, cols_n = spec.shape
    color = np.zeros((rows_n, cols_n, 3), dtype=np.uint8)
    valid = np.zeros((rows_n, cols_n), dtype=bool)
    depth = np.zeros((rows_n, cols_n), dtype=np.float32)
    x, y = cloud.points[:, 0], cloud.points[:, 1]
    height = cloud.points[:, 2] - spec.table_height
    col = np.floor((x - spec.x_min) / spec.resolution).astype(np.int64)
    row = np.floor((y - spec.y_min) / spec.resolution).astype(np.int64)
    keep = (
        (col >= 0)
        & (col < cols_n)
        & (row >= 0)
        & (row < rows_n)
        & (height >= -BELOW_TABLE_MARGIN)
        & (height <= spec.max_height)
    )
    if not keep.any():
        return color, valid, depth
    row, col, height, rgb = row[keep], col[keep], height[keep], cloud.colors[keep]
    # Highest point wins: sort by pixel, then by height, and keep the last point of every pixel run. One
    # float64 key (pixel + height scaled into [0, 1)) sorts several times faster than a two-key lexsort
    # and still resolves heights to well under a micrometre.
    pixel = row * cols_n + col
    span = spec.max_height + BELOW_TABLE_MARGIN
    order = np.argsort(pixel + (height + BELOW_TABLE_MARGIN) / (span * (1.0 + 1e-9)))
    pixel_sorted = pixel[order]
    last = np.ones(len(order), dtype=bool)
    last[:-1] = pixel_sorted[1:] != pixel_sorted[:-1]
    top = order[last]
    valid[row[top], col[top]] = True
    depth[row[top], col[top]] = np.maximum(height[top], 0.0)
    color[row[top], col[top]] = rgb[top]
    return color, valid, depth


def _fill_small_holes(
    color: NDArray[np.uint8], valid: NDArray[np.bool_], depth: NDArray[np.float32], *, radius: int
) -> None:
    size = 2 * radius + 1
    kernel = np.ones((size, size), dtype=np.uint8)
    closed = cv2.morphologyEx(valid.astype(np.uint8), cv2.MORPH_CLOSE, kernel).astype(bool)
    hole_rows, hole_cols = np.nonzero(closed & ~valid)
    if len(hole_rows) == 0:
        return
    # Gather each hole's window from a NaN-padded copy so unobserved neighbours drop out.
    observed = np.where(valid, depth, np.nan)
    padded_depth = np.pad(observed, radius, constant_values=np.nan)
    padded_color = np.pad(color, ((radius, radius), (radius, radius), (0, 0)))
    offsets = np.arange(-radius, radius + 1)
    win_rows = hole_rows[:, None] + radius + np.repeat(offsets, size)[None, :]
    win_cols = hole_cols[:, None] + radius + np.tile(offsets, size)[None, :]
    window = padded_depth[win_rows, win_cols]
    # The closing only covers pixels with an observed pixel within ``radius``, so every count is >= 1.
    count = np.isfinite(window).sum(axis=1)
    ranked = np.argsort(np.where(np.isfinite(window), window, np.inf), axis=1, kind="stable")
    pick = np.arange(len(count))
    lower_median = ranked[pick, (count - 1) // 2]
    depth[hole_rows, hole_cols] = window[pick, lower_median]
    color[hole_rows, hole_cols] = padded_color[win_rows[pick, lower_median], win_cols[pick, lower_median]]
    valid[hole_rows, hole_cols] = True
