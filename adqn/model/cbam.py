"""CBAM, the convolutional block attention module (Woo et al., ECCV 2018).

Channel attention re-weights feature channels from globally pooled descriptors; spatial attention then
re-weights positions from channel-pooled maps. The two are applied in that order.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor, nn


class ChannelAttention(nn.Module):
    """Average- and max-pooled descriptors through one shared MLP, summed, then a sigmoid.

    Args:
        channels: feature channels C.
        reduction: the MLP's reduction ratio r (hidden width max(C // r, 1)).
    """

    def __init__(self, channels: int, reduction: int = 16) -> None:
        super().__init__()
        hidden = max(channels // reduction, 1)
        # 1x1 convolutions are the shared MLP applied to [B, C, 1, 1] descriptors.
        self.mlp = nn.Sequential(
            nn.Conv2d(channels, hidden, kernel_size=1, bias=False),
            nn.ReLU(inplace=True),
            nn.Conv2d(hidden, channels, kernel_size=1, bias=False),
        )

    def weights(self, x: Tensor) -> Tensor:
        """Channel attention of ``x`` [B, C, H, W]: [B, C, 1, 1], values in [0, 1]."""
        avg = torch.mean(x, dim=(2, 3), keepdim=True)
        peak = torch.amax(x, dim=(2, 3), keepdim=True)
        return torch.sigmoid(self.mlp(avg) + self.mlp(peak))

    def forward(self, x: Tensor) -> Tensor:
        return x * self.weights(x)


class SpatialAttention(nn.Module):
    """Channel-wise average and max maps, concatenated, through a k x k convolution and a sigmoid.

    Args:
        kernel_size: the convolution's size (7 in CBAM).
    """

    def __init__(self, kernel_size: int = 7) -> None:
        super().__init__()
        self.conv = nn.Conv2d(2, 1, kernel_size=kernel_size, padding=kernel_size // 2, bias=False)
        self.norm = nn.BatchNorm2d(1)

    def weights(self, x: Tensor) -> Tensor:
        """Spatial attention of ``x`` [B, C, H, W]: [B, 1, H, W], values in [0, 1]."""
        avg = torch.mean(x, dim=1, keepdim=True)
        peak = torch.amax(x, dim=1, keepdim=True)
        return torch.sigmoid(self.norm(self.conv(torch.cat([avg, peak], dim=1))))

    def forward(self, x: Tensor) -> Tensor:
        return x * self.weights(x)


class CBAMOutput(NamedTuple):
    """Refined features and the attention that produced them."""

    features: Tensor
    channel: Tensor
    spatial: Tensor


class CBAM(nn.Module):
    """Channel attention followed by spatial attention.

    Args:
        channels: feature channels C.
        reduction: channel-attention reduction ratio.
        kernel_size: spatial-attention kernel size.
    """

    def __init__(self, channels: int, reduction: int = 16, kernel_size: int = 7) -> None:
        super().__init__()
        self.channel = ChannelAttention(channels, reduction)
        self.spatial = SpatialAttention(kernel_size)

    def forward(self, x: Tensor) -> Tensor:
        return self.forward_with_attention(x).features

    def forward_with_attention(self, x: Tensor) -> CBAMOutput:
        """Refined features with the channel [B, C, 1, 1] and spatial [B, 1, H, W] attention weights."""
        channel = self.channel.weights(x)
        refined = x * channel
        spatial = self.spatial.weights(refined)
        return CBAMOutput(features=refined * spatial, channel=channel, spatial=spatial)
