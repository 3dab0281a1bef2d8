"""ADQNNet: two CBAM-ResNet trunks (colour, depth), a 1x1 fusion and the ShiftNet and GraspNet heads.

``ADQNNet`` (the paper, ``rotate="input"``) maps an already-rotated batch to Q maps: the padded heightmap
is rotated 16 times (``adqn.model.rotation``) and both trunks run on every copy. ``FeatureRotationNet``
(the ``fast`` preset, ``rotate="features"``) runs the trunks once per state on the unrotated heightmap and
rotates the fused stride-16 features into each action frame with the same sampling grids, about a
twentieth of the work. Both output Q maps [R, 1, S, S] in the rotated frames, which ``unrotate_maps``
turns back and ``rotated_pixel`` indexes, so inference, training and export treat them alike except for
the input batch (rotation 0 alone for feature rotation, see ``adqn.model.qmaps.input_rotations``).
Training logic lives in ``adqn.rl``.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from adqn.model.config import FEATURE_STRIDE, ModelConfig
from adqn.model.heads import QHead, RotatedQHead
from adqn.model.rotation import rotation_grids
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


class FeatureRotationNet(ADQNNet):
    """ADQN with the rotations on the features (``ModelConfig.rotate == "features"``).

    Args:
        config: the architecture.
    """

    grids: Tensor  # [R, s, s, 2] buffer: the sampling grid of each rotation on the feature grid
    yaw_codes: Tensor  # [R, 4] buffer: each rotation's yaw channels

    def __init__(self, config: ModelConfig) -> None:
        super().__init__(config)
        self.shift_head = RotatedQHead(config.fused_channels, config.head_channels)  # type: ignore[assignment]
        self.grasp_head = RotatedQHead(config.fused_channels, config.head_channels)  # type: ignore[assignment]
        # Derived from the config, so not saved: a checkpoint holds weights only.
        self.register_buffer(
            "grids", rotation_grids(config.num_rotations, config.feature_size), persistent=False
        )
        yaws = torch.arange(config.num_rotations, dtype=torch.float32) * (
            2.0 * math.pi / config.num_rotations
        )
        codes = torch.stack([yaws.cos(), yaws.sin(), (2 * yaws).cos(), (2 * yaws).sin()], dim=1)
        self.register_buffer("yaw_codes", codes, persistent=False)
        # Where the heightmap sits in the padded input, in pixels and in feature cells.
        self.border = (config.input_size - config.heightmap_size) // 2
        self.feature_border = self.border // FEATURE_STRIDE

    def features(self, color: Tensor, depth: Tensor) -> Tensor:
        """Fused features [B, fused_channels, S / 16, S / 16] of B unrotated, padded states.

        The trunks see only the heightmap (the padding holds nothing); their features are padded back
        with zeros to the padded frame, which the rotation grids expect.
        """
        inner = slice(self.border, self.border + self.config.heightmap_size)
        fused = super().features(color[:, :, inner, inner], depth[:, :, inner, inner])
        pad = self.feature_border
        return F.pad(fused, (pad, pad, pad, pad))

    def forward(self, color: Tensor, depth: Tensor) -> tuple[Tensor, Tensor]:
        """Q maps of every rotation of each state.

        Args:
            color: [B, 4, S, S] unrotated (rotation 0) colour inputs of B states.
            depth: [B, 1, S, S] their depth inputs.

        Returns:
            (shift_q, grasp_q), each [B R, 1, S, S]: state-major, rotation k of state b at row b R + k.
        """
        states = color.shape[0]
        rotations = self.config.num_rotations
        source = torch.arange(states).repeat_interleave(rotations)
        rotation = torch.arange(rotations).repeat(states)
        return self.q_at(color, depth, source=source, rotation=rotation)

    def q_at(
        self, color: Tensor, depth: Tensor, *, source: Tensor, rotation: Tensor
    ) -> tuple[Tensor, Tensor]:
        """Q maps [N, 1, S, S] of N (state, rotation) pairs: what a TD update needs of a mini-batch.

        Args:
            color: [B, 4, S, S] unrotated inputs of B states.
            depth: [B, 1, S, S].
            source: [N] state index of each pair.
            rotation: [N] rotation index of each pair.
        """
        features = self.features(color, depth)
        grids = self.grids[rotation]
        codes = self.yaw_codes[rotation]
        return (
            self.shift_head(features, grids, codes, source),
            self.grasp_head(features, grids, codes, source),
        )


def build_network(config: ModelConfig) -> ADQNNet:
    """A randomly initialised network for ``config`` (feature rotation for ``rotate="features"``)."""
    return FeatureRotationNet(config) if config.rotate == "features" else ADQNNet(config)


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
