"""The optimised rotations (cached grids, cropped un-rotation, mask kept out of the bilinear pass) give
bitwise the results of the straightforward computation: a fresh grid per call, every channel sampled on
the full frame, then cropped."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F
from torch import Tensor

from adqn.model import rotate_inputs, unrotate_maps
from adqn.model.rotation import pad_offsets

torch.set_num_threads(1)


def reference_grid(indices: list[int], num_rotations: int, size: int, *, sign: float) -> Tensor:
    """The sampling grid built from scratch for exactly these rotations."""
    yaws = torch.tensor(indices, dtype=torch.float64) * (2.0 * math.pi / num_rotations)
    c, s = torch.cos(yaws), sign * torch.sin(yaws)
    zeros = torch.zeros_like(c)
    theta = torch.stack([torch.stack([c, -s, zeros], -1), torch.stack([s, c, zeros], -1)], dim=1)
    return F.affine_grid(theta.float(), [len(indices), 1, size, size], align_corners=False)


def reference_rotate(
    color: Tensor, depth: Tensor, *, num_rotations: int, size: int, indices: list[int]
) -> tuple[Tensor, Tensor]:
    """Pad, sample all five channels bilinearly, then the mask again nearest."""
    height, width = color.shape[1:]
    top, left = pad_offsets(height, width, size)
    stacked = torch.cat([color, depth])
    padded = F.pad(stacked, (left, size - width - left, top, size - height - top))
    batch = padded.unsqueeze(0).repeat(len(indices), 1, 1, 1)
    grid = reference_grid(indices, num_rotations, size, sign=1.0)
    smooth = F.grid_sample(batch, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    mask = F.grid_sample(batch[:, 3:4], grid, mode="nearest", padding_mode="zeros", align_corners=False)
    return torch.cat([smooth[:, :3], mask], dim=1), smooth[:, 4:]


def reference_unrotate(
    q: Tensor, *, height: int, width: int, num_rotations: int, indices: list[int]
) -> Tensor:
    """Sample the full S x S frame back, then crop to the heightmap."""
    size = q.shape[-1]
    top, left = pad_offsets(height, width, size)
    grid = reference_grid(indices, num_rotations, size, sign=-1.0)
    maps = F.grid_sample(q, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    return maps[:, 0, top : top + height, left : left + width]


def random_inputs(height: int, width: int, seed: int) -> tuple[Tensor, Tensor]:
    generator = torch.Generator().manual_seed(seed)
    color = torch.randn(4, height, width, generator=generator)
    color[3] = (color[3] > 0).float()
    return color, torch.randn(1, height, width, generator=generator)


CASES = [(224, 224, 320, 16), (44, 44, 64, 16), (30, 41, 64, 8), (17, 17, 32, 6)]


@pytest.mark.parametrize(("height", "width", "size", "num_rotations"), CASES)
@pytest.mark.parametrize("subset", [None, [3], [5, 1, 2]])
def test_rotate_inputs_equals_the_reference_bitwise(
    height: int, width: int, size: int, num_rotations: int, subset: list[int] | None
) -> None:
    color, depth = random_inputs(height, width, seed=height + num_rotations)
    indices = list(range(num_rotations)) if subset is None else subset
    expected_color, expected_depth = reference_rotate(
        color, depth, num_rotations=num_rotations, size=size, indices=indices
    )
    for _ in range(2):  # the second call reads the cached grid
        got = rotate_inputs(color, depth, num_rotations=num_rotations, padded_size=size, rotations=subset)
        assert torch.equal(got.color, expected_color)
        assert torch.equal(got.depth, expected_depth)


@pytest.mark.parametrize(("height", "width", "size", "num_rotations"), CASES)
@pytest.mark.parametrize("subset", [None, [3], [5, 1, 2]])
def test_unrotate_maps_equals_the_reference_bitwise(
    height: int, width: int, size: int, num_rotations: int, subset: list[int] | None
) -> None:
    indices = list(range(num_rotations)) if subset is None else subset
    generator = torch.Generator().manual_seed(size + len(indices))
    q = torch.randn(len(indices), 1, size, size, generator=generator)
    expected = reference_unrotate(q, height=height, width=width, num_rotations=num_rotations, indices=indices)
    for _ in range(2):
        got = unrotate_maps(q, height=height, width=width, rotations=subset, num_rotations=num_rotations)
        assert got.shape == (len(indices), height, width)
        assert got.is_contiguous()
        assert torch.equal(got, expected)


def test_a_grid_cached_in_inference_mode_serves_autograd() -> None:
    # A predictor may build the cached grid first (inference mode); a learner's backward pass through
    # the same rotation must still work.
    color, depth = random_inputs(20, 20, seed=7)
    with torch.inference_mode():
        rotate_inputs(color, depth, num_rotations=5, padded_size=32)
    leaf = color.clone().requires_grad_(True)
    rotated = rotate_inputs(leaf, depth, num_rotations=5, padded_size=32)
    rotated.color.sum().backward()
    assert leaf.grad is not None and torch.isfinite(leaf.grad).all()
