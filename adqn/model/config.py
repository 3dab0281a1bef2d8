"""Network configuration and the two presets (``cpu`` and ``paper``)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from adqn.actions import NUM_ROTATIONS
from adqn.perception.grid import HeightmapSpec

# Where the 16 rotations happen: on the input heightmap (the paper) or on the fused features.
Rotate = Literal["input", "features"]

# The trunks stop at stride 16, so every input side must be a multiple of it.
FEATURE_STRIDE = 16


def default_padded_size(heightmap_size: int) -> int:
    """Side that holds a square heightmap at any rotation: the grid's own rule (224 -> 320)."""
    side = float(heightmap_size)
    return HeightmapSpec(x_min=0.0, x_max=side, y_min=0.0, y_max=side, resolution=1.0).padded_size


class ModelConfig(BaseModel):
    """Architecture of an ADQN network. Every number here is configuration; none is hard-wired.

    Attributes:
        trunk_depth: ResNet depth of each trunk (18 and 34 use basic blocks, 50 bottlenecks).
        attention: CBAM in every residual block (False gives the plain-ResNet baseline).
        trunk_width: channels of the first residual stage (64 in a standard ResNet).
        trunk_channels: channels each trunk (colour, depth) outputs at stride 16, before fusion.
        fused_channels: channels after the 1x1 fusion of the two trunks (512 in the paper).
        head_channels: hidden channels of the ShiftNet and GraspNet heads.
        cbam_reduction: reduction ratio r of CBAM's channel-attention MLP.
        num_rotations: rotations of the input per state (yaw step 360 / num_rotations degrees).
        heightmap_size: side of the square heightmap (pixels).
        padded_size: side of the padded, rotated network input; defaults to the heightmap's diagonal
            rounded up to 32. A smaller value (down to heightmap_size) is allowed and cheaper, but then
            the heightmap's corners leave the frame at oblique rotations.
        rotate: where the 16 rotations happen. "input" (the paper): the padded heightmap is rotated and
            both trunks run once per rotation. "features": the trunks run once per state on the
            unrotated heightmap and the heads rotate the fused features into each action frame
            (adqn.model.network.FeatureRotationNet), about a twentieth of the work per frame.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    trunk_depth: Literal[18, 34, 50] = 18
    attention: bool = True
    trunk_width: int = Field(64, ge=4)
    trunk_channels: int = Field(256, ge=4)
    fused_channels: int = Field(512, ge=1)
    head_channels: int = Field(64, ge=1)
    cbam_reduction: int = Field(16, ge=1)
    num_rotations: int = Field(NUM_ROTATIONS, ge=1)
    heightmap_size: int = Field(224, ge=1)
    padded_size: int | None = None
    rotate: Rotate = "input"

    @model_validator(mode="after")
    def _consistent(self) -> ModelConfig:
        if self.padded_size is None:
            object.__setattr__(self, "padded_size", default_padded_size(self.heightmap_size))
        if self.input_size < self.heightmap_size or self.input_size % FEATURE_STRIDE:
            raise ValueError(
                f"padded_size ({self.input_size}) must be >= heightmap_size ({self.heightmap_size}) "
                f"and a multiple of {FEATURE_STRIDE}"
            )
        if self.trunk_depth == 50 and self.trunk_channels % 4:
            raise ValueError(
                f"ResNet-50 bottlenecks expand 4x: trunk_channels ({self.trunk_channels}) must divide by 4"
            )
        if self.rotate == "features":
            self._check_feature_grid()
        return self

    def _check_feature_grid(self) -> None:
        """Feature rotation crops the heightmap out of the padded input and pads its features back: both
        borders must fall on the trunks' stride-16 grid."""
        margin = self.input_size - self.heightmap_size
        if self.heightmap_size % FEATURE_STRIDE or margin % (2 * FEATURE_STRIDE):
            raise ValueError(
                f"rotate='features' needs heightmap_size ({self.heightmap_size}) to be a multiple of "
                f"{FEATURE_STRIDE} and padded_size - heightmap_size ({margin}) a multiple of "
                f"{2 * FEATURE_STRIDE}"
            )

    @property
    def input_size(self) -> int:
        """The padded input side S (always set after validation)."""
        assert self.padded_size is not None
        return self.padded_size

    @property
    def feature_size(self) -> int:
        """Side of the fused feature map for a padded input."""
        return self.input_size // FEATURE_STRIDE


MODEL_PRESETS: dict[str, ModelConfig] = {
    # Sized for 2 CPU cores: CBAM-ResNet-18 trunks of half width (32 channels in the first stage), two
    # 256-channel streams fused to the paper's 512 (x 14 x 14 for an unpadded 224 input; 20 x 20 for the
    # 320 input padded to the diagonal, which keeps the workspace corners in view at every rotation).
    # Measured: benchmarks/train_speed.py.
    "cpu": ModelConfig(trunk_depth=18, trunk_width=32, trunk_channels=256, fused_channels=512),
    # The paper: CBAM-ResNet-50 trunks (2048 channels each at stride 16) fused to 512 x 14 x 14.
    # The cpu preset's trunks, run once per state instead of once per rotation: the heads rotate the fused
    # features into each of the 16 action frames (adqn.model.network.FeatureRotationNet). Measured:
    # benchmarks/serve_latency.py (FLOPs per frame and latency beside the cpu preset).
    "fast": ModelConfig(
        trunk_depth=18, trunk_width=32, trunk_channels=256, fused_channels=512, rotate="features"
    ),
    "paper": ModelConfig(trunk_depth=50, trunk_width=64, trunk_channels=2048, fused_channels=512),
}


def model_preset(name: str) -> ModelConfig:
    """A named preset.

    Raises:
        KeyError: naming the known presets, if ``name`` is not one.
    """
    if name not in MODEL_PRESETS:
        raise KeyError(f"unknown model preset {name!r}; choose one of {sorted(MODEL_PRESETS)}")
    return MODEL_PRESETS[name]
