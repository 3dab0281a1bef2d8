"""The one way from heightmaps to the network's inputs: normalised, zero-padded and rotated batches.

The predictor (ONNX and torch), the learner (forward passes and TD updates) and the export all call
:func:`network_inputs`, so a model sees in service exactly what it saw in training.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from adqn.model.rotation import RotatedInputs, rotate_inputs
from adqn.perception.heightmap import Heightmaps


def network_inputs(
    heightmaps: Heightmaps,
    *,
    num_rotations: int,
    padded_size: int,
    rotations: Sequence[int] | None = None,
    channels_last: bool = False,
) -> RotatedInputs:
    """The rotated, padded colour [R, 4, S, S] and depth [R, 1, S, S] batches of one observation.

    Args:
        heightmaps: the observation (a stored one too: build its ``Heightmaps`` on the run's grid).
        num_rotations: rotations per full turn.
        padded_size: S, the model's square input side.
        rotations: the rotation indices to produce (default all, in order).
        channels_last: lay the batches out NHWC (for networks kept in channels_last).

    Returns:
        Dense tensors in the requested memory format.
    """
    color, depth = rotate_inputs(
        torch.from_numpy(heightmaps.color_input()),
        torch.from_numpy(heightmaps.depth_input()),
        num_rotations=num_rotations,
        padded_size=padded_size,
        rotations=rotations,
    )
    layout = torch.channels_last if channels_last else torch.contiguous_format
    return RotatedInputs(
        color=color.contiguous(memory_format=layout), depth=depth.contiguous(memory_format=layout)
    )
