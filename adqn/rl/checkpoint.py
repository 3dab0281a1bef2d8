"""Atomic checkpoints of a training run: everything needed to resume where it stopped."""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

CHECKPOINT_NAME = "latest.pt"


def save_checkpoint(path: Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` to ``path`` atomically (a killed process never leaves half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint`.

    Raises:
        FileNotFoundError: with a hint when the run has no checkpoint yet.
    """
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}: the run has not reached its first checkpoint")
    payload: dict[str, Any] = torch.load(path, map_location="cpu", weights_only=False)
    return payload


def rng_state(np_rng: np.random.Generator) -> dict[str, Any]:
    """The states of every random generator training uses."""
    return {
        "numpy": np_rng.bit_generator.state,
        "python": random.getstate(),
        "torch": torch.get_rng_state(),
    }


def restore_rng_state(state: dict[str, Any], np_rng: np.random.Generator) -> None:
    """Restore what :func:`rng_state` captured."""
    np_rng.bit_generator.state = state["numpy"]
    random.setstate(state["python"])
    torch.set_rng_state(state["torch"])
