"""Algorithm 1 of the paper as a resumable training loop.

One iteration: observe s_t -> 16-rotation forward pass -> the forward's max Q over the actions the policy
may take completes the previous transition (its bootstrap value) -> checkpoint when due -> choose a_t
(epsilon-greedy, or the method's rule) -> execute in the simulated cell -> reward -> store -> a TD update
on a random mini-batch -> log.

The trainer composes four parts: collection (:mod:`adqn.rl.collect`: acting and storing transitions),
learning (:mod:`adqn.rl.updates`), checkpointing (:mod:`adqn.rl.checkpointing`: save and resume) and the
run's statistics (:mod:`adqn.rl.stats`: the log and the rolling figures). Checkpoints are taken right after
the pending transition is completed, so a resumed run loses nothing that was checkpointed: it starts a
fresh scene and carries on counting.
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from adqn.policy import QChoice
from adqn.progress import Progress
from adqn.rl.checkpointing import COMPUTE_FIELDS, RunCheckpoints, restore_rng_state, rng_state, snapshot_name
from adqn.rl.collect import Collector, FrameKeeping, Seen, Step, StepOutcome, TrainingEnv, TrainState
from adqn.rl.config import TrainConfig, epsilon_at
from adqn.rl.demonstrations import demonstrator_for
from adqn.rl.episode_recording import EpisodeRecorder
from adqn.rl.learner import QLearner
from adqn.rl.provenance import source_commit, train_command
from adqn.rl.replay import ReplayBuffer
from adqn.rl.reward import RewardModel, ShiftExpectation
from adqn.rl.stats import RunStats
from adqn.rl.updates import Updates

logger = logging.getLogger(__name__)

__all__ = ["COMPUTE_FIELDS", "StepOutcome", "TrainState", "Trainer", "TrainingEnv", "snapshot_name"]


class Trainer:
    """Runs DQN training into a run directory (config, log, checkpoints, replay, curve)."""

    def __init__(
        self,
        config: TrainConfig,
        run_dir: Path,
        env: TrainingEnv,
        *,
        resume: bool = False,
        record_every: int = 0,
    ) -> None:
        self.config = config
        self.run_dir = run_dir
        self.checkpoints = RunCheckpoints(config, run_dir)
        self.checkpoints.prepare(resume)
        self.rng = np.random.default_rng(config.seed)
        self.learner = QLearner(config.network, config)
        self.replay = ReplayBuffer(run_dir / "replay", config.replay_capacity)
        self.rewards = RewardModel(config.reward)
        self.collector = Collector(
            config, env, self.replay, self.rewards, self.rng, demonstrator=demonstrator_for(config, env)
        )
        self.updates = Updates(config, self.learner, self.replay, self.rng)
        self.stats = RunStats(self.checkpoints.log_path)
        # Every record_every-th episode as a Rerun recording (adqn.rl.episode_recording); 0: none.
        self.recorder = EpisodeRecorder(run_dir, record_every) if record_every else None
        # Every commit that trained this run, oldest first (a run resumed across sessions may see several).
        self.commits: list[str] = []
        # How each session computed (precision, memory format, CPU), oldest first, likewise.
        self.computes: list[dict[str, Any]] = []
        if resume:
            self._restore()
        commit = source_commit()
        if commit is not None and commit not in self.commits[-1:]:
            self.commits.append(commit)
        compute = asdict(self.learner.compute)
        if compute not in self.computes[-1:]:
            self.computes.append(compute)

    @property
    def state(self) -> TrainState:
        """The run's counters (the collector's)."""
        return self.collector.state

    @property
    def epsilon(self) -> float:
        """Current exploration rate."""
        return epsilon_at(self.config, self.state.episodes)

    @property
    def rolling_grasp_success(self) -> float:
        """Success rate of the last 50 grasps."""
        return self.stats.rolling_grasp_success

    # -- the loop -------------------------------------------------------------------------------
    def run(self, max_actions: int, *, progress: bool = True) -> dict[str, Any]:
        """Train until ``max_actions`` actions in total (including earlier sessions) or max_episodes."""
        cfg = self.config
        bar = Progress(max_actions, initial=self.state.actions, enabled=progress, desc="train", unit="action")
        started, started_actions = time.monotonic(), self.state.actions
        just_restored = True
        while True:
            seen = self.collector.observe(self.learner)
            due = self.state.actions % cfg.checkpoint_every == 0
            if due and not just_restored and self.state.actions > 0:
                self.save()
            just_restored = False
            if self.state.actions >= max_actions or self.state.episodes > cfg.max_episodes:
                break
            if self.collector.episode_over():
                self.state.needs_reset = True
                continue
            choice = self.collector.choose(seen, self.epsilon)
            step = self.collector.act(choice, seen)
            loss = self.updates.learn()
            self.collector.count(step)
            self.stats.record(
                self.state,
                seen,
                step,
                loss,
                explored=choice.explored,
                epsilon=self.epsilon,
                demonstrated=choice.demonstrated,
            )
            self._record(seen, step, choice)
            self._show(bar, started, started_actions)
        bar.close()
        if self.recorder is not None:
            self.recorder.close()
        self.save()
        return self.summary()

    def _record(self, seen: Seen, step: Step, choice: QChoice) -> None:
        """Add the action just taken to the episode's recording, if it is one to record."""
        if self.recorder is None:
            return
        env = self.collector.env
        frames = env.last_frames if isinstance(env, FrameKeeping) else []
        self.recorder.record(
            episode=self.state.episodes,
            action=self.state.actions,
            seen=seen,
            step=step,
            choice=choice,
            frames=frames,
        )

    def _show(self, bar: Progress, started: float, started_actions: int) -> None:
        elapsed = max(time.monotonic() - started, 1e-6)
        recent_loss = self.updates.recent_loss
        bar.update(
            1,
            grasp=f"{self.rolling_grasp_success:.0%}",
            eps=f"{self.epsilon:.3f}",
            # No loss before the first update: shown as "-", not nan.
            loss=f"{np.mean(recent_loss):.4f}" if recent_loss else None,
            apm=f"{60 * (self.state.actions - started_actions) / elapsed:.1f}",
        )

    # -- persistence ----------------------------------------------------------------------------
    def save(self) -> None:
        """Checkpoint: model, optimiser, target net, replay index, RNG states, counters; then the curve."""
        self.replay.flush()
        model = {
            "model_state": self.learner.online.state_dict(),
            "model_config": self.config.network.model_dump(),
            "heightmap_spec": self.config.heightmap.model_dump(),
            "train_config": self.config.model_dump(mode="json"),
            "method": self.config.method,
            "preset": self.config.preset,
            "actions": self.state.actions,
            "run": self.run_dir.name,
            "train_command": train_command(self.config, self.run_dir.name, self.state.actions),
            "commit": self.commits[-1] if self.commits else None,
            "commits": list(self.commits),
            "compute": self.computes[-1],
            "computes": list(self.computes),
        }
        resume_state = {
            "learner": self.learner.state_dict(),
            "updates": self.updates.state_dict(),
            "state": vars(self.state).copy(),
            "shift_expectation": vars(self.rewards.expectation).copy(),
            "recent_grasps": list(self.stats.recent_grasps),
            "rng": rng_state(self.rng),
            **self.extra_resume_state(),
        }
        self.checkpoints.save(model, resume_state, actions=self.state.actions)

    def _restore(self) -> None:
        ckpt = self.checkpoints.load()
        self.learner.load_state_dict(ckpt["learner"])
        if "updates" in ckpt:  # absent from checkpoints saved before Q-learning recorded it
            self.updates.load_state_dict(ckpt["updates"])
        self.collector.state = TrainState(**ckpt["state"])
        self.state.needs_reset = True
        self.rewards.expectation = ShiftExpectation(**ckpt["shift_expectation"])
        self.stats.recent_grasps.extend(ckpt["recent_grasps"])
        restore_rng_state(ckpt["rng"], self.rng)
        self.commits = list(ckpt.get("commits", []))
        self.computes = list(ckpt.get("computes", []))
        self.stats.truncate(self.state.actions)
        dropped = self.replay.rewind(self.state.actions)
        if dropped:
            logger.info("dropped %d replay transitions stored after the checkpoint", dropped)
        self.restore_extra_state(ckpt)

    def extra_resume_state(self) -> dict[str, Any]:
        """What a subclass adds to each checkpoint (the actor-learner's ledger); nothing here."""
        return {}

    def restore_extra_state(self, checkpoint: dict[str, Any]) -> None:
        """Read back what :meth:`extra_resume_state` saved (a checkpoint of this class has none)."""

    def summary(self) -> dict[str, Any]:
        """Counters and rolling figures of the run so far."""
        return {
            "actions": self.state.actions,
            "episodes": self.state.episodes,
            "rolling_grasp_success": self.rolling_grasp_success,
            "updates": self.learner.updates,
            "replay": len(self.replay),
        }
