"""Heightmaps from analytically ray-cast RGB-D frames of boxes on a table."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from adqn.perception import (
    COLOR_MEAN,
    COLOR_STD,
    DEPTH_STD,
    HeightmapSpec,
    frame_to_points,
    make_heightmaps,
)
from hardware.types import CameraIntrinsics, RGBDFrame

D435 = CameraIntrinsics(width=640, height=480, fx=610.0, fy=609.0, cx=318.5, cy=241.0)
SPEC = HeightmapSpec()
TABLE_RGB = (120, 120, 120)
BOX_RGB = (200, 30, 30)


@dataclass(frozen=True)
class Box:
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]


def look_at(eye: NDArray[np.float64], target: NDArray[np.float64]) -> NDArray[np.float64]:
    """T_base_cam of an optical frame at ``eye`` whose z axis points at ``target``."""
    z = (target - eye) / np.linalg.norm(target - eye)
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.99 else np.array([-1.0, 0.0, 0.0])
    x = np.cross(z, helper)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = eye
    return T


def render(T_base_cam: NDArray[np.float64], boxes: list[Box], K: CameraIntrinsics = D435) -> RGBDFrame:
    """Ray-cast a table (z = 0) and axis-aligned boxes exactly; depth is along the optical axis."""
    v, u = np.mgrid[0 : K.height, 0 : K.width].astype(np.float64)
    rays_cam = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u)], axis=-1)
    rays = rays_cam @ T_base_cam[:3, :3].T  # optical-axis component 1, so ray parameter = depth
    origin = T_base_cam[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(rays[..., 2] < 0, -origin[2] / rays[..., 2], np.inf)
        color = np.zeros((K.height, K.width, 3), dtype=np.uint8)
        color[np.isfinite(depth)] = TABLE_RGB
        for box in boxes:
            t1 = (np.asarray(box.lo) - origin) / rays
            t2 = (np.asarray(box.hi) - origin) / rays
            t_near = np.nanmax(np.minimum(t1, t2), axis=-1)
            t_far = np.nanmin(np.maximum(t1, t2), axis=-1)
            hit = (t_far >= t_near) & (t_near > 0) & (t_near < depth)
            depth[hit] = t_near[hit]
            color[hit] = BOX_RGB
    depth[~np.isfinite(depth)] = 0.0
    return RGBDFrame(color=color, depth=depth.astype(np.float32), intrinsics=K, T_base_cam=T_base_cam)


CENTER = np.array([0.584, 0.0, 0.0])
OVERHEAD = look_at(np.array([0.584, 0.0, 0.65]), CENTER)
SIDE_45 = look_at(np.array([0.584 - 0.5, 0.0, 0.5]), CENTER)
# Box edges sit off the pixel boundaries, so every pixel is clearly on or off a box.
LOW_BOX = Box(lo=(0.5011, 0.0207, 0.0), hi=(0.5793, 0.0809, 0.05))
TALL_BOX = Box(lo=(0.5507, -0.0391, 0.0), hi=(0.6093, 0.0403, 0.15))


def erode(mask: NDArray[np.bool_], px: int) -> NDArray[np.bool_]:
    """Pixels of ``mask`` whose whole (2 px + 1) square lies in ``mask``."""
    kernel = np.ones((2 * px + 1, 2 * px + 1), dtype=np.uint8)
    return cv2.erode(mask.astype(np.uint8), kernel).astype(bool)


def footprint_masks(box: Box, spec: HeightmapSpec) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """(pixels whose centre lies on the box, pixels whose whole square lies off the box)."""
    rows, cols = np.mgrid[0 : spec.height, 0 : spec.width]
    x = spec.x_min + (cols + 0.5) * spec.resolution
    y = spec.y_min + (rows + 0.5) * spec.resolution
    inside = (x > box.lo[0]) & (x < box.hi[0]) & (y > box.lo[1]) & (y < box.hi[1])
    h = spec.resolution / 2
    touches = (x + h > box.lo[0]) & (x - h < box.hi[0]) & (y + h > box.lo[1]) & (y - h < box.hi[1])
    return inside, ~touches


def test_frame_to_points_lands_on_the_surfaces() -> None:
    frame = render(OVERHEAD, [LOW_BOX])
    points, colors = frame_to_points(frame)
    assert points.shape == (D435.width * D435.height, 3) and points.dtype == np.float64
    assert colors.shape == points.shape and colors.dtype == np.uint8
    on_box = np.all(colors == BOX_RGB, axis=1)
    lo, hi = np.asarray(LOW_BOX.lo), np.asarray(LOW_BOX.hi)
    assert np.all((points[on_box] > lo - 1e-5) & (points[on_box] < hi + 1e-5))
    assert np.isclose(points[on_box, 2].max(), hi[2], atol=1e-5)
    assert np.allclose(points[~on_box, 2], 0.0, atol=1e-5)


def test_frame_to_points_skips_invalid_depth() -> None:
    frame = render(OVERHEAD, [])
    frame.depth[:10] = np.nan
    frame.depth[10:20] = 0.0
    frame.depth[20:30] = -1.0
    points, _ = frame_to_points(frame)
    assert len(points) == D435.width * (D435.height - 30)


def test_overhead_heightmap_matches_true_heights() -> None:
    maps = make_heightmaps([render(OVERHEAD, [LOW_BOX])], SPEC)
    assert maps.depth.shape == (224, 224) and maps.depth.dtype == np.float32
    assert maps.coverage > 0.99
    on_box, off_box = footprint_masks(LOW_BOX, SPEC)
    assert np.median(np.abs(maps.depth[on_box] - LOW_BOX.hi[2])) < 0.003
    assert np.all(maps.depth[on_box] > 0.045)
    # Beside the box, thin occlusion shadows are filled from both sides; farther out all is table.
    far_off = erode(off_box, 2)
    assert np.all(maps.depth[far_off & maps.valid] < 0.003)
    assert np.all(maps.color[on_box] == BOX_RGB)
    assert np.all(maps.color[far_off & maps.valid] == TABLE_RGB)


def test_pixel_and_base_maps_invert_each_other_everywhere() -> None:
    for row in range(SPEC.height):
        for col in range(SPEC.width):
            point = SPEC.pixel_to_base(row, col)
            assert SPEC.base_to_pixel(point[0], point[1]) == (row, col)


def test_two_views_fuse_and_fill_occlusions() -> None:
    side = make_heightmaps([render(SIDE_45, [TALL_BOX])], SPEC)
    fused = make_heightmaps([render(SIDE_45, [TALL_BOX]), render(OVERHEAD, [TALL_BOX])], SPEC)
    on_box, off_box = footprint_masks(TALL_BOX, SPEC)
    # The 45 deg camera sits at -x, so the table just beyond the box (+x) is in its shadow.
    shadow = np.zeros_like(side.valid)
    r0, c0 = SPEC.base_to_pixel(TALL_BOX.hi[0] + 0.01, -0.02)
    r1, c1 = SPEC.base_to_pixel(TALL_BOX.hi[0] + 0.05, 0.02)
    shadow[r0:r1, c0:c1] = True
    assert not side.valid[shadow].any()
    assert fused.valid[shadow].all()
    assert np.all(fused.depth[shadow] < 0.003)
    assert np.median(np.abs(fused.depth[on_box] - TALL_BOX.hi[2])) < 0.003
    assert np.all(fused.depth[erode(off_box, 2) & fused.valid] < 0.003)


def test_small_holes_are_filled_and_large_gaps_are_not() -> None:
    # A quarter-resolution camera samples the table every ~4 mm, leaving 1-px gaps in a 2 mm grid.
    coarse = CameraIntrinsics(width=160, height=120, fx=152.5, fy=152.25, cx=79.5, cy=60.0)
    frame = render(OVERHEAD, [LOW_BOX], coarse)
    raw = make_heightmaps([frame], SPEC, fill_holes=False)
    filled = make_heightmaps([frame], SPEC)
    assert raw.coverage < 0.5
    assert filled.coverage > 0.99
    assert np.all(filled.depth[raw.valid] == raw.depth[raw.valid])
    on_box, off_box = footprint_masks(LOW_BOX, SPEC)
    interior = erode(on_box, 3)
    assert np.all(np.abs(filled.depth[interior] - LOW_BOX.hi[2]) < 1e-4)
    assert np.all(filled.color[interior] == BOX_RGB)
    # Holes within r = 2 px of the box may see only box samples; farther out they take the table.
    assert np.all(filled.depth[erode(off_box, 2) & filled.valid] < 1e-4)
    # The occlusion shadow of a tall box seen from the side is far wider than a hole: it stays unseen.
    side = make_heightmaps([render(SIDE_45, [TALL_BOX])], SPEC)
    assert (~side.valid).sum() > 100


@pytest.mark.parametrize("bad", [np.nan, 0.0])
def test_all_invalid_frame_gives_an_empty_map(bad: float) -> None:
    frame = render(OVERHEAD, [LOW_BOX])
    frame.depth[:] = bad
    maps = make_heightmaps([frame], SPEC)
    assert not maps.valid.any()
    assert np.all(maps.depth == 0.0) and np.all(maps.color == 0)
    good = make_heightmaps([render(OVERHEAD, [LOW_BOX])], SPEC)
    mixed = make_heightmaps([frame, render(OVERHEAD, [LOW_BOX])], SPEC)
    assert np.array_equal(mixed.depth, good.depth) and np.array_equal(mixed.valid, good.valid)


def test_points_outside_the_workspace_or_height_range_are_dropped() -> None:
    spec = HeightmapSpec(max_height=0.04)
    maps = make_heightmaps([render(OVERHEAD, [LOW_BOX])], spec)
    on_box, _ = footprint_masks(LOW_BOX, spec)
    # The box top is above max_height and the box hides the table, so its footprint is unobserved but
    # for the rim, where the camera sees the box's sides below max_height.
    assert not maps.valid[erode(on_box, 2)].any()
    assert np.all(maps.depth <= 0.04)
    empty = make_heightmaps([render(look_at(np.array([3.0, 3.0, 0.6]), np.array([3.0, 3.0, 0.0])), [])], SPEC)
    assert not empty.valid.any()


def test_network_inputs_are_normalised_and_carry_the_mask() -> None:
    side = make_heightmaps([render(SIDE_45, [TALL_BOX])], SPEC)
    color = side.color_input()
    depth = side.depth_input()
    assert color.shape == (4, 224, 224) and color.dtype == np.float32
    assert depth.shape == (1, 224, 224) and depth.dtype == np.float32
    assert np.array_equal(color[3], side.valid.astype(np.float32))
    assert np.all(color[:3, ~side.valid] == 0.0)
    row, col = np.argwhere(side.valid & (side.depth < 0.001))[0]
    expected = (np.asarray(TABLE_RGB) / 255.0 - np.asarray(COLOR_MEAN)) / np.asarray(COLOR_STD)
    assert np.allclose(color[:3, row, col], expected, atol=1e-5)
    assert np.allclose(depth[0], side.depth / DEPTH_STD)


def test_no_frames_is_an_error() -> None:
    with pytest.raises(ValueError, match="at least one"):
        make_heightmaps([], SPEC)
