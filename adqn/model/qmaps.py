"""Q maps: the network's outputs turned back onto the heightmap grid, for torch and ONNX alike.

One forward pass (:func:`compute_q_maps`): heightmaps -> :func:`adqn.model.inputs.network_inputs` -> any
network callable (a torch module, an onnxruntime session) -> :func:`to_q_maps`. The predictor and the
learner both run it, so training's bootstrap values and service's rankings read the same maps.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from torch import Tensor

from adqn.model.config import Rotate
from adqn.model.inputs import network_inputs
from adqn.model.rotation import unrotate_maps
from adqn.perception.heightmap import Heightmaps

# A network's forward on a rotated batch: (color [R, 4, S, S], depth [R, 1, S, S]) -> (shift, grasp)
# [R, 1, S, S] each, in the rotated frames.
Forward = Callable[[Tensor, Tensor], tuple[Tensor, Tensor]]


@dataclass(frozen=True)
class QMaps:
    """Unrotated Q maps of every rotation, [R, H, W] float32 on the heightmap grid."""

    shift_q: NDArray[np.float32]
    grasp_q: NDArray[np.float32]


def to_q_maps(shift: Tensor, grasp: Tensor, *, height: int, width: int, num_rotations: int) -> QMaps:
    """Raw network outputs [R, 1, S, S] of all R rotations -> unrotated, cropped float32 Q maps.

    Outputs of a reduced-precision forward (bf16 autocast) are widened to float32 before resampling.
    """

    def back(q: Tensor) -> NDArray[np.float32]:
        maps = unrotate_maps(q.float(), height=height, width=width, num_rotations=num_rotations)
        return np.ascontiguousarray(maps.numpy(), dtype=np.float32)

    return QMaps(shift_q=back(shift), grasp_q=back(grasp))


def input_rotations(rotate: Rotate, num_rotations: int) -> list[int]:
    """The rotation indices a network takes as input: all of them, or only 0 when it rotates features."""
    return [0] if rotate == "features" else list(range(num_rotations))


def compute_q_maps(
    forward: Forward,
    heightmaps: Heightmaps,
    *,
    num_rotations: int,
    padded_size: int,
    rotate: Rotate = "input",
    channels_last: bool = False,
) -> QMaps:
    """The all-rotation forward pass of one observation, maps rotated back to the heightmap grid.

    Args:
        forward: the network (called once: on the batch of all rotations, or for a network that rotates
            its features, on rotation 0 alone; either way it returns the maps of all rotations).
        heightmaps: the observation.
        num_rotations: rotations per full turn.
        padded_size: the model's square input side.
        rotate: where the network rotates (``ModelConfig.rotate``).
        channels_last: give the network NHWC inputs.
    """
    inputs = network_inputs(
        heightmaps,
        num_rotations=num_rotations,
        padded_size=padded_size,
        rotations=input_rotations(rotate, num_rotations),
        channels_last=channels_last,
    )
    shift, grasp = forward(inputs.color, inputs.depth)
    rows, cols = heightmaps.depth.shape
    return to_q_maps(shift, grasp, height=rows, width=cols, num_rotations=num_rotations)
