"""CBAM: attention weights, their shapes, and the order channel -> spatial."""

from __future__ import annotations

import pytest
import torch

from adqn.model import CBAM, ChannelAttention, SpatialAttention

torch.set_num_threads(1)


@pytest.fixture
def features() -> torch.Tensor:
    torch.manual_seed(0)
    return torch.randn(3, 32, 9, 11) * 4.0


def test_channel_attention_shape_range_and_shared_mlp(features: torch.Tensor) -> None:
    attention = ChannelAttention(32, reduction=16).eval()
    weights = attention.weights(features)
    assert weights.shape == (3, 32, 1, 1)
    assert torch.all((weights >= 0) & (weights <= 1))
    # One MLP on both the average- and the max-pooled descriptor, summed before the sigmoid.
    avg = features.mean(dim=(2, 3), keepdim=True)
    peak = features.amax(dim=(2, 3), keepdim=True)
    expected = torch.sigmoid(attention.mlp(avg) + attention.mlp(peak))
    assert torch.allclose(weights, expected)
    assert torch.allclose(attention(features), features * weights)
    hidden = attention.mlp[0]
    assert isinstance(hidden, torch.nn.Conv2d) and hidden.out_channels == 2


def test_spatial_attention_shape_range_and_pooling(features: torch.Tensor) -> None:
    attention = SpatialAttention(kernel_size=7).eval()
    weights = attention.weights(features)
    assert weights.shape == (3, 1, 9, 11)
    assert torch.all((weights >= 0) & (weights <= 1))
    pooled = torch.cat([features.mean(dim=1, keepdim=True), features.amax(dim=1, keepdim=True)], dim=1)
    assert attention.conv.kernel_size == (7, 7)
    expected = torch.sigmoid(attention.norm(attention.conv(pooled)))
    assert torch.allclose(weights, expected)


def test_cbam_applies_channel_then_spatial(features: torch.Tensor) -> None:
    cbam = CBAM(32, reduction=8).eval()
    out = cbam.forward_with_attention(features)
    assert out.channel.shape == (3, 32, 1, 1) and out.spatial.shape == (3, 1, 9, 11)
    for weights in (out.channel, out.spatial):
        assert torch.all((weights >= 0) & (weights <= 1))
    refined = features * cbam.channel.weights(features)
    assert torch.allclose(out.spatial, cbam.spatial.weights(refined))
    assert torch.allclose(out.features, refined * out.spatial)
    assert torch.allclose(cbam(features), out.features)
    # Attention must depend on the input, not be a constant gate.
    assert out.channel.std() > 1e-3 and out.spatial.std() > 1e-3


def test_small_channel_counts_keep_a_hidden_unit() -> None:
    attention = ChannelAttention(4, reduction=16)
    assert attention.weights(torch.randn(1, 4, 3, 3)).shape == (1, 4, 1, 1)
