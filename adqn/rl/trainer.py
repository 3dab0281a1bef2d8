"""Algorithm 1 of the paper as a resumable training loop.

One iteration: observe s_t -> 16-rotation forward pass -> the forward's max Q over the actions the policy
may take completes the previous transition (its bootstrap value) -> checkpoint when due -> choose a_t
(epsilon-greedy, or the method's rule) -> execute in the simulated cell -> reward -> store -> a TD update
on a random mini-batch -> log. With ``bootstrap="target"`` each update first recomputes the bootstrap
value of its samples with the target network (a 16-rotation forward pass per sample: a GPU's job).

Checkpoints are taken right after the pending transition is completed, so a resumed run loses nothing that
was checkpointed: it starts a fresh scene and carries on counting.
"""

from __future__ import annotations

import json
import time
from collections import deque
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from adqn.actions import Action, Primitive
from adqn.perception.heightmap import Heightmaps
from adqn.policy import QChoice, epsilon_greedy, state_value, to_action
from adqn.progress import Progress
from adqn.rl.checkpoint import CHECKPOINT_NAME, load_checkpoint, restore_rng_state, rng_state, save_checkpoint
from adqn.rl.config import TrainConfig, epsilon_at
from adqn.rl.curve import plot_training_curves
from adqn.rl.learner import QLearner, QMaps
from adqn.rl.provenance import source_commit, train_command
from adqn.rl.replay import Batch, Observation, ReplayBuffer
from adqn.rl.reward import RewardModel, ShiftExpectation

# Config fields that say how the networks compute, not what they learn (see _prepare_run_dir).
COMPUTE_FIELDS = ("precision", "channels_last")


class StepOutcome(Protocol):
    """What the environment reports after one primitive (read-only)."""

    @property
    def success(self) -> bool: ...
    @property
    def scene_changed(self) -> bool: ...
    @property
    def dx(self) -> float | None: ...
    @property
    def objects_left(self) -> int: ...
    @property
    def objects_lost(self) -> int: ...
    @property
    def sim_time(self) -> float: ...


class TrainingEnv(Protocol):
    """The environment the trainer drives (the simulated cell plus a task)."""

    def reset(self, *, kind: str, objects: int, seed: int) -> None: ...
    def observe(self) -> Heightmaps: ...
    def step(self, action: Action) -> StepOutcome: ...
    @property
    def objects_left(self) -> int: ...


@dataclass
class TrainState:
    """Counters that a checkpoint carries."""

    actions: int = 0
    episodes: int = 0
    episode_actions: int = 0
    consecutive_failures: int = 0
    needs_reset: bool = True


