"""The one place that rotates: heightmaps into the network's frame and Q maps back.

Rotation index k has yaw_k = k * 2 pi / num_rotations, measured from base +x towards +y; on the
heightmap (columns +x, rows +y) that is from +col towards +row. ``rotate_inputs`` turns the padded
heightmap by -yaw_k, so the world direction at yaw_k lies along the rotated image's +col axis: the
network always sees the action axis horizontal (a grasp closes along +col, a shift pushes along +col).
``unrotate_maps`` turns Q maps back by +yaw_k and crops them to the heightmap.

Torch-based so training and the ONNX predictor (torch tensors on CPU) share it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor

from adqn.actions import NUM_ROTATIONS

# Channel 3 of the colour input is the valid mask: sampled nearest so it stays 0 or 1.
MASK_CHANNEL = 3


class RotatedInputs(NamedTuple):
    """A batch of rotated network inputs: colour [R, 4, S, S] and depth [R, 1, S, S]."""

    color: Tensor
    depth: Tensor


class RotatedPixel(NamedTuple):
    """A pixel of the rotated, padded S x S frame."""

    row: int
    col: int


def pad_offsets(height: int, width: int, padded_size: int) -> tuple[int, int]:
    """(top, left): where the heightmap's first row and column sit in the padded frame.

    Raises:
        ValueError: if the heightmap does not fit.
    """
    if height > padded_size or width > padded_size:
        raise ValueError(f"a {height} x {width} heightmap does not fit a padded side of {padded_size}")
    return (padded_size - height) // 2, (padded_size - width) // 2


def rotate_inputs(
    color: Tensor,
    depth: Tensor,
    *,
    num_rotations: int,
    padded_size: int,
    rotations: Sequence[int] | None = None,
) -> RotatedInputs:
    """Zero-pad the heightmap inputs to S x S (centred) and rotate them by -yaw_k for each k.

    Args:
        color: [4, H, W] normalised RGB + valid mask.
        depth: [1, H, W] normalised height.
        num_rotations: rotations per full turn.
        padded_size: S.
        rotations: the indices k to produce (default all, in order).

    Returns:
        The rotated batch, one entry per index in ``rotations``. RGB and depth are sampled bilinearly,
        the valid mask nearest (align_corners=False, zeros outside).

    Raises:
        ValueError: on wrong shapes or rotation indices.
    """
    if color.dim() != 3 or color.shape[0] != MASK_CHANNEL + 1:
        raise ValueError(f"colour must be [4, H, W], got {list(color.shape)}")
    if depth.dim() != 3 or depth.shape[0] != 1 or depth.shape[1:] != color.shape[1:]:
        raise ValueError(
            f"depth must be [1, H, W] matching colour {list(color.shape)}, got {list(depth.shape)}"
        )
    indices = _indices(rotations, num_rotations)
    padded = _pad(torch.cat([color, depth], dim=0), padded_size)
    grid = _grid(indices, num_rotations, padded_size, sign=1.0, like=padded)
    # One padded image serves every rotation (expand is a view). RGB and depth share one bilinear pass;
    # the mask, sampled nearest, stays out of it: grid_sample treats channels independently, so this is
    # the same arithmetic as sampling all five and discarding the mask's bilinear copy.
    smooth_channels = [*range(MASK_CHANNEL), MASK_CHANNEL + 1]
    smooth_batch = padded[smooth_channels].unsqueeze(0).expand(len(indices), -1, -1, -1)
    smooth = F.grid_sample(smooth_batch, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    mask_batch = padded[MASK_CHANNEL : MASK_CHANNEL + 1].unsqueeze(0).expand(len(indices), -1, -1, -1)
    mask = F.grid_sample(mask_batch, grid, mode="nearest", padding_mode="zeros", align_corners=False)
    rotated_color = torch.cat([smooth[:, :MASK_CHANNEL], mask], dim=1)
    return RotatedInputs(color=rotated_color, depth=smooth[:, MASK_CHANNEL:])


def rotate_masks(masks: Tensor, rotations: Sequence[int], *, num_rotations: int, padded_size: int) -> Tensor:
    """Boolean heightmap masks carried into the rotated, padded frames, one mask per rotation.

    Sampled nearest on the grid of :func:`rotate_inputs`, so a rotated-frame cell is set where the
    heightmap cell it was sampled from is set (the padding is never set).

    Args:
        masks: [N, H, W] bool, one heightmap mask per entry.
        rotations: N rotation indices, the frame each mask is carried into.
        num_rotations: rotations per full turn.
        padded_size: S.

    Returns:
        [N, S, S] bool.
    """
    if masks.dim() != 3 or masks.shape[0] != len(rotations):
        wanted = f"[N, H, W] with N = {len(rotations)} rotations"
        raise ValueError(f"masks must be {wanted}, got {list(masks.shape)}")
    padded = _pad(masks.to(torch.float32).unsqueeze(1), padded_size)
    grid = _grid(_indices(rotations, num_rotations), num_rotations, padded_size, sign=1.0, like=padded)
    rotated = F.grid_sample(padded, grid, mode="nearest", padding_mode="zeros", align_corners=False)
    return rotated[:, 0] > 0.5


def unrotate_maps(
    q_batch: Tensor,
    *,
    height: int,
    width: int,
    rotations: Sequence[int] | None = None,
    num_rotations: int = NUM_ROTATIONS,
) -> Tensor:
    """Rotate Q maps back by +yaw_k (bilinear) and crop them to the heightmap.

    Args:
        q_batch: [R, 1, S, S] maps in the rotated frames.
        height: heightmap rows H.
        width: heightmap columns W.
        rotations: the index k of each map (default 0 .. R - 1).
        num_rotations: rotations per full turn.

    Returns:
        [R, H, W] maps on the heightmap grid.

    Raises:
        ValueError: on wrong shapes or rotation indices.
    """
    if q_batch.dim() != 4 or q_batch.shape[1] != 1 or q_batch.shape[2] != q_batch.shape[3]:
        raise ValueError(f"Q maps must be [R, 1, S, S], got {list(q_batch.shape)}")
    indices = _indices(rotations if rotations is not None else range(q_batch.shape[0]), num_rotations)
    if len(indices) != q_batch.shape[0]:
        raise ValueError(f"{len(indices)} rotation indices for {q_batch.shape[0]} Q maps")
    size = q_batch.shape[-1]
    top, left = pad_offsets(height, width, size)
    # Sample only the output pixels that survive the crop: grid_sample computes every output pixel from
    # its own grid entry, so this equals sampling the full S x S frame and cropping, at (H W) / S^2 the work.
    grid = _grid(indices, num_rotations, size, sign=-1.0, like=q_batch, crop=(top, left, height, width))
    maps = F.grid_sample(q_batch, grid, mode="bilinear", padding_mode="zeros", align_corners=False)
    return maps[:, 0]


def rotated_pixel(
    row: int,
    col: int,
    rotation: int,
    *,
    height: int,
    width: int,
    padded_size: int,
    num_rotations: int = NUM_ROTATIONS,
) -> RotatedPixel:
    """Where heightmap pixel (row, col) lands in the padded frame rotated for index ``rotation``.

    It is the rotated pixel whose centre, mapped back, lies nearest the heightmap pixel's centre, so a
    loss taken there trains the same cell that ``unrotate_maps`` reads for (row, col).

    Raises:
        ValueError: if the rotation index is out of range, or the pixel falls outside the padded input.
    """
    _indices([rotation], num_rotations)
    top, left = pad_offsets(height, width, padded_size)
    half = padded_size / 2.0
    d_row = row + top + 0.5 - half
    d_col = col + left + 0.5 - half
    yaw = 2.0 * math.pi * rotation / num_rotations
    c, s = math.cos(yaw), math.sin(yaw)
    # The inverse of the sampling map p -> R(yaw) p used by rotate_inputs.
    rotated_col = c * d_col + s * d_row
    rotated_row = -s * d_col + c * d_row
    pixel = RotatedPixel(row=math.floor(rotated_row + half), col=math.floor(rotated_col + half))
    if not (0 <= pixel.row < padded_size and 0 <= pixel.col < padded_size):
        raise ValueError(
            f"heightmap pixel ({row}, {col}) leaves the {padded_size} x {padded_size} input at rotation "
            f"{rotation}: pad the input to at least the heightmap's diagonal (padded_size)"
        )
    return pixel


def _indices(rotations: Sequence[int] | range | None, num_rotations: int) -> list[int]:
    if num_rotations < 1:
        raise ValueError(f"num_rotations must be >= 1, got {num_rotations}")
    indices = list(range(num_rotations)) if rotations is None else [int(k) for k in rotations]
    bad = [k for k in indices if not 0 <= k < num_rotations]
    if bad or not indices:
        raise ValueError(f"rotation indices must be a non-empty set in [0, {num_rotations}), got {indices}")
    return indices


def _pad(x: Tensor, size: int) -> Tensor:
    height, width = x.shape[-2:]
    top, left = pad_offsets(height, width, size)
    return F.pad(x, (left, size - width - left, top, size - height - top))


def _grid(
    indices: list[int],
    num_rotations: int,
    size: int,
    *,
    sign: float,
    like: Tensor,
    crop: tuple[int, int, int, int] | None = None,
) -> Tensor:
    """The sampling grid [len(indices), rows, cols, 2] of the given rotations, from the cache.

    ``crop`` (top, left, rows, cols) keeps only that window of the S x S output frame.
    """
    key = (num_rotations, size, sign, like.dtype, str(like.device))
    full = _full_grid(*key) if crop is None else _cropped_grid(*key, crop)
    if indices == list(range(num_rotations)):
        return full
    return full[indices]


@functools.lru_cache(maxsize=16)
def _cropped_grid(
    num_rotations: int,
    size: int,
    sign: float,
    dtype: torch.dtype,
    device: str,
    crop: tuple[int, int, int, int],
) -> Tensor:
    top, left, rows, cols = crop
    full = _full_grid(num_rotations, size, sign, dtype, device)
    return full[:, top : top + rows, left : left + cols].contiguous()


@functools.lru_cache(maxsize=16)
def _full_grid(num_rotations: int, size: int, sign: float, dtype: torch.dtype, device: str) -> Tensor:
    # Every decision used to rebuild this grid, which cost as much as the sampling itself; it depends
    # only on the key, so it is built once. affine_grid treats batch entries independently, so a subset
    # indexed from the full grid is bitwise the grid built for that subset alone. Built outside inference
    # mode so a grid first made by a predictor can still serve training's autograd graph.
    with torch.inference_mode(False), torch.no_grad():
        # affine_grid maps output (x = col, y = row) to the sampled input point; on a square frame the
        # normalised coordinates share one scale, so a rotation there is a rotation in pixels.
        yaws = torch.arange(num_rotations, dtype=torch.float64) * (2.0 * math.pi / num_rotations)
        c, s = torch.cos(yaws), sign * torch.sin(yaws)
        zeros = torch.zeros_like(c)
        theta = torch.stack([torch.stack([c, -s, zeros], -1), torch.stack([s, c, zeros], -1)], dim=1)
        return F.affine_grid(
            theta.to(dtype=dtype, device=device), [num_rotations, 1, size, size], align_corners=False
        )


def rotation_grids(num_rotations: int, size: int) -> Tensor:
    """The sampling grids [num_rotations, size, size, 2] that ``rotate_inputs`` uses on a size x size frame.

    A network that rotates its feature maps (``adqn.model.network.FeatureRotationNet``) samples them with
    these, on the feature grid, so its action frames are the inputs' frames at a coarser resolution.
    """
    return _full_grid(num_rotations, size, 1.0, torch.float32, "cpu").clone()
