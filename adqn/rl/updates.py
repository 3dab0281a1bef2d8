"""Learning: the TD updates of one training step, on mini-batches sampled from the replay.

Vanilla Q-learning samples nothing: it steps once on each transition, alone, as soon as its target is
known (s' seen, or the episode over), oldest first, and never again.
"""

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
        # Q-learning: the action counter of the newest transition already learned from (-1: none yet).
        self.learned_through = -1

    def learn(self) -> float | None:
        """The mean loss of this step's updates, or None when none ran."""
        cfg = self.config
        losses = self._latest() if cfg.method == "q-learning" else self._sampled()
        if not losses:
            return None
        loss = float(np.mean(losses))
        self.recent_loss.append(loss)
        return loss

    def _sampled(self) -> list[float]:
        """``updates_per_action`` updates on random mini-batches, once ``min_replay`` are ready."""
        cfg = self.config
        if len(self.replay.ready_slots()) < cfg.min_replay:
            return []
        losses = []
        for _ in range(cfg.updates_per_action):
            batch = self.replay.sample(cfg.batch_size, self.rng, balance=cfg.replay_balance)
            if batch is None:
                break
            if cfg.bootstrap == "target":
                batch = self._target_bootstrap(batch)
            losses.append(self.learner.update(batch, batch.states(cfg.heightmap)))
        return losses

    def _latest(self) -> list[float]:
        """One update on each transition that became ready since the last call, alone and oldest first.

        Usually that is the transition completed by this step's observation; a terminal action adds its own
        (its target is the reward alone). Its stored bootstrap came from the online net, unchanged since.
        """
        records = self.replay.records()
        slots = self.replay.slots_oldest_first()
        fresh = (records["step"] > self.learned_through) & ~np.isnan(records["next_max_q"])
        losses = []
        for slot, step in zip(slots[fresh], records["step"][fresh], strict=True):
            batch = self.replay.batch(np.array([slot]))
            losses.append(self.learner.update(batch, batch.states(self.config.heightmap)))
            self.learned_through = int(step)
        return losses

    def state_dict(self) -> dict[str, int]:
        """What resuming needs (Q-learning's newest learned transition)."""
        return {"learned_through": self.learned_through}

    def load_state_dict(self, state: dict[str, int]) -> None:
        """Restore from :meth:`state_dict`."""
        self.learned_through = int(state["learned_through"])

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
