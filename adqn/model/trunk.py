"""CBAM-ResNet trunks that stop at stride 16.

A standard ResNet stem (7x7 stride-2 convolution, 3x3 stride-2 max pooling), then four residual stages
with strides 1, 2, 2 and 1; the last stage dilates its 3x3 convolutions by 2 instead of striding, so a
224 input gives 14 x 14 features with a ResNet's receptive field. With attention on, every residual
block applies CBAM to its residual branch before the identity is added (CBAM-ResNet).
"""

from __future__ import annotations

from torch import Tensor, nn

from adqn.model.cbam import CBAM

# Residual blocks per stage for each depth (He et al. 2016).
STAGE_BLOCKS: dict[int, tuple[int, int, int, int]] = {18: (2, 2, 2, 2), 34: (3, 4, 6, 3), 50: (3, 4, 6, 3)}


def _conv_bn(
    in_channels: int, out_channels: int, *, kernel_size: int, stride: int = 1, dilation: int = 1
) -> nn.Sequential:
    padding = dilation * (kernel_size // 2)
    conv = nn.Conv2d(
        in_channels, out_channels, kernel_size, stride=stride, padding=padding, dilation=dilation, bias=False
    )
    return nn.Sequential(conv, nn.BatchNorm2d(out_channels))


class ResidualBlock(nn.Module):
    """A basic (two 3x3) or bottleneck (1x1, 3x3, 1x1) residual block with optional CBAM.

    Args:
        in_channels: input channels.
        out_channels: output channels (for a bottleneck, 4x its inner width).
        bottleneck: bottleneck instead of basic block.
        stride: stride of the block's 3x3 convolution.
        dilation: dilation of the 3x3 convolutions.
        attention: apply CBAM to the residual branch.
        reduction: CBAM channel-attention reduction ratio.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        *,
        bottleneck: bool,
        stride: int = 1,
        dilation: int = 1,
        attention: bool = True,
        reduction: int = 16,
    ) -> None:
        super().__init__()
        relu = nn.ReLU(inplace=True)
        branch: list[nn.Module]
        if bottleneck:
            inner = out_channels // 4
            branch = [
                _conv_bn(in_channels, inner, kernel_size=1),
                relu,
                _conv_bn(inner, inner, kernel_size=3, stride=stride, dilation=dilation),
                relu,
                _conv_bn(inner, out_channels, kernel_size=1),
            ]
        else:
            branch = [
                _conv_bn(in_channels, out_channels, kernel_size=3, stride=stride, dilation=dilation),
                relu,
                _conv_bn(out_channels, out_channels, kernel_size=3, dilation=dilation),
            ]
        self.branch = nn.Sequential(*branch)
        self.attention: nn.Module = CBAM(out_channels, reduction) if attention else nn.Identity()
        self.shortcut: nn.Module = (
            _conv_bn(in_channels, out_channels, kernel_size=1, stride=stride)
            if stride != 1 or in_channels != out_channels
            else nn.Identity()
        )
        self.relu = nn.ReLU(inplace=True)

    def forward(self, x: Tensor) -> Tensor:
        return self.relu(self.attention(self.branch(x)) + self.shortcut(x))


class ResNetTrunk(nn.Module):
    """Feature extractor: [B, in_channels, S, S] -> [B, out_channels, S / 16, S / 16].

    Args:
        in_channels: input channels (4 for colour + valid mask, 1 for depth).
        depth: 18, 34 or 50.
        width: channels of the first stage (64 in a standard ResNet); stages 2 and 3 double it
            (and a bottleneck stage outputs 4x its width).
        out_channels: channels of the last stage.
        attention: CBAM in every residual block.
        reduction: CBAM channel-attention reduction ratio.

    Raises:
        ValueError: for an unsupported depth.
    """

    def __init__(
        self,
        in_channels: int,
        *,
        depth: int,
        width: int,
        out_channels: int,
        attention: bool = True,
        reduction: int = 16,
    ) -> None:
        super().__init__()
        if depth not in STAGE_BLOCKS:
            raise ValueError(f"ResNet depth must be one of {sorted(STAGE_BLOCKS)}, got {depth}")
        bottleneck = depth == 50
        expansion = 4 if bottleneck else 1
        self.stem = nn.Sequential(
            _conv_bn(in_channels, width, kernel_size=7, stride=2),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(kernel_size=3, stride=2, padding=1),
        )
        stage_channels = (width * expansion, 2 * width * expansion, 4 * width * expansion, out_channels)
        stage_strides = (1, 2, 2, 1)
        stage_dilations = (1, 1, 1, 2)
        stages: list[nn.Module] = []
        channels = width
        for blocks, out, stride, dilation in zip(
            STAGE_BLOCKS[depth], stage_channels, stage_strides, stage_dilations, strict=True
        ):
            layers: list[nn.Module] = []
            for index in range(blocks):
                layers.append(
                    ResidualBlock(
                        channels,
                        out,
                        bottleneck=bottleneck,
                        stride=stride if index == 0 else 1,
                        dilation=dilation,
                        attention=attention,
                        reduction=reduction,
                    )
                )
                channels = out
            stages.append(nn.Sequential(*layers))
        self.stages = nn.Sequential(*stages)
        self.out_channels = out_channels
        _initialise(self)

    def forward(self, x: Tensor) -> Tensor:
        return self.stages(self.stem(x))


def _initialise(module: nn.Module) -> None:
    for m in module.modules():
        if isinstance(m, nn.Conv2d):
            nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
        elif isinstance(m, nn.BatchNorm2d):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)
