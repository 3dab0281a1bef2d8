"""RGB-D frames to coloured point clouds in the robot base frame (numpy only)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hardware.types import RGBDFrame


@dataclass(frozen=True)
class PointCloud:
    """Points in the base frame with their colours.

    Attributes:
        points: N x 3 float64 base-frame coordinates (m).
        colors: N x 3 uint8 RGB.
    """

    points: NDArray[np.float64]
    colors: NDArray[np.uint8]

    def __len__(self) -> int:
        return int(self.points.shape[0])


def frame_to_points(frame: RGBDFrame) -> tuple[NDArray[np.float64], NDArray[np.uint8]]:
    """Back-project the valid depth pixels of a frame into the base frame.

    A pixel is valid when its depth is finite and positive. Pixel (u, v) is taken at its integer
    coordinates, which is where the OpenCV intrinsics put pixel centres.

    Args:
        frame: an aligned colour + depth capture with its camera pose.

    Returns:
        (points_base N x 3 float64, colors N x 3 uint8); both empty (0 x 3) when no pixel is valid.
    """
    depth = frame.depth.ravel()
    with np.errstate(invalid="ignore"):
        index = np.flatnonzero(np.isfinite(depth) & (depth > 0.0))
    K = frame.intrinsics
    v, u = np.divmod(index, K.width)
    z = depth[index].astype(np.float64)
    x = (u - K.cx) * (z / K.fx)
    y = (v - K.cy) * (z / K.fy)
    # Row by row rather than an N x 3 @ 3 x 3 product, which numpy runs several times slower.
    R, t = frame.T_base_cam[:3, :3], frame.T_base_cam[:3, 3]
    points_base = np.empty((len(index), 3))
    for axis in range(3):
        points_base[:, axis] = R[axis, 0] * x + R[axis, 1] * y + R[axis, 2] * z + t[axis]
    colors = frame.color.reshape(-1, 3)[index]
    return points_base, colors


def fuse_frames(frames: Sequence[RGBDFrame]) -> PointCloud:
    """One point cloud holding the valid points of every frame, in the base frame.

    Args:
        frames: captures from one or more cameras (or one camera at several poses).

    Returns:
        The concatenated point cloud (possibly empty).
    """
    points: list[NDArray[np.float64]] = [np.zeros((0, 3))]
    colors: list[NDArray[np.uint8]] = [np.zeros((0, 3), dtype=np.uint8)]
    for frame in frames:
        frame_points, frame_colors = frame_to_points(frame)
        points.append(frame_points)
        colors.append(frame_colors)
    return PointCloud(np.concatenate(points, axis=0), np.concatenate(colors, axis=0))
