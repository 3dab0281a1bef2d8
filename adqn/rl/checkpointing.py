"""Checkpointing: the run directory's config, its atomic checkpoints and model snapshots, and resuming.

A checkpoint holds the model (what ``adqn eval`` and ``adqn export`` read) plus everything needed to resume:
the learner, the counters, the reward model's running expectation, the rolling grasp record and the RNG
states. File reading and writing is :mod:`adqn.model.checkpoint`'s.
"""

from __future__ import annotations

import json
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from adqn.model.checkpoint import CHECKPOINT_NAME, load_checkpoint, save_checkpoint
from adqn.rl.config import TrainConfig
from adqn.rl.curve import plot_training_curves

# Config fields that say how the networks compute, not what they learn (see RunCheckpoints.prepare).
COMPUTE_FIELDS = ("precision", "channels_last")


def snapshot_name(actions: int) -> str:
    """File name of the model snapshot kept after ``actions`` actions."""
    return f"actions-{actions:06d}.pt"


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


class RunCheckpoints:
    """The files of one run directory: config.json, checkpoints/latest.pt, snapshots and the curve."""

    def __init__(self, config: TrainConfig, run_dir: Path) -> None:
        self.config = config
        self.run_dir = run_dir
        self.log_path = run_dir / "log.jsonl"
        self.path = run_dir / "checkpoints" / CHECKPOINT_NAME

    def prepare(self, resume: bool) -> None:
        """Create the run directory with its config, or check a resumed run's config against this one.

        Raises:
            FileNotFoundError: resuming a folder that holds no run.
            FileExistsError: starting a run where one already is.
            ValueError: resuming with a config that changes what is learned.
        """
        config_path = self.run_dir / "config.json"
        if resume:
            if not config_path.exists():
                raise FileNotFoundError(f"{self.run_dir} is not a training run (no config.json) to resume")
            # A field added since the run began reads as its default, so older runs still resume.
            saved = TrainConfig.model_validate(json.loads(config_path.read_text())).model_dump(mode="json")
            current = self.config.model_dump(mode="json")
            # How the networks compute may change between sessions (another machine, or "auto" for a run
            # saved with the old bf16 default): it changes rounding, not what is learned.
            changed = sorted(k for k in current if saved.get(k) != current[k] and k not in COMPUTE_FIELDS)
            if changed:
                raise ValueError(f"cannot resume {self.run_dir}: its config differs in {changed}")
            if saved != current:
                config_path.write_text(json.dumps(current, indent=2))
            return
        if self.path.exists() or self.log_path.exists():
            raise FileExistsError(
                f"{self.run_dir} already holds a run; pass --resume to continue it or choose another --out"
            )
        self.run_dir.mkdir(parents=True, exist_ok=True)
        config_path.write_text(json.dumps(self.config.model_dump(mode="json"), indent=2))

    def save(self, model: dict[str, Any], resume_state: dict[str, Any], *, actions: int) -> None:
        """Write the checkpoint (``model`` and ``resume_state``), a snapshot when due, then the curve.

        Every ``snapshot_every`` actions the model alone is also kept as checkpoints/actions-N.pt, which
        ``adqn eval`` and ``adqn export`` read like any checkpoint: the run's learning, measured on held-out
        scenes.
        """
        every = self.config.snapshot_every
        if every and actions % every == 0:
            save_checkpoint(self.path.parent / snapshot_name(actions), model)
        save_checkpoint(self.path, {**model, **resume_state})
        plot_training_curves({self.config.method: self.log_path}, self.run_dir / "curve.png")

    def load(self) -> dict[str, Any]:
        """The latest checkpoint's contents."""
        return load_checkpoint(self.path)
