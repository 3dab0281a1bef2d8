"""Rotation plumbing: conventions, 90-degree consistency, round trips and the executed-pixel map."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from numpy.typing import NDArray

from adqn.model import ModelConfig, build_network, rotate_inputs, rotated_pixel, unrotate_maps

torch.set_num_threads(1)

H = W = 224
S = 320
R = 16


def quarter_turn(image: NDArray[np.float32]) -> NDArray[np.float32]:
    """The scene turned by +90 deg yaw (from +x towards +y, i.e. from +col towards +row)."""
    return np.ascontiguousarray(np.rot90(image, k=-1, axes=(-2, -1)))


def smooth_scene(size: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """A colour input (3 smooth channels + a 0/1 mask) and a smooth depth input."""
    rng = np.random.default_rng(seed)
    rows, cols = np.mgrid[0:size, 0:size].astype(np.float32)
    channels = []
    for _ in range(4):
        field = np.zeros((size, size), dtype=np.float32)
        for _ in range(6):
            r0, c0 = rng.uniform(0, size, 2)
            sigma = rng.uniform(0.06, 0.15) * size
            field += rng.uniform(-1, 1) * np.exp(-((rows - r0) ** 2 + (cols - c0) ** 2) / (2 * sigma**2))
        channels.append(field)
    mask = (rng.random((size, size)) > 0.3).astype(np.float32)
    color = np.stack([*channels[:3], mask])
    return torch.from_numpy(color), torch.from_numpy(channels[3][None])


def interior(size: int, margin: int) -> NDArray[np.bool_]:
    """Pixels inside the heightmap's inscribed circle, ``margin`` px in from it."""
    rows, cols = np.mgrid[0:size, 0:size]
    centre = size / 2 - 0.5
    return np.hypot(rows - centre, cols - centre) < size / 2 - margin


