"""The ADQN network: CBAM, ResNet trunks, ShiftNet/GraspNet heads, inputs, rotations, Q maps and presets.

Names are imported on first use (PEP 562), so that ``adqn.model.config``, which the command line reads to
check a training config, does not pull in torch through this package.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from adqn.model.cbam import CBAM, CBAMOutput, ChannelAttention, SpatialAttention
    from adqn.model.config import (
        FEATURE_STRIDE,
        MODEL_PRESETS,
        ModelConfig,
        default_padded_size,
        model_preset,
    )
    from adqn.model.heads import QHead
    from adqn.model.inputs import network_inputs
    from adqn.model.network import INPUT_NAMES, OUTPUT_NAMES, ADQNNet, build_network, count_parameters
    from adqn.model.qmaps import QMaps, compute_q_maps, to_q_maps
    from adqn.model.rotation import (
        RotatedInputs,
        RotatedPixel,
        pad_offsets,
        rotate_inputs,
        rotated_pixel,
        unrotate_maps,
    )
    from adqn.model.trunk import ResidualBlock, ResNetTrunk

__all__ = [
    "CBAM",
    "FEATURE_STRIDE",
    "INPUT_NAMES",
    "MODEL_PRESETS",
    "OUTPUT_NAMES",
    "ADQNNet",
    "CBAMOutput",
    "ChannelAttention",
    "ModelConfig",
    "QHead",
    "QMaps",
    "ResNetTrunk",
    "ResidualBlock",
    "RotatedInputs",
    "RotatedPixel",
    "SpatialAttention",
    "build_network",
    "compute_q_maps",
    "count_parameters",
    "default_padded_size",
    "model_preset",
    "network_inputs",
    "pad_offsets",
    "rotate_inputs",
    "rotated_pixel",
    "to_q_maps",
    "unrotate_maps",
]

_MODULES = {
    "adqn.model.cbam": ("CBAM", "CBAMOutput", "ChannelAttention", "SpatialAttention"),
    "adqn.model.config": (
        "FEATURE_STRIDE",
        "MODEL_PRESETS",
        "ModelConfig",
        "default_padded_size",
        "model_preset",
    ),
    "adqn.model.heads": ("QHead",),
    "adqn.model.inputs": ("network_inputs",),
    "adqn.model.qmaps": ("QMaps", "compute_q_maps", "to_q_maps"),
    "adqn.model.network": ("INPUT_NAMES", "OUTPUT_NAMES", "ADQNNet", "build_network", "count_parameters"),
    "adqn.model.rotation": (
        "RotatedInputs",
        "RotatedPixel",
        "pad_offsets",
        "rotate_inputs",
        "rotated_pixel",
        "unrotate_maps",
    ),
    "adqn.model.trunk": ("ResidualBlock", "ResNetTrunk"),
}
_WHERE = {name: module for module, names in _MODULES.items() for name in names}


def __getattr__(name: str) -> Any:
    """Import ``name`` from its module on first access."""
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_WHERE[name]), name)
    globals()[name] = value
    return value
