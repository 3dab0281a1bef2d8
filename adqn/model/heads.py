"""ShiftNet and GraspNet: fully convolutional heads that turn fused features into pixel-wise Q maps."""

from __future__ import annotations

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
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_in", nonlinearity="relu")
        last = self.layers[-1]
        assert isinstance(last, nn.Conv2d) and last.bias is not None
        nn.init.zeros_(last.bias)

    def forward(self, features: Tensor) -> Tensor:
        """[B, C, S / 16, S / 16] features -> [B, 1, S, S] Q map."""
        q = self.layers(features)
        return F.interpolate(q, scale_factor=float(FEATURE_STRIDE), mode="bilinear", align_corners=False)