def test_yaw_direction_maps_to_plus_col() -> None:
    centre = H // 2
    for k in range(R):
        yaw = 2 * math.pi * k / R
        # A bright dot 40 px from the centre along world yaw_k: image step (d_col, d_row) = (cos, sin).
        row = centre + round(40 * math.sin(yaw))
        col = centre + round(40 * math.cos(yaw))
        color = torch.zeros(4, H, W)
        color[0, row, col] = 1.0
        rotated = rotate_inputs(color, torch.zeros(1, H, W), num_rotations=R, padded_size=S, rotations=[k])
        peak = int(torch.argmax(rotated.color[0, 0]))
        peak_row, peak_col = divmod(peak, S)
        assert abs(peak_row - S // 2) <= 2, k
        assert abs(peak_col - (S // 2 + 40)) <= 2, k
    # Pixel (112, 112) sits half a pixel off the centre of an even grid, hence S / 2 - 1.
    assert rotated_pixel(centre + 20, centre, 4, height=H, width=W, padded_size=S) == (
        S // 2 - 1,
        S // 2 + 20,
    )


def test_quarter_turn_helper_turns_from_plus_col_to_plus_row() -> None:
    image = np.zeros((5, 5), dtype=np.float32)
    image[2, 3] = 1.0
    assert quarter_turn(image)[3, 2] == 1.0


def test_rotated_heightmap_at_k_equals_original_at_k_plus_4() -> None:
    color, depth = smooth_scene(H)
    # np.rot90(k=1) turns the scene by -90 deg, so its view at index k is the original's at k + 4.
    color_turned = torch.from_numpy(np.ascontiguousarray(np.rot90(color.numpy(), k=1, axes=(1, 2))))
    depth_turned = torch.from_numpy(np.ascontiguousarray(np.rot90(depth.numpy(), k=1, axes=(1, 2))))
    original = rotate_inputs(color, depth, num_rotations=R, padded_size=S)
    turned = rotate_inputs(color_turned, depth_turned, num_rotations=R, padded_size=S)
    inside = torch.from_numpy(interior(S, 2))
    for k in range(R):
        j = (k + 4) % R
        assert torch.allclose(turned.color[k, :3], original.color[j, :3], atol=1e-4), k
        assert torch.allclose(turned.depth[k], original.depth[j], atol=1e-4), k
        mismatched = (turned.color[k, 3] != original.color[j, 3]) & inside
        assert mismatched.float().mean() < 1e-3, k


def test_unrotate_inverts_rotate_in_the_interior() -> None:
    color, depth = smooth_scene(H, seed=1)
    rotated = rotate_inputs(color, depth, num_rotations=R, padded_size=S)
    back = unrotate_maps(rotated.depth, height=H, width=W)
    assert back.shape == (R, H, W)
    inside = torch.from_numpy(interior(H, 2))
    scale = float(depth.abs().max())
    for k in range(R):
        error = (back[k] - depth[0]).abs()[inside].max()
        tolerance = 1e-5 if k % 4 == 0 else 0.02 * scale
        assert error < tolerance, (k, float(error))
    subset = unrotate_maps(rotated.depth[[3, 9]], height=H, width=W, rotations=[3, 9])
    assert torch.allclose(subset, back[[3, 9]])


def test_network_maps_turn_with_the_scene() -> None:
    torch.manual_seed(0)
    config = ModelConfig(
        trunk_width=8, trunk_channels=16, fused_channels=32, head_channels=8, heightmap_size=44
    )
    net = build_network(config.model_copy(update={"padded_size": 64})).eval()
    color, depth = smooth_scene(44, seed=2)
    # Nearest sampling meets exact ties at 45 deg (points on pixel edges along the diagonals) and breaks
    # them differently for a turned input; a fully observed mask makes those ties harmless.
    color[3] = 1.0

    def q_maps(color: torch.Tensor, depth: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        batch = rotate_inputs(color, depth, num_rotations=R, padded_size=64)
        with torch.no_grad():
            shift_q, grasp_q = net(batch.color, batch.depth)
        return unrotate_maps(shift_q, height=44, width=44), unrotate_maps(grasp_q, height=44, width=44)

    shift, grasp = q_maps(color, depth)
    turned_color = torch.from_numpy(quarter_turn(color.numpy()))
    turned_depth = torch.from_numpy(quarter_turn(depth.numpy()))
    shift_turned, grasp_turned = q_maps(turned_color, turned_depth)
    assert shift.std() > 1e-3  # a constant map would pass trivially
    for k in range(R):
        j = (k + 4) % R
        for turned, original in ((shift_turned, shift), (grasp_turned, grasp)):
            expected = torch.from_numpy(quarter_turn(original[k].numpy()))
            assert torch.allclose(turned[j], expected, atol=1e-4), k


def test_rotated_pixel_is_where_the_pixel_lands() -> None:
    rng = np.random.default_rng(3)
    rows, cols = np.mgrid[0:H, 0:W].astype(np.float32)
    # Bilinear sampling reproduces a linear ramp exactly, so the rotated frame reads off, for each of its
    # pixels, which heightmap point its centre came from.
    color = torch.from_numpy(np.stack([rows + 0.5, cols + 0.5, np.zeros_like(rows), np.ones_like(rows)]))
    rotated = rotate_inputs(color, torch.zeros(1, H, W), num_rotations=R, padded_size=S)
    source_row, source_col = rotated.color[:, 0].numpy(), rotated.color[:, 1].numpy()
    for _ in range(200):
        row, col, k = int(rng.integers(20, H - 20)), int(rng.integers(20, W - 20)), int(rng.integers(R))
        target = rotated_pixel(row, col, k, height=H, width=W, padded_size=S)
        window = np.s_[k, target.row - 1 : target.row + 2, target.col - 1 : target.col + 2]
        distance = np.hypot(source_row[window] - (row + 0.5), source_col[window] - (col + 0.5))
        assert distance[1, 1] <= math.sqrt(0.5) + 1e-4
        assert distance[1, 1] <= distance.min() + 1e-4


def test_a_bright_pixel_lands_at_rotated_pixel() -> None:
    for k in range(R):
        row, col = 60 + 7 * k, 150 - 5 * k
        color = torch.zeros(4, H, W)
        color[0, row, col] = 1.0
        rotated = rotate_inputs(color, torch.zeros(1, H, W), num_rotations=R, padded_size=S, rotations=[k])
        peak_row, peak_col = divmod(int(torch.argmax(rotated.color[0, 0])), S)
        target = rotated_pixel(row, col, k, height=H, width=W, padded_size=S)
        assert max(abs(peak_row - target.row), abs(peak_col - target.col)) <= (0 if k % 4 == 0 else 1)


def test_bad_arguments_are_refused() -> None:
    color, depth = smooth_scene(32)
    with pytest.raises(ValueError, match="does not fit"):
        rotate_inputs(color, depth, num_rotations=R, padded_size=16)
    with pytest.raises(ValueError, match=r"\[0, 16\)"):
        rotate_inputs(color, depth, num_rotations=R, padded_size=64, rotations=[16])
    with pytest.raises(ValueError, match="colour must be"):
        rotate_inputs(color[:3], depth, num_rotations=R, padded_size=64)
    with pytest.raises(ValueError, match="rotation indices for"):
        unrotate_maps(torch.zeros(4, 1, 64, 64), height=32, width=32, rotations=[0, 1])