class Trainer:
    """Runs DQN training into a run directory (config, log, checkpoints, replay, curve)."""

    def __init__(self, config: TrainConfig, run_dir: Path, env: TrainingEnv, *, resume: bool = False) -> None:
        self.config = config
        self.run_dir = run_dir
        self.env = env
        self.model_config = config.network
        self.log_path = run_dir / "log.jsonl"
        self.checkpoint_path = run_dir / "checkpoints" / CHECKPOINT_NAME
        self._prepare_run_dir(resume)
        self.rng = np.random.default_rng(config.seed)
        self.learner = QLearner(self.model_config, config)
        self.replay = ReplayBuffer(run_dir / "replay", config.replay_capacity)
        self.rewards = RewardModel(config.reward)
        self.state = TrainState()
        self._pending_slot: int | None = None
        self._recent_grasps: deque[bool] = deque(maxlen=50)
        self._recent_loss: deque[float] = deque(maxlen=20)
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

    # -- the loop -------------------------------------------------------------------------------
    def run(self, max_actions: int, *, progress: bool = True) -> dict[str, Any]:
        """Train until ``max_actions`` actions in total (including earlier sessions) or max_episodes."""
        cfg = self.config
        bar = Progress(max_actions, initial=self.state.actions, enabled=progress, desc="train", unit="action")
        started, started_actions = time.monotonic(), self.state.actions
        just_restored = True
        while True:
            if self.state.needs_reset:
                self._new_episode()
            heightmaps = self.env.observe()
            q = self.learner.q_maps(heightmaps)
            obs_id = self.replay.add_observation(_observation(heightmaps))
            if self._pending_slot is not None:
                value = state_value(q.shift, q.grasp, heightmaps.depth, primitives=cfg.primitives)
                self.replay.complete(self._pending_slot, next_obs_id=obs_id, next_max_q=value)
                self._pending_slot = None
            due = self.state.actions % cfg.checkpoint_every == 0
            if due and not just_restored and self.state.actions > 0:
                self.save()
            just_restored = False
            if self.state.actions >= max_actions or self.state.episodes > cfg.max_episodes:
                break
            if self._episode_over():
                self.state.needs_reset = True
                continue

            choice = self._choose(q, heightmaps)
            action = to_action(
                choice, heightmaps.depth, cfg.heightmap, num_rotations=self.model_config.num_rotations
            )
            wall0 = time.monotonic()
            outcome = self.env.step(action)
            reward = (
                self.rewards.grasp(outcome.success)
                if action.primitive is Primitive.GRASP
                else self.rewards.shift(dx=outcome.dx, scene_changed=outcome.scene_changed)
            )
            slot = self.replay.add(
                obs_id=obs_id,
                primitive=1 if action.primitive is Primitive.GRASP else 0,
                rotation=action.rotation,
                row=action.row,
                col=action.col,
                reward=reward,
                step=self.state.actions,
            )
            if outcome.objects_left == 0:
                self.replay.terminate(slot)
            else:
                self._pending_slot = slot
            loss = self._learn()
            self._account(
                action, outcome, reward, loss, q, explored=choice.explored, wall=time.monotonic() - wall0
            )
            elapsed = max(time.monotonic() - started, 1e-6)
            bar.update(
                1,
                grasp=f"{self.rolling_grasp_success:.0%}",
                eps=f"{self.epsilon:.3f}",
                # No loss before the first update: shown as "-", not nan.
                loss=f"{np.mean(self._recent_loss):.4f}" if self._recent_loss else None,
                apm=f"{60 * (self.state.actions - started_actions) / elapsed:.1f}",
            )
        bar.close()
        self.save()
        return self.summary()

    # -- pieces ---------------------------------------------------------------------------------
    @property
    def epsilon(self) -> float:
        """Current exploration rate."""
        return epsilon_at(self.config, self.state.episodes)

    @property
    def rolling_grasp_success(self) -> float:
        """Success rate of the last 50 grasps."""
        return float(np.mean(self._recent_grasps)) if self._recent_grasps else 0.0

    def _choose(self, q: QMaps, heightmaps: Heightmaps) -> QChoice:
        primitives = self.config.primitives
        if self.config.method == "dqn":
            # Baseline 3: the primitive is drawn at random; only the pixel and yaw are learned.
            primitives = (str(self.rng.choice(["shift", "grasp"])),)
        return epsilon_greedy(
            q.shift, q.grasp, heightmaps.depth, epsilon=self.epsilon, rng=self.rng, primitives=primitives
        )

    def _learn(self) -> float | None:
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
            inputs = [
                network_inputs(batch.color[i], batch.valid[i], batch.depth[i], cfg)
                for i in range(len(batch.indices))
            ]
            losses.append(self.learner.update(batch, inputs))
        if not losses:
            return None
        loss = float(np.mean(losses))
        self._recent_loss.append(loss)
        return loss

    def _target_bootstrap(self, batch: Batch) -> Batch:
        """The batch with max_a Q(s', a) recomputed by the target network (also kept in the replay)."""
        cfg = self.config
        live = np.flatnonzero(~batch.done & (batch.next_obs_id >= 0))
        values = batch.next_max_q.copy()
        for i in live:
            obs = self.replay.observation(int(batch.next_obs_id[i]))
            after = stored_heightmaps(obs.color, obs.valid, obs.depth, cfg)
            q = self.learner.q_maps(after, network="target")
            values[i] = state_value(q.shift, q.grasp, after.depth, primitives=cfg.primitives)
        self.replay.refresh(batch.indices[live], values[live])
        return replace(batch, next_max_q=values)

    def _episode_over(self) -> bool:
        ep = self.config.episode
        return (
            self.env.objects_left == 0
            or self.state.episode_actions >= ep.max_actions
            or self.state.consecutive_failures >= ep.max_consecutive_failures
        )

    def _new_episode(self) -> None:
        ep = self.config.episode
        weights = np.array([ep.clutter_weight, ep.adhesive_weight, ep.stack_weight])
        kind = str(self.rng.choice(["clutter", "adhesive", "stack"], p=weights / weights.sum()))
        seed = int(self.rng.integers(0, 2**31 - 1))
        self.env.reset(kind=kind, objects=ep.objects, seed=seed)
        # The last transition of the previous scene has no s' in this one.
        if self._pending_slot is not None:
            self.replay.terminate(self._pending_slot)
            self._pending_slot = None
        self.state.episodes += 1
        self.state.episode_actions = 0
        self.state.consecutive_failures = 0
        self.state.needs_reset = False

    def _account(
        self,
        action: Action,
        outcome: StepOutcome,
        reward: float,
        loss: float | None,
        q: QMaps,
        *,
        explored: bool,
        wall: float,
    ) -> None:
        self.state.actions += 1
        self.state.episode_actions += 1
        failed = not outcome.success
        self.state.consecutive_failures = self.state.consecutive_failures + 1 if failed else 0
        if outcome.objects_lost > 0:
            self.state.needs_reset = True
        if action.primitive is Primitive.GRASP:
            self._recent_grasps.append(bool(outcome.success))
        record = {
            "action": self.state.actions,
            "episode": self.state.episodes,
            "primitive": action.primitive.value,
            "pixel": [action.row, action.col],
            "rotation": action.rotation,
            "q": float(action.score),
            "explored": explored,
            "max_shift_q": float(q.shift.max()),
            "max_grasp_q": float(q.grasp.max()),
            "reward": float(reward),
            "success": bool(outcome.success),
            "objects_left": int(outcome.objects_left),
            "loss": loss,
            "epsilon": self.epsilon,
            "sim_time": float(outcome.sim_time),
            "wall_time": float(wall),
            "stamp": time.time(),
        }
        with self.log_path.open("a") as f:
            f.write(json.dumps(record) + "\n")

    # -- persistence ----------------------------------------------------------------------------
    def save(self) -> None:
        """Checkpoint: model, optimiser, target net, replay index, RNG states, counters; then the curve.

        Every ``snapshot_every`` actions the model alone is also kept as checkpoints/actions-N.pt, which
        ``adqn eval`` and ``adqn export`` read like any checkpoint: the run's learning, measured on held-out
        scenes.
        """
        self.replay.flush()
        model = {
            "model_state": self.learner.online.state_dict(),
            "model_config": self.model_config.model_dump(),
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
        every = self.config.snapshot_every
        if every and self.state.actions % every == 0:
            save_checkpoint(self.checkpoint_path.parent / snapshot_name(self.state.actions), model)
        save_checkpoint(
            self.checkpoint_path,
            {
                **model,
                "learner": self.learner.state_dict(),
                "state": vars(self.state).copy(),
                "shift_expectation": vars(self.rewards.expectation).copy(),
                "recent_grasps": list(self._recent_grasps),
                "rng": rng_state(self.rng),
            },
        )
        plot_training_curves({self.config.method: self.log_path}, self.run_dir / "curve.png")

    def _restore(self) -> None:
        ckpt = load_checkpoint(self.checkpoint_path)
        self.learner.load_state_dict(ckpt["learner"])
        self.state = TrainState(**ckpt["state"])
        self.state.needs_reset = True
        self.rewards.expectation = ShiftExpectation(**ckpt["shift_expectation"])
        self._recent_grasps.extend(ckpt["recent_grasps"])
        restore_rng_state(ckpt["rng"], self.rng)
        self.commits = list(ckpt.get("commits", []))
        self.computes = list(ckpt.get("computes", []))
        _truncate_log(self.log_path, self.state.actions)

    def _prepare_run_dir(self, resume: bool) -> None:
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
        if self.checkpoint_path.exists() or self.log_path.exists():
            raise FileExistsError(
                f"{self.run_dir} already holds a run; pass --resume to continue it or choose another --out"
            )
        self.run_dir.mkdir(parents=True, exist_ok=True)
        config_path.write_text(json.dumps(self.config.model_dump(mode="json"), indent=2))

    def summary(self) -> dict[str, Any]:
        """Counters and rolling figures of the run so far."""
        return {
            "actions": self.state.actions,
            "episodes": self.state.episodes,
            "rolling_grasp_success": self.rolling_grasp_success,
            "updates": self.learner.updates,
            "replay": len(self.replay),
        }


def snapshot_name(actions: int) -> str:
    """File name of the model snapshot kept after ``actions`` actions."""
    return f"actions-{actions:06d}.pt"


def _observation(heightmaps: Heightmaps) -> Observation:
    return Observation(color=heightmaps.color, valid=heightmaps.valid, depth=heightmaps.depth)


def stored_heightmaps(
    color: np.ndarray, valid: np.ndarray, depth: np.ndarray, config: TrainConfig
) -> Heightmaps:
    """A replayed observation as heightmaps on the run's grid."""
    return Heightmaps(color=color, valid=valid, depth=depth, spec=config.heightmap)


def network_inputs(
    color: np.ndarray, valid: np.ndarray, depth: np.ndarray, config: TrainConfig
) -> tuple[np.ndarray, np.ndarray]:
    """The (colour, depth) network inputs of a replayed observation."""
    hm = stored_heightmaps(color, valid, depth, config)
    return hm.color_input(), hm.depth_input()


def _truncate_log(path: Path, actions: int) -> None:
    """Drop log lines of actions after the checkpoint, so the resumed log stays continuous."""
    if not path.exists():
        return
    kept = [
        line
        for line in path.read_text().splitlines()
        if line.strip() and json.loads(line)["action"] <= actions
    ]
    path.write_text("".join(line + "\n" for line in kept))
