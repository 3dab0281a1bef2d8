"""ShiftNet and GraspNet: fully convolutional heads that turn fused features into pixel-wise Q maps.

``QHead`` reads features already computed in the action's frame (the paper's network rotates its input).
``RotatedQHead`` rotates features computed once per state into each action frame first, then reads them
along the action axis with the yaw as extra input channels: a feature vector describes its patch in the
workspace frame, so without the yaw a head could not tell a grasp across an edge from one along it.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from adqn.model.config import FEATURE_STRIDE


class QHead(nn.Module):
    """BN-ReLU-conv1x1, BN-ReLU-conv1x1, then bilinear upsampling x16 to the input resolution.

    Args:
        in_channels: fused feature channels (512).
        hidden_channels: width of the hidden 1x1 layer.
    """

    def __init__(self, in_channels: int, hidden_channels: int) -> None:
        super().__init__()
        self.layers = nn.Sequential(
            nn.BatchNorm2d(in_channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(in_channels, hidden_channels, kernel_size=1, bias=False),
            nn.BatchNorm2d(hidden_channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(hidden_channels, 1, kernel_size=1, bias=True),
        )
        init_head(self, self.layers[-1])

    def forward(self, features: Tensor) -> Tensor:
        """[B, C, S / 16, S / 16] features -> [B, 1, S, S] Q map."""
        q = self.layers(features)
        return F.interpolate(q, scale_factor=float(FEATURE_STRIDE), mode="bilinear", align_corners=False)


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
        init_head(self, self.read[-1])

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


def init_head(head: nn.Module, last: nn.Module) -> None:
    """He-normal weights for every convolution of ``head`` (in module order) and a zero bias on ``last``,
    its output layer, so an untrained head starts at Q = 0 plus noise rather than a learnt-looking bias."""
    for m in head.modules():
        if isinstance(m, nn.Conv2d):
            nn.init.kaiming_normal_(m.weight, mode="fan_in", nonlinearity="relu")
    assert isinstance(last, nn.Conv2d) and last.bias is not None
    nn.init.zeros_(last.bias)
