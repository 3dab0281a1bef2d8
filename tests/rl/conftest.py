"""Small training configurations that run in seconds on 2 CPU cores."""

from __future__ import annotations

from typing import Any

from adqn.model.config import ModelConfig

# 64 x 64 heightmaps of the default 0.448 m workspace (7 mm pixels), a narrow network.
TINY_MODEL = ModelConfig(
    trunk_depth=18, trunk_width=8, trunk_channels=16, fused_channels=32, head_channels=8, heightmap_size=64
)


def tiny_overrides(**extra: Any) -> dict[str, Any]:
    """Config overrides for a tiny, fast training run."""
    values: dict[str, Any] = {
        "model": TINY_MODEL.model_dump(),
        "heightmap": {"resolution": 0.007},
        "batch_size": 2,
        "min_replay": 2,
        "replay_capacity": 200,
        "checkpoint_every": 10,
        "precision": "fp32",
        "channels_last": False,
        "episode": {"objects": 3, "max_actions": 10},
    }
    values.update(extra)
    return values


# Relative error of one forward pass at each precision, as a share of the Q values' scale: in fp32 the same
# input alone or in a batch of 16 gives values about 1e-6 apart (1e-5 leaves room for other CPUs' kernels);
# bf16 keeps 8 significant bits.
FORWARD_RELATIVE_ERROR = {"fp32": 1e-5, "bf16": 2.0**-8}
# The replay keeps depth as float16 (11 significant bits): a value recomputed from a stored observation
# saw every depth rounded by up to 2^-11 of itself, which moves the outputs by about that share of their
# scale (the run computed its values from the float32 image).
STORED_DEPTH_RELATIVE_ERROR = 2.0**-11


def q_tolerance(precision: str, scale: float, *, stored_depth: bool = False) -> float:
    """How far two computations of one Q value may differ, for Q maps of magnitude up to ``scale``.

    Args:
        precision: the resolved precision that computed both ("fp32" or "bf16").
        scale: the largest |Q| of the maps involved.
        stored_depth: one side was recomputed from the replay's float16 copy of the depth image.
    """
    relative = FORWARD_RELATIVE_ERROR[precision] + (STORED_DEPTH_RELATIVE_ERROR if stored_depth else 0.0)
    return 2 * relative * scale  # both sides carry the error
