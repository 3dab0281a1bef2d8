"""The learner of actor-learner training: the trainer's replay, updates and checkpoints, fed by actors.

It is a :class:`~adqn.rl.trainer.Trainer` whose collection happens in cell actors
(:mod:`adqn.distributed.fleet`): it stores each finished episode in the replay in the order the actor's
collector wrote it (rewarding each action with the run's one reward model), runs one learning step per
stored action as fast as it can, publishes its weights every ``publish_every`` updates, and checkpoints
every ``checkpoint_every`` stored actions, in the same files as the in-process trainer (adqn eval and
adqn export read them alike). Each log line says which actor acted, with which policy version, and its
staleness: the updates the learner made between publishing that policy and storing the action. A run stops
once its actions are stored: learning steps still owed to them carry over to a resumed run.
"""

from __future__ import annotations

import json
import logging
import time
from collections import deque
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from adqn.actions import Action, Primitive
from adqn.distributed.config import FleetConfig
from adqn.distributed.engine import ClusterLostError
from adqn.distributed.episode import (
    ActedStep,
    CompletionOp,
    FinishedEpisode,
    ObservationOp,
    TerminationOp,
    TransitionOp,
)
from adqn.distributed.fleet import Died, Event, Fleet
from adqn.distributed.ledger import Ledger
from adqn.perception.heightmap import Heightmaps
from adqn.progress import Progress
from adqn.rl.collect import StepOutcome, reward_for
from adqn.rl.config import TrainConfig
from adqn.rl.trainer import Trainer

logger = logging.getLogger(__name__)


class NoCell:
    """The learner's environment: it has none, its actors own the cells (any use is a bug)."""

    def reset(self, *, kind: str, objects: int, seed: int) -> None:
        raise RuntimeError("the learner has no cell: its actors act")

    def observe(self) -> Heightmaps:
        raise RuntimeError("the learner has no cell: its actors act")

    def step(self, action: Action) -> StepOutcome:
        raise RuntimeError("the learner has no cell: its actors act")

    @property
    def objects_left(self) -> int:
        raise RuntimeError("the learner has no cell: its actors act")


