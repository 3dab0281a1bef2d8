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
