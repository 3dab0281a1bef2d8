"""The `fast` network: trunks once per state, the 16 rotations taken on the fused features.

The paper's network (``ADQNNet`` with ``rotate="input"``) rotates the padded heightmap 16 times and runs
both ResNet trunks on every copy, so a decision costs 16 trunk passes. Here the trunks run once, on the
unrotated heightmap, and each head rotates the fused stride-16 features into every action frame with the
same sampling grids ``rotate_inputs`` uses, then reads them along the action axis (3 x 3 convolutions in
the rotated frame) with the yaw as extra input channels: a feature vector describes its patch in the
workspace frame, so without the yaw a head could not tell a grasp across an edge from one along it.

The outputs are the same as the paper network's: Q maps [R, 1, S, S] in the rotated frames, which
``unrotate_maps`` turns back and ``rotated_pixel`` indexes, so inference, training and export treat
both networks alike except for the input batch (rotation 0 only, see ``network_inputs``).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from adqn.model.config import FEATURE_STRIDE, ModelConfig
from adqn.model.network import ADQNNet
from adqn.model.rotation import rotation_grids

# Yaw channels fed to the heads: cos/sin of the yaw (shift direction) and of twice the yaw (a grasp at yaw
# and yaw + pi closes the same jaws).
YAW_CHANNELS = 4


class RotatedQHead(nn.Module):
    """Reduce the features once, rotate them into each action frame, read them along the action axis.

    Args:
        in_channels: fused feature channels.
        hidden_channels: channels after the 1x1 reduction (rotating fewer channels costs less).
    """

    def __init__(self, in_channels: int, hidden_channels: int) -> None:
        super().__init__()
        self.reduce = nn.Sequential(
            nn.BatchNorm2d(in_channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(in_channels, hidden_channels, kernel_size=1, bias=False),
            nn.BatchNorm2d(hidden_channels),
            nn.ReLU(inplace=True),
        )
        self.read = nn.Sequential(
            nn.Conv2d(hidden_channels + YAW_CHANNELS, hidden_channels, kernel_size=3, padding=1, bias=False),
            nn.BatchNorm2d(hidden_channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(hidden_channels, 1, kernel_size=1, bias=True),
        )
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_in", nonlinearity="relu")
        last = self.read[-1]
        assert isinstance(last, nn.Conv2d) and last.bias is not None
        nn.init.zeros_(last.bias)

    def forward(self, features: Tensor, grids: Tensor, yaw_codes: Tensor, source: Tensor) -> Tensor:
        """Q maps of N (state, rotation) pairs.

        Args:
            features: [B, C, s, s] fused features of B states.
            grids: [N, s, s, 2] the sampling grid of each pair's rotation.
            yaw_codes: [N, 4] each pair's yaw channels.
            source: [N] the state of each pair.

        Returns:
            [N, 1, S, S] Q maps in the rotated frames (S = 16 s).
        """
        reduced = self.reduce(features)[source]
        rotated = F.grid_sample(reduced, grids, mode="bilinear", padding_mode="zeros", align_corners=False)
        size = rotated.shape[-1]
        yaw = yaw_codes[:, :, None, None].expand(-1, -1, size, size)
        q = self.read(torch.cat([rotated, yaw], dim=1))
        return F.interpolate(q, scale_factor=float(FEATURE_STRIDE), mode="bilinear", align_corners=False)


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
