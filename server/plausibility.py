"""Is a grasp request worth its CPU? Checks made before anything is decoded, and one right after the
heightmap is built: the pixel budget, a camera that sees the workspace, and the heightmap's coverage.

Each raises :class:`server.decode.InputError` saying what was found and what to fix (422 at the edge).
"""

from __future__ import annotations

import numpy as np

from adqn.perception.frame_check import MIN_COVERAGE
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from hardware.transforms import Matrix4
from server.decode import InputError
from server.schemas import IntrinsicsIn, ViewIn

# Workspace points per side sampled for the "does the camera see the workspace" check.
_SAMPLES_PER_SIDE = 33


def check_pixel_budget(views: list[ViewIn], *, budget: int) -> None:
    """Refuse a request whose views hold more pixels than ``budget`` in all.

    Every image's size must equal its view's intrinsics (checked from the file header before decoding),
    so the intrinsics are what the decoders would allocate.

    Raises:
        InputError: naming the request's pixels and the budget.
    """
    pixels = sum(view.intrinsics.width * view.intrinsics.height for view in views)
    if pixels > budget:
        raise InputError(
            f"the request holds {len(views)} view(s) of {pixels:,} pixels in all, over this server's budget "
            f"of {budget:,} pixels: send fewer or smaller views (scale fx, fy, cx, cy with the images)"
        )


def check_camera_sees_workspace(
    index: int, intrinsics: IntrinsicsIn, T_base_cam: Matrix4, spec: HeightmapSpec
) -> None:
    """Refuse a view whose camera, placed by ``T_base_cam``, sees no point of the workspace.

    The workspace's floor and ceiling are sampled on a grid and projected into the image: a pose that
    looks away from the table (a wrong frame, a transposed matrix, millimetres for metres) sees none.

    Raises:
        InputError: naming the view and the workspace.
    """
    xs = np.linspace(spec.x_min, spec.x_max, _SAMPLES_PER_SIDE)
    ys = np.linspace(spec.y_min, spec.y_max, _SAMPLES_PER_SIDE)
    zs = (spec.table_height, spec.table_height + spec.max_height)
    grid = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)
    T_cam_base = np.linalg.inv(np.asarray(T_base_cam, dtype=np.float64))
    points = grid @ T_cam_base[:3, :3].T + T_cam_base[:3, 3]
    ahead = points[points[:, 2] > 1e-3]
    u = intrinsics.fx * ahead[:, 0] / ahead[:, 2] + intrinsics.cx
    v = intrinsics.fy * ahead[:, 1] / ahead[:, 2] + intrinsics.cy
    inside = (u >= 0) & (u < intrinsics.width) & (v >= 0) & (v < intrinsics.height)
    if not inside.any():
        raise InputError(
            f"view {index}: its camera never sees a point inside the workspace x [{spec.x_min:g}, "
            f"{spec.x_max:g}], y [{spec.y_min:g}, {spec.y_max:g}] m (none projects into its "
            f"{intrinsics.width} x {intrinsics.height} image): check T_base_cam (the camera optical frame "
            "in the robot base frame: x right, y down, z forward, metres) or the flange pose"
        )


def check_coverage(heightmaps: Heightmaps, *, views: int, minimum: float) -> None:
    """Refuse heightmaps of which the views observed less than ``minimum`` (a fraction).

    Raises:
        InputError: with the coverage found.
    """
    coverage = float(heightmaps.valid.mean())
    if coverage < minimum:
        raise InputError(
            f"the {views} view(s) cover {coverage * 100:.1f} % of the workspace heightmap; at least "
            f"{minimum * 100:.1f} % is needed: check the depth images (0 or NaN marks invalid pixels), "
            "depth_scale, the intrinsics and T_base_cam"
        )


def coverage_warning(heightmaps: Heightmaps, *, views: int) -> str | None:
    """A warning when the views observed less of the workspace than ``adqn check-frame`` asks of a frame
    (:data:`adqn.perception.frame_check.MIN_COVERAGE`), or None: unseen cells read as bare table, so
    objects there get no actions."""
    coverage = heightmaps.coverage
    if coverage >= MIN_COVERAGE:
        return None
    return (
        f"the {views} view(s) cover {coverage:.0%} of the workspace heightmap (check-frame asks for "
        f"{MIN_COVERAGE:.0%}): objects in the unseen part get no actions"
    )
