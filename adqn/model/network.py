"""ADQNNet: two CBAM-ResNet trunks (colour, depth), a 1x1 fusion and the ShiftNet and GraspNet heads.

The module only maps an already-rotated batch to Q maps; rotation lives in ``adqn.model.rotation`` and
training logic in ``adqn.rl``.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from adqn.model.config import FEATURE_STRIDE, ModelConfig
from adqn.model.heads import QHead
from adqn.model.trunk import ResNetTrunk

# Tensor names of the exported ONNX graph; the predictor and the model card use these.
INPUT_NAMES = ("color", "depth")
OUTPUT_NAMES = ("shift_q", "grasp_q")
COLOR_CHANNELS = 4
DEPTH_CHANNELS = 1


class ADQNNet(nn.Module):
    """The Attention-DQN network.

    Args:
        config: the architecture.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config

        def trunk(in_channels: int) -> ResNetTrunk:
            return ResNetTrunk(
                in_channels,
                depth=config.trunk_depth,
                width=config.trunk_width,
                out_channels=config.trunk_channels,
                attention=config.attention,
                reduction=config.cbam_reduction,
            )

        self.color_trunk = trunk(COLOR_CHANNELS)
        self.depth_trunk = trunk(DEPTH_CHANNELS)
        self.fuse = nn.Conv2d(2 * config.trunk_channels, config.fused_channels, kernel_size=1, bias=False)
        nn.init.kaiming_normal_(self.fuse.weight, mode="fan_in", nonlinearity="relu")
        self.shift_head = QHead(config.fused_channels, config.head_channels)
        self.grasp_head = QHead(config.fused_channels, config.head_channels)

    def features(self, color: Tensor, depth: Tensor) -> Tensor:
        """Fused features [B, fused_channels, S / 16, S / 16] of a rotated batch."""
        if not (torch.jit.is_tracing() or torch.onnx.is_in_onnx_export()):
            _check_inputs(color, depth)
        fused = torch.cat([self.color_trunk(color), self.depth_trunk(depth)], dim=1)
        return self.fuse(fused)

    def forward(self, color: Tensor, depth: Tensor) -> tuple[Tensor, Tensor]:
        """Q maps of a rotated batch.

        Args:
            color: [B, 4, S, S] normalised RGB + valid mask, B rotations of one state (or a mini-batch).
            depth: [B, 1, S, S] normalised height.

        Returns:
            (shift_q [B, 1, S, S], grasp_q [B, 1, S, S]).
        """
        features = self.features(color, depth)
        return self.shift_head(features), self.grasp_head(features)


def build_network(config: ModelConfig) -> ADQNNet:
    """A randomly initialised network for ``config`` (feature rotation for ``rotate="features"``)."""
    if config.rotate == "features":
        # Imported here: the feature-rotation network subclasses ADQNNet, so its module imports this one.
        from adqn.model.feature_rotation import FeatureRotationNet

        return FeatureRotationNet(config)
    return ADQNNet(config)


def frame_flops(config: ModelConfig) -> int:
    """FLOPs (multiply-add = 2) of one decision: the network over all rotations of one state.

    Counted by torch's FlopCounterMode on the meta device, so no arithmetic runs and weights do not matter.
    """
    from torch.utils.flop_counter import FlopCounterMode

    network = build_network(config).eval().to("meta")
    # A feature-rotation network takes rotation 0 alone and answers every rotation.
    states = 1 if config.rotate == "features" else config.num_rotations
    size = config.input_size
    color = torch.zeros(states, COLOR_CHANNELS, size, size, device="meta")
    depth = torch.zeros(states, DEPTH_CHANNELS, size, size, device="meta")
    counter = FlopCounterMode(display=False)
    with counter, torch.no_grad():
        network(color, depth)
    return int(counter.get_total_flops())


def count_parameters(module: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def _check_inputs(color: Tensor, depth: Tensor) -> None:
    if color.dim() != 4 or color.shape[1] != COLOR_CHANNELS:
        raise ValueError(f"colour input must be [B, {COLOR_CHANNELS}, S, S], got {list(color.shape)}")
    if depth.dim() != 4 or depth.shape[1] != DEPTH_CHANNELS:
        raise ValueError(f"depth input must be [B, {DEPTH_CHANNELS}, S, S], got {list(depth.shape)}")
    if color.shape[0] != depth.shape[0] or color.shape[2:] != depth.shape[2:]:
        raise ValueError(f"colour {list(color.shape)} and depth {list(depth.shape)} inputs disagree")
    if color.shape[2] % FEATURE_STRIDE or color.shape[3] % FEATURE_STRIDE:
        raise ValueError(f"input sides {list(color.shape[2:])} must be multiples of {FEATURE_STRIDE}")