class ActorLearner(Trainer):
    """Trains into ``run_dir`` from the episodes of ``fleet.actors`` cell actors.

    Raises:
        ValueError: for vanilla Q-learning, which learns each transition alone as it happens.
    """

    def __init__(
        self, config: TrainConfig, run_dir: Path, fleet: FleetConfig, *, resume: bool = False
    ) -> None:
        if config.method == "q-learning":
            raise ValueError(
                "method 'q-learning' learns from each transition alone, as it happens: it has no replay for "
                "actors to fill; train it in-process (--actors 0)"
            )
        self.fleet_config = fleet
        self.ledger = Ledger()
        self.actors_started = 0  # serial numbers handed out (they seed the actors)
        self.learn_steps = 0  # learning steps run: at most one per stored action, as in-process
        super().__init__(config, run_dir, NoCell(), resume=resume)
        self.staleness: deque[int] = deque(maxlen=1000)
        self.restarts = 0
        self.actors_acted = 0  # this session's actions by the actors' own counts
        self._saved_at = self.state.actions
        self._version = -1
        self._weights: Any = None
        self._loss: float | None = None

    # -- the loop -------------------------------------------------------------------------------
    def run(
        self, max_actions: int, *, progress: bool = True, ray: ModuleType | None = None
    ) -> dict[str, Any]:
        """Train until ``max_actions`` stored actions in total or max_episodes, on the Ray in ``ray``.

        Raises:
            ClusterLostError: the cluster went away; a checkpoint was written first, and the message says
                how far the run got and how to resume it.
        """
        if ray is None:
            raise ValueError("the actor-learner needs Ray: pass the initialised ray module")
        bar = Progress(max_actions, initial=self.state.actions, enabled=progress, desc="train", unit="action")
        self._clock = (time.monotonic(), self.state.actions, self.learner.updates)
        fleet = Fleet(ray, self.config, self.fleet_config, first_serial=self.actors_started)
        lost = False
        try:
            self._publish(ray)
            while not self._finished(max_actions):
                fleet.feed(self._actor_epsilon, self._weights, self._version)
                self.actors_started = fleet.next_serial
                for event in fleet.events(block=not self._may_learn()):
                    self._take(event, max_actions, bar)
                if self._may_learn() and not self._finished(max_actions):
                    self._learn(ray)
            for event in fleet.drain():
                self._take(event, max_actions, bar)
            # Whatever the actors had not finished is acted but never stored.
            self.ledger.discard("run-ended", self.ledger.in_flight)
            self.restarts += fleet.restarts
            self.actors_acted = fleet.actors_acted
        except ClusterLostError as err:
            lost = True
            self.actors_started = fleet.next_serial
            self.save()
            raise ClusterLostError(
                f"{err}. The run stopped at {self.state.actions} stored actions with a checkpoint in "
                f"{self.run_dir}; once the cluster is back, continue it with --resume"
            ) from err
        finally:
            bar.close()
            if not lost:
                fleet.stop()
        self.save()
        return self.summary()

    def _take(self, event: Event, max_actions: int, bar: Progress) -> None:
        if isinstance(event, Died):
            self.ledger.discard("actor-died", event.lost)
            return
        report = event.report
        self.ledger.acted += int(report.took_action)
        if report.episode is not None:
            before = self.state.actions
            self._store_episode(report.episode, event.index, max_actions)
            bar.update(self.state.actions - before, grasp=f"{self.rolling_grasp_success:.0%}")

    def _finished(self, max_actions: int) -> bool:
        return self.state.actions >= max_actions or self.state.episodes > self.config.max_episodes

    def _may_learn(self) -> bool:
        return self.learn_steps < self.state.actions

    def _actor_epsilon(self, index: int) -> float:
        return self.fleet_config.actor_epsilon(index, self.epsilon)

    def _learn(self, ray: ModuleType) -> None:
        loss = self.updates.learn()
        self.learn_steps += 1
        if loss is not None:
            self._loss = loss
        if self.learner.updates - self._version >= self.fleet_config.publish_every:
            self._publish(ray)

    def _publish(self, ray: ModuleType) -> None:
        """Put the weights in Ray's object store once; every actor reads the same copy.

        The target network goes too, where there is one: a bootstrap computed while acting (Double DQN's)
        may read it.
        """
        nets = {"online": self.learner.online, "target": self.learner.target}
        weights = {
            name: {k: v.detach().clone() for k, v in net.state_dict().items()}
            for name, net in nets.items()
            if net is not None
        }
        self._weights = ray.put(weights)
        self._version = self.learner.updates

    # -- storing --------------------------------------------------------------------------------
    def _store_episode(self, episode: FinishedEpisode, actor: int, max_actions: int) -> None:
        """Replay the actor's writes into the run's replay, checkpointing where the in-process loop would.

        Past ``max_actions`` (or max_episodes) the rest of the episode is discarded: the run is over.
        """
        stored = 0
        if not self._finished(max_actions):
            self.state.episodes += 1
            obs_ids: dict[int, int] = {}
            slots: dict[int, int] = {}
            for op in episode.ops:
                if isinstance(op, ObservationOp):
                    obs_ids[op.obs_id] = self.replay.add_observation(episode.observations[op.obs_id])
                elif isinstance(op, CompletionOp) and op.slot in slots:
                    next_obs = obs_ids[op.next_obs_id]
                    self.replay.complete(slots[op.slot], next_obs_id=next_obs, next_max_q=op.next_max_q)
                elif isinstance(op, TerminationOp) and op.slot in slots:
                    self.replay.terminate(slots[op.slot])
                elif isinstance(op, TransitionOp):
                    # As in-process: a checkpoint right after the pending transition got its s'.
                    self._checkpoint_if_due()
                    if self._finished(max_actions):
                        break
                    slots[op.slot] = self._store(op, episode.acted[op.slot], obs_ids[op.obs_id], actor)
            stored = len(slots)
        self.ledger.discard("past-limit", len(episode.acted) - stored)

    def _store(self, op: TransitionOp, acted: ActedStep, obs_id: int, actor: int) -> int:
        primitive = Primitive(acted.primitive)
        reward = reward_for(self.rewards, primitive, acted)
        slot = self.replay.add(
            obs_id=obs_id,
            primitive=op.primitive,
            rotation=op.rotation,
            row=op.row,
            col=op.col,
            reward=reward,
            step=self.state.actions,
            demonstrated=acted.demonstrated,
        )
        self.state.actions += 1
        self.ledger.stored += 1
        staleness = self.learner.updates - acted.policy_version
        self.staleness.append(staleness)
        if primitive is Primitive.GRASP:
            self.stats.recent_grasps.append(acted.success)
        self._log(acted, reward, actor=actor, staleness=staleness)
        return slot

    def _checkpoint_if_due(self) -> None:
        actions = self.state.actions
        if actions > self._saved_at and actions % self.config.checkpoint_every == 0:
            self.save()
            elapsed = max(time.monotonic() - self._clock[0], 1e-6)
            logger.info(
                "%d actions stored (%d acted, discarded %s); staleness mean %.1f, max %d updates; "
                "%.2f updates/s, %.0f actions/h",
                actions,
                self.ledger.acted,
                self.ledger.discarded or "none",
                float(np.mean(self.staleness)) if self.staleness else 0.0,
                max(self.staleness, default=0),
                (self.learner.updates - self._clock[2]) / elapsed,
                3600 * (actions - self._clock[1]) / elapsed,
            )

    def _log(self, acted: ActedStep, reward: float, *, actor: int, staleness: int) -> None:
        """One log.jsonl line per stored action: the in-process fields plus who acted, with which policy."""
        record = {
            "action": self.state.actions,
            "episode": self.state.episodes,
            "primitive": acted.primitive,
            "pixel": [acted.row, acted.col],
            "rotation": acted.rotation,
            "q": acted.q,
            "explored": acted.explored,
            "demonstrated": acted.demonstrated,
            "max_shift_q": acted.max_shift_q,
            "max_grasp_q": acted.max_grasp_q,
            "reward": float(reward),
            "success": acted.success,
            "objects_left": acted.objects_left,
            "loss": self._loss,
            "epsilon": acted.epsilon,
            "sim_time": acted.sim_time,
            "wall_time": acted.wall_time,
            "stamp": time.time(),
            "acted_stamp": acted.acted_stamp,
            "actor": actor,
            "policy_version": acted.policy_version,
            "staleness": staleness,
            "learner_updates": self.learner.updates,
        }
        self._loss = None
        with self.stats.log_path.open("a") as f:
            f.write(json.dumps(record) + "\n")

    # -- persistence ----------------------------------------------------------------------------
    def save(self) -> None:
        """The trainer's checkpoint, with the ledger and the actors' serials."""
        super().save()
        self._saved_at = self.state.actions

    def extra_resume_state(self) -> dict[str, Any]:
        """The ledger, the actors' serials and the learning steps, under "distributed"."""
        return {
            "distributed": {
                "ledger": self.ledger.as_dict(),
                "actors_started": self.actors_started,
                "learn_steps": self.learn_steps,
            }
        }

    def restore_extra_state(self, checkpoint: dict[str, Any]) -> None:
        """Read the ledger back; episodes in flight at the checkpoint went with the stopped learner."""
        saved = checkpoint.get("distributed")
        if saved is None:  # an in-process run continued by actors: every action so far was stored
            self.ledger = Ledger(acted=self.state.actions, stored=self.state.actions)
            self.learn_steps = self.state.actions
            return
        ledger = saved["ledger"]
        self.ledger = Ledger(
            acted=ledger["acted"], stored=ledger["stored"], discarded=dict(ledger["discarded"])
        )
        self.ledger.discard("learner-stopped", self.ledger.in_flight)
        self.actors_started = int(saved["actors_started"])
        self.learn_steps = int(saved["learn_steps"])

    def summary(self) -> dict[str, Any]:
        """The trainer's summary with the ledger, restarts and staleness of this session."""
        elapsed = max(time.monotonic() - self._clock[0], 1e-6) if hasattr(self, "_clock") else None
        session = {}
        if elapsed is not None:
            session = {
                "actions_per_hour": 3600 * (self.state.actions - self._clock[1]) / elapsed,
                "updates_per_second": (self.learner.updates - self._clock[2]) / elapsed,
            }
        return {
            **super().summary(),
            "actors": self.fleet_config.actors,
            "ledger": self.ledger.as_dict(),
            "actor_restarts": self.restarts,
            "actors_acted": self.actors_acted,
            "staleness_mean": float(np.mean(self.staleness)) if self.staleness else None,
            "staleness_max": max(self.staleness, default=None),
            **session,
        }
