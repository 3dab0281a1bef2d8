"""The ADQN network: CBAM, ResNet trunks, ShiftNet/GraspNet heads, input rotations and presets."""

from adqn.model.cbam import CBAM, CBAMOutput, ChannelAttention, SpatialAttention
from adqn.model.config import FEATURE_STRIDE, MODEL_PRESETS, ModelConfig, default_padded_size, model_preset
from adqn.model.heads import QHead
from adqn.model.network import INPUT_NAMES, OUTPUT_NAMES, ADQNNet, build_network, count_parameters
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
    "ResNetTrunk",
    "ResidualBlock",
    "RotatedInputs",
    "RotatedPixel",
    "SpatialAttention",
    "build_network",
    "count_parameters",
    "default_padded_size",
    "model_preset",
    "pad_offsets",
    "rotate_inputs",
    "rotated_pixel",
    "unrotate_maps",
]
