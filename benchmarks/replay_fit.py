"""Can the learner tell good grasps from bad ones on real data? Fit grasp success offline on a run's replay.

Takes the executed grasps of a training run's replay buffer, the oldest 80 % for fitting and the newest
20 % held out, and trains a fresh network of the run's own config on the fitting part with the trainer's
own update. At --gamma 0 (the default) the target is the grasp reward alone, which measures the supervised
part of the problem; a larger gamma adds the bootstrap value stored with each transition, as training
does. Every --eval-every updates it prints how well the Q at the executed grasp ranks success (AUC; 0.5 =
chance) on both parts. One fresh network per learning rate, from the same seed and on the same
mini-batches, so the rates compare.

Usage: python benchmarks/replay_fit.py runs/adqn-cpu [--lr 1e-4 1e-3] [--gamma 0.5] [--updates 450]
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from adqn.perception.heightmap import Heightmaps
from adqn.rl.config import TrainConfig
from adqn.rl.curve import ranking_auc
from adqn.rl.learner import QLearner
from adqn.rl.replay import Batch, ReplayBuffer


@dataclass(frozen=True)
class FitPoint:
    """Ranking quality after some updates at one learning rate."""

    learning_rate: float
    updates: int
    fit_auc: float | None  # on the newest fitted grasps, as many as are held out
    held_out_auc: float | None

    def row(self) -> str:
        """A markdown table row."""
        aucs = " | ".join("–" if v is None else f"{v:.3f}" for v in (self.fit_auc, self.held_out_auc))
        return f"| {self.learning_rate:g} | {self.updates} | {aucs} |"


class GraspSet:
    """A run's executed grasps, oldest first."""

    def __init__(self, run: Path, config: TrainConfig) -> None:
        self.config = config
        self.replay = ReplayBuffer(run / "replay", config.replay_capacity)
        ordered = self.replay.slots_oldest_first()
        records = self.replay.records()
        ready = np.isin(ordered, self.replay.ready_slots())  # their bootstrap value is known
        self.slots = ordered[(records["primitive"] == 1) & ready]
        if len(self.slots) < 20:
            raise SystemExit(f"{run} holds {len(self.slots)} grasps; a fit needs at least 20")

    def batch(self, slots: NDArray[np.int64]) -> tuple[Batch, list[Heightmaps]]:
        """The grasps in ``slots`` as stored, and their observations as heightmaps."""
        batch = self.replay.batch(slots)
        return batch, batch.states(self.config.heightmap)

    def split(self, holdout: float) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """(older grasps to fit, newest ``holdout`` fraction held out)."""
        cut = round((1.0 - holdout) * len(self.slots))
        return self.slots[:cut], self.slots[cut:]


def held_out_auc(learner: QLearner, grasps: GraspSet, slots: NDArray[np.int64]) -> float | None:
    """AUC of the executed-grasp Q against success over ``slots``."""
    q, success = [], []
    for chunk in np.array_split(slots, max(1, len(slots) // 8)):
        batch, inputs = grasps.batch(chunk)
        q.append(learner.executed_q(batch, inputs))
        success.append(batch.reward > 0.5)
    values, ok = np.concatenate(q), np.concatenate(success)
    return ranking_auc(values[ok].tolist(), values[~ok].tolist())


def fit(
    config: TrainConfig, grasps: GraspSet, *, updates: int, eval_every: int, holdout: float
) -> list[FitPoint]:
    """Train a fresh learner on the older grasps; AUC on both parts every ``eval_every`` updates."""
    fitting, held_out = grasps.split(holdout)
    learner = QLearner(config.network, config)
    rng = np.random.default_rng(config.seed)
    rows = []
    for update in tqdm(range(1, updates + 1), desc=f"lr {config.learning_rate:g}", unit="update"):
        slots = rng.choice(fitting, size=min(config.batch_size, len(fitting)), replace=False)
        learner.update(*grasps.batch(slots))
        if update % eval_every == 0 or update == updates:
            rows.append(
                FitPoint(
                    learning_rate=config.learning_rate,
                    updates=update,
                    fit_auc=held_out_auc(learner, grasps, fitting[-len(held_out) :]),
                    held_out_auc=held_out_auc(learner, grasps, held_out),
                )
            )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("run", type=Path, help="a training run folder (config.json and replay/)")
    parser.add_argument("--lr", type=float, nargs="+", default=[1e-4, 1e-3], help="learning rates to compare")
    parser.add_argument("--updates", type=int, default=450)
    parser.add_argument("--eval-every", type=int, default=150)
    parser.add_argument("--gamma", type=float, default=0.0, help="discount of the stored bootstrap value")
    parser.add_argument("--holdout", type=float, default=0.2, help="newest fraction of grasps held out")
    args = parser.parse_args()
    config_path = args.run / "config.json"
    if not config_path.exists():
        raise SystemExit(f"{args.run} is not a training run: it has no config.json")
    base = TrainConfig.model_validate(json.loads(config_path.read_text()))
    grasps = GraspSet(args.run, base)
    fitting, held_out = grasps.split(args.holdout)
    print(f"{len(grasps.slots)} grasps: {len(fitting)} to fit, {len(held_out)} held out (newest)")
    rows: list[FitPoint] = []
    for lr in args.lr:
        rows += fit(
            base.model_copy(update={"learning_rate": lr, "gamma": args.gamma}),
            grasps,
            updates=args.updates,
            eval_every=args.eval_every,
            holdout=args.holdout,
        )
    print("\n| learning rate | updates | AUC, newest fitted grasps | AUC, held-out grasps |")
    print("|---|---|---|---|")
    for point in rows:
        print(point.row())


if __name__ == "__main__":
    main()
