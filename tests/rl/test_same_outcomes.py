"""A tiny, seeded training run gives pinned rewards, bootstrap values and losses.

The values were recorded before the trainer was split into collection, updates, checkpointing and
statistics, and the forward pass shared with the predictor: a refactor that changes what training does
(the RNG's order, the inputs the network sees, how Q maps are read back) moves them. The scripted
environment below keeps the simulator out, so only the learning code is pinned.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from adqn.actions import Action, Primitive
from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from adqn.rl.config import make_train_config
from adqn.rl.replay import ReplayBuffer
from adqn.rl.trainer import Trainer
from hardware.plans import Phase
from tests.rl.conftest import tiny_overrides

REWARDS = [0.0, 0.0, -0.5, 0.5, 0.5, -0.5]
LOSSES = [None, None, 0.341753214597702, 0.0027790521271526814, 0.29957425594329834, 0.11336725950241089]
NEXT_MAX_Q = [0.8146549463272095, 1.1153075695037842, 0.685939371585846, 0.6502608060836792]
CHOSEN = {"primitive": [0, 1, 0, 0, 0, 0], "rotation": [4, 0, 4, 8, 5, 5], "row": [56, 22, 55, 40, 14, 15]}
# Each head's best Q over the cells the policy may choose, as log.jsonl records them per action.
BEST_SHIFT_Q = [0.9834840893745422, 0.8146549463272095, 1.1153075695037842, 0.685939371585846]
BEST_GRASP_Q = [-0.016181768849492073, -0.02076025865972042, -0.030102433636784554, 0.03268248215317726]
# With double_q (the target net's Q at the online net's best allowed action), recorded the same way.
DOUBLE_NEXT_MAX_Q = [0.8146549463272095, 1.1153075695037842, 0.5925131440162659, 0.4354904592037201]
DOUBLE_LOSSES = [None, None, 0.341753214597702, 0.00517447991296649, 0.3053378760814667, 0.0989137664437294]
# Other CPUs' kernels may sum in another order; on the recording machine the values are bitwise equal.
RELATIVE = 1e-4


@dataclass(frozen=True)
class _Outcome:
    success: bool
    scene_changed: bool
    dx: float | None
    objects_left: int
    objects_lost: int = 0
    sim_time: float = 0.1
    phases: tuple[Phase, ...] = ()


class ScriptedEnv:
    """Random boxes drawn from the reset's seed; every third action succeeds."""

    def __init__(self, spec: HeightmapSpec) -> None:
        self.spec = spec
        self.left = 0
        self.actions = 0
        self.rng = np.random.default_rng(0)

    def reset(self, *, kind: str, objects: int, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.left = objects

    def observe(self) -> Heightmaps:
        h, w = self.spec.shape
        depth = np.zeros((h, w), np.float32)
        for _ in range(self.left):
            r, c = self.rng.integers(4, h - 12, size=2)
            depth[r : r + 8, c : c + 8] = self.rng.uniform(0.02, 0.08)
        color = self.rng.integers(0, 255, size=(h, w, 3), dtype=np.uint8)
        return Heightmaps(color=color, valid=np.ones((h, w), bool), depth=depth, spec=self.spec)

    def step(self, action: Action) -> _Outcome:
        self.actions += 1
        success = self.actions % 3 == 0
        if success and action.primitive is Primitive.GRASP:
            self.left -= 1
        n = self.actions
        return _Outcome(success=success, scene_changed=n % 2 == 0, dx=0.01 * (n % 4), objects_left=self.left)

    @property
    def objects_left(self) -> int:
        return self.left


def test_a_seeded_tiny_run_gives_the_pinned_values(tmp_path: Path) -> None:
    config = make_train_config("cpu", "adqn", **tiny_overrides(seed=7))
    trainer = Trainer(config, tmp_path / "run", ScriptedEnv(config.heightmap))
    trainer.run(6, progress=False)
    log = [json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert [r["reward"] for r in log] == REWARDS
    losses = [r["loss"] for r in log]
    assert losses[:2] == LOSSES[:2]
    assert losses[2:] == pytest.approx(LOSSES[2:], rel=RELATIVE)
    assert [r["best_shift_q"] for r in log][:4] == pytest.approx(BEST_SHIFT_Q, rel=RELATIVE)
    assert [r["best_grasp_q"] for r in log][:4] == pytest.approx(BEST_GRASP_Q, rel=RELATIVE)
    records = ReplayBuffer(tmp_path / "run" / "replay", config.replay_capacity).records()
    for field, values in CHOSEN.items():
        assert records[field].tolist() == values, field
    assert records["next_max_q"][:4].tolist() == pytest.approx(NEXT_MAX_Q, rel=RELATIVE)


def test_a_seeded_double_q_run_gives_the_pinned_bootstrap_values(tmp_path: Path) -> None:
    config = make_train_config("cpu", "adqn", **tiny_overrides(seed=7, double_q=True))
    Trainer(config, tmp_path / "run", ScriptedEnv(config.heightmap)).run(6, progress=False)
    log = [json.loads(line) for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    assert [r["reward"] for r in log] == REWARDS
    losses = [r["loss"] for r in log]
    assert losses[:2] == DOUBLE_LOSSES[:2]
    assert losses[2:] == pytest.approx(DOUBLE_LOSSES[2:], rel=RELATIVE)
    records = ReplayBuffer(tmp_path / "run" / "replay", config.replay_capacity).records()
    assert records["rotation"].tolist() == CHOSEN["rotation"]
    assert records["next_max_q"][:4].tolist() == pytest.approx(DOUBLE_NEXT_MAX_Q, rel=RELATIVE)
