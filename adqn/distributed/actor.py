"""A cell actor: one simulated cell, a snapshot of the policy, and the in-process loop's acting half.

The actor runs the trainer's collector unchanged (observe, choose, act, count) but writes to an
:class:`~adqn.distributed.episode.EpisodeRecorder`; each call is one iteration of the in-process loop
without its learning, and returns the episode once it is over. It never learns: the learner sends it
weights (:meth:`CellActor.set_policy`) and it acts with the newest it has. The class is plain Python;
:mod:`adqn.distributed.fleet` runs it as a Ray actor.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from adqn.distributed.episode import ActedStep, EpisodeRecorder, FinishedEpisode
from adqn.policy import QChoice
from adqn.rl.collect import Collector, Seen, Step
from adqn.rl.config import TrainConfig
from adqn.rl.demonstrations import demonstrator_for
from adqn.rl.learner import QLearner
from adqn.rl.reward import RewardModel


@dataclass(frozen=True)
class ActorReport:
    """What one call of :meth:`CellActor.act` did.

    Attributes:
        took_action: whether this call acted (a call may only close a finished episode).
        acted: actions this actor has taken since it started.
        episode_actions: actions of its unfinished episode: what is lost if it dies now.
        episode: the episode, when this call finished it.
        pid: the actor's process, for the log (and for tests that kill it).
    """

    took_action: bool
    acted: int
    episode_actions: int
    episode: FinishedEpisode | None
    pid: int


class CellActor:
    """Acts in its own simulated cell with the newest published weights.

    Args:
        config: the run's TrainConfig as JSON (the actor builds its cell and network from it).
        seed: seeds the actor's scenes, exploration and camera noise (unique per actor and restart).
        threads: torch threads for the actor's forward passes.
    """

    def __init__(self, config: dict[str, Any], *, seed: int, threads: int = 1) -> None:
        # Imported here: the learner's process imports this module (through the fleet) but builds no
        # cell; only an actor's process loads the simulator.
        from adqn.rl.env_factory import training_env

        torch.set_num_threads(threads)
        self.config = TrainConfig.model_validate(config)
        cfg = self.config
        self.env = training_env(cfg, seed=seed)
        # The learner's network class, for its forward pass; its target copy and optimiser stay unused.
        self.policy = QLearner(cfg.network, cfg)
        self.recorder = EpisodeRecorder()
        rng = np.random.default_rng(seed)
        # The actor's own reward model only fills the recorder's field; the learner rewards every action.
        self.collector = Collector(
            cfg,
            self.env,
            self.recorder,
            RewardModel(cfg.reward),
            rng,
            demonstrator=demonstrator_for(cfg, self.env),
        )
        self.version = -1
        self.acted = 0

    def pid(self) -> int:
        """The actor's process id."""
        return os.getpid()

    def set_policy(self, weights: dict[str, dict[str, torch.Tensor]], version: int) -> int:
        """Act from now on with ``weights`` ("online", and "target" where the learner keeps one),
        published after ``version`` learner updates."""
        self.policy.online.load_state_dict(weights["online"])
        if self.policy.target is not None and "target" in weights:
            self.policy.target.load_state_dict(weights["target"])
        self.version = version
        return version

    def act(self, epsilon: float) -> ActorReport:
        """One iteration of the in-process loop's acting half; the episode goes back once it is over.

        Raises:
            RuntimeError: before any weights were set.
        """
        if self.version < 0:
            raise RuntimeError("the actor has no policy yet: call set_policy first")
        collector = self.collector
        seen = collector.observe(self.policy)
        if collector.episode_over():
            collector.state.needs_reset = True
            return self._report(finished=True, took_action=False)
        choice = collector.choose(seen, epsilon)
        started = time.monotonic()
        step = collector.act(choice, seen)
        collector.count(step)
        self.acted += 1
        self.recorder.acted.append(self._acted(seen, step, choice, epsilon, started))
        if collector.state.needs_reset:  # an object was lost: the episode ends without an s'
            collector.end_episode()
            return self._report(finished=True, took_action=True)
        return self._report(finished=False, took_action=True)

    def close(self) -> None:
        """Disconnect the simulator."""
        self.env.close()

    def _report(self, *, finished: bool, took_action: bool) -> ActorReport:
        episode = self.recorder.finish() if finished else None
        return ActorReport(
            took_action=took_action,
            acted=self.acted,
            episode_actions=0 if finished else self.recorder.actions,
            episode=episode,
            pid=os.getpid(),
        )

    def _acted(self, seen: Seen, step: Step, choice: QChoice, epsilon: float, started: float) -> ActedStep:
        action, outcome = step.action, step.outcome
        return ActedStep(
            primitive=action.primitive.value,
            row=int(action.row),
            col=int(action.col),
            rotation=int(action.rotation),
            q=float(action.score),
            explored=bool(choice.explored),
            demonstrated=bool(choice.demonstrated),
            max_shift_q=float(seen.q.shift_q.max()),
            max_grasp_q=float(seen.q.grasp_q.max()),
            success=bool(outcome.success),
            scene_changed=bool(outcome.scene_changed),
            dx=None if outcome.dx is None else float(outcome.dx),
            objects_left=int(outcome.objects_left),
            objects_lost=int(outcome.objects_lost),
            sim_time=float(outcome.sim_time),
            wall_time=float(time.monotonic() - started),
            acted_stamp=time.time(),
            epsilon=float(epsilon),
            policy_version=self.version,
        )
