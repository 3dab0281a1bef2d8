"""Learning: the TD updates of one training step, on mini-batches sampled from the replay."""

from __future__ import annotations

from collections import deque
from dataclasses import replace

import numpy as np

from adqn.policy import state_value
from adqn.rl.config import TrainConfig
from adqn.rl.learner import QLearner
from adqn.rl.replay import Batch, ReplayBuffer


class Updates:
    """Runs ``updates_per_action`` TD updates per action once the replay holds ``min_replay`` ready ones.

    With ``bootstrap="target"`` each update first recomputes the bootstrap value of its samples with the
    target network (a 16-rotation forward pass per sample: a GPU's job).
    """

    def __init__(
        self, config: TrainConfig, learner: QLearner, replay: ReplayBuffer, rng: np.random.Generator
    ) -> None:
        self.config = config
        self.learner = learner
        self.replay = replay
        self.rng = rng
        self.recent_loss: deque[float] = deque(maxlen=20)

    def learn(self) -> float | None:
        """The mean loss of this step's updates, or None when none ran."""
        cfg = self.config
        if len(self.replay.ready_slots()) < cfg.min_replay:
            return None
        losses = []
        for _ in range(cfg.updates_per_action):
            batch = self.replay.sample(cfg.batch_size, self.rng)
            if batch is None:
                break
            if cfg.bootstrap == "target":
                batch = self._target_bootstrap(batch)
            losses.append(self.learner.update(batch, batch.states(cfg.heightmap)))
        if not losses:
            return None
        loss = float(np.mean(losses))
        self.recent_loss.append(loss)
        return loss

    def _target_bootstrap(self, batch: Batch) -> Batch:
        """The batch with max_a Q(s', a) recomputed by the target network (also kept in the replay)."""
        cfg = self.config
        live = np.flatnonzero(~batch.done & (batch.next_obs_id >= 0))
        values = batch.next_max_q.copy()
        for i in live:
            after = self.replay.observation(int(batch.next_obs_id[i])).heightmaps(cfg.heightmap)
            q = self.learner.q_maps(after, network="target")
            values[i] = state_value(q.shift_q, q.grasp_q, after.depth, primitives=cfg.primitives)
        self.replay.refresh(batch.indices[live], values[live])
        return replace(batch, next_max_q=values)
