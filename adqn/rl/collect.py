"""Collection: acting in the simulated cell and storing what happened as replay transitions.

The collector owns the episode counters and the transition still waiting for its s'. It never learns:
it reads Q maps from the learner's online network and writes observations and transitions to the replay.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, get_args, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from adqn.actions import Action, Primitive
from adqn.model.qmaps import QMaps
from adqn.perception.heightmap import Heightmaps
from adqn.policy import (
    AllowedMaps,
    QChoice,
    double_q_value,
    epsilon_greedy,
    restrict_to_objects,
    state_value,
    to_action,
)
from adqn.rl.config import SceneKind, TrainConfig
from adqn.rl.replay import StoredObservation
from adqn.rl.reward import RewardModel
from hardware.plans import Phase
from hardware.types import RGBDFrame

if TYPE_CHECKING:
    from adqn.rl.demonstrations import Demonstrator


class RewardedOutcome(Protocol):
    """What a primitive's reward is computed from (read-only): a step's outcome, or an actor's report of
    one (:class:`adqn.distributed.episode.ActedStep`)."""

    @property
    def success(self) -> bool: ...
    @property
    def scene_changed(self) -> bool: ...
    @property
    def dx(self) -> float | None: ...


class StepOutcome(RewardedOutcome, Protocol):
    """What the environment reports after one primitive (read-only)."""

    @property
    def objects_left(self) -> int: ...
    @property
    def objects_lost(self) -> int: ...
    @property
    def sim_time(self) -> float: ...
    @property
    def phases(self) -> Sequence[Phase]: ...  # the timed phases of its motion, for the recordings


class TransitionSink(Protocol):
    """Where the collector writes observations and transitions: the run's replay, or (in an actor of
    :mod:`adqn.distributed`) the episode it will send to the learner's replay."""

    def add_observation(self, obs: StoredObservation) -> int: ...
    def add(
        self,
        *,
        obs_id: int,
        primitive: int,
        rotation: int,
        row: int,
        col: int,
        reward: float,
        step: int,
        demonstrated: bool = False,
    ) -> int: ...
    def complete(self, slot: int, *, next_obs_id: int, next_max_q: float) -> None: ...
    def terminate(self, slot: int) -> None: ...


class QSource(Protocol):
    """What acting needs of a network: the Q maps of an observation (the learner, or a policy snapshot)."""

    def q_maps(self, heightmaps: Heightmaps) -> QMaps: ...


def reward_for(rewards: RewardModel, primitive: Primitive, outcome: RewardedOutcome) -> float:
    """The reward of a primitive's outcome (a shift's also moves the running expectation E(r))."""
    if primitive is Primitive.GRASP:
        return rewards.grasp(outcome.success)
    return rewards.shift(dx=outcome.dx, scene_changed=outcome.scene_changed)


@runtime_checkable
class TargetQSource(Protocol):
    """A Q source that also keeps a target network (Double DQN's bootstrap needs both)."""

    def q_maps(self, heightmaps: Heightmaps) -> QMaps: ...
    def target_q_maps(self, heightmaps: Heightmaps) -> QMaps: ...


@runtime_checkable
class GraspCounting(Protocol):
    """An environment that can say how many objects admit a grasp (privileged; for shaped rewards)."""

    def graspable_count(self) -> int: ...


@runtime_checkable
class FrameKeeping(Protocol):
    """An environment that keeps the camera frames of its last observation (for training recordings)."""

    @property
    def last_frames(self) -> list[RGBDFrame]: ...


# Packed training scenes are procedural blocks, the same for both object splits, so a seed of a packed
# test or validation case (all below 100,000) would rebuild that case: training seeds start above.
TRAINING_PACKED_SEED_FLOOR = 1_000_000
SCENE_KINDS: tuple[str, ...] = get_args(SceneKind)


def scene_weights(config: TrainConfig, actions: int) -> NDArray[np.float64]:
    """The probability of each of SCENE_KINDS for an episode starting after ``actions`` actions."""
    ep = config.episode
    ramp = 1.0 if ep.packed_ramp_actions == 0 else min(1.0, actions / ep.packed_ramp_actions)
    weights = np.array(
        [
            ep.clutter_weight,
            ep.adhesive_weight,
            ep.stack_weight,
            ep.packed_weight * ramp,
            ep.shape_families_weight,
        ]
    )
    return weights / weights.sum()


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
    scene_kind: str = ""  # the current episode's scene kind (clutter, adhesive, stack, packed)


@dataclass(frozen=True)
class Seen:
    """One observation s_t, stored, with the online network's Q maps of it.

    ``allowed`` holds those maps restricted to the cells the policy may choose
    (:func:`adqn.policy.restrict_to_objects`), computed once: the bootstrap, the choice and the log all
    read them.
    """

    heightmaps: Heightmaps
    q: QMaps
    obs_id: int
    allowed: AllowedMaps


@dataclass(frozen=True)
class Step:
    """One executed action a_t, what came of it and its reward (already stored as a transition)."""

    action: Action
    outcome: StepOutcome
    reward: float
    started: float  # time.monotonic() when the environment began the action


class Collector:
    """Acts in ``env`` and stores transitions in ``replay``; ``rng`` is the run's one generator.

    ``demonstrator``: where the run takes demonstrations, the oracle that stands in for epsilon-greedy in
    some actions (:mod:`adqn.rl.demonstrations`).
    """

    def __init__(
        self,
        config: TrainConfig,
        env: TrainingEnv,
        replay: TransitionSink,
        rewards: RewardModel,
        rng: np.random.Generator,
        *,
        demonstrator: Demonstrator | None = None,
    ) -> None:
        self.config = config
        self.demonstrator = demonstrator
        self.env = env
        self.replay = replay
        self.rewards = rewards
        self.rng = rng
        self.state = TrainState()
        self._pending_slot: int | None = None

    def observe(self, learner: QSource) -> Seen:
        """Observe s_t, store it, and complete the previous transition with max_a Q(s_t, a)."""
        if self.state.needs_reset:
            self._new_episode()
        heightmaps = self.env.observe()
        q = learner.q_maps(heightmaps)
        obs_id = self.replay.add_observation(StoredObservation.of(heightmaps))
        seen = Seen(
            heightmaps=heightmaps,
            q=q,
            obs_id=obs_id,
            allowed=restrict_to_objects(q.shift_q, q.grasp_q, heightmaps.depth),
        )
        if self._pending_slot is not None:
            value = self._bootstrap(learner, seen)
            self.replay.complete(self._pending_slot, next_obs_id=obs_id, next_max_q=value)
            self._pending_slot = None
        return seen

    def _bootstrap(self, learner: QSource, seen: Seen) -> float:
        """max_a Q(s', a) of the online net, or with ``double_q`` the target net's Q at its argmax."""
        primitives = self.config.primitives
        q, depth = seen.q, seen.heightmaps.depth
        if not self.config.double_q:
            return state_value(q.shift_q, q.grasp_q, depth, primitives=primitives, allowed=seen.allowed)
        if not isinstance(learner, TargetQSource):
            raise TypeError("double_q needs a Q source with a target network (target_q_maps)")
        target = learner.target_q_maps(seen.heightmaps)
        return double_q_value(
            (q.shift_q, q.grasp_q),
            (target.shift_q, target.grasp_q),
            depth,
            primitives=primitives,
            allowed=seen.allowed,
        )

    def episode_over(self) -> bool:
        """Whether the scene is cleared or the episode's action or failure budget is spent."""
        ep = self.config.episode
        return (
            self.env.objects_left == 0
            or self.state.episode_actions >= ep.max_actions
            or self.state.consecutive_failures >= ep.max_consecutive_failures
        )

    def choose(self, seen: Seen, epsilon: float) -> QChoice:
        """a_t: the demonstrator's cell when it takes this action, else epsilon-greedy over the Q maps."""
        if self.demonstrator is not None:
            shown = self.demonstrator.choose(
                seen.heightmaps, seen.q, actions=self.state.actions, scene=self.state.scene_kind, rng=self.rng
            )
            if shown is not None:
                return shown
        primitives = self.config.primitives
        if self.config.method == "dqn":
            # Baseline 3: the primitive is drawn at random; only the pixel and yaw are learned.
            primitives = (str(self.rng.choice(["shift", "grasp"])),)
        q = seen.q
        return epsilon_greedy(
            q.shift_q,
            q.grasp_q,
            seen.heightmaps.depth,
            epsilon=epsilon,
            rng=self.rng,
            primitives=primitives,
            allowed=seen.allowed,
        )

    def act(self, choice: QChoice, seen: Seen) -> Step:
        """Execute ``choice`` in the environment, reward it and store the transition."""
        cfg = self.config
        action = to_action(
            choice, seen.heightmaps.depth, cfg.heightmap, num_rotations=cfg.network.num_rotations
        )
        wall0 = time.monotonic()
        if cfg.reward.shift_credit == "enables-grasp" and action.primitive is Primitive.SHIFT:
            outcome, reward = self._credited_shift(action)
        else:
            outcome = self.env.step(action)
            reward = reward_for(self.rewards, action.primitive, outcome)
        slot = self.replay.add(
            obs_id=seen.obs_id,
            primitive=1 if action.primitive is Primitive.GRASP else 0,
            rotation=action.rotation,
            row=action.row,
            col=action.col,
            reward=reward,
            step=self.state.actions,
            demonstrated=choice.demonstrated,
        )
        if outcome.objects_left == 0:
            self.replay.terminate(slot)
        else:
            self._pending_slot = slot
        return Step(action=action, outcome=outcome, reward=reward, started=wall0)

    def _credited_shift(self, action: Action) -> tuple[StepOutcome, float]:
        """Execute a shift and reward it by whether it made a grasp possible (privileged counts)."""
        env = self.env
        if not isinstance(env, GraspCounting):
            raise TypeError("shift_credit 'enables-grasp' needs an environment that counts graspable objects")
        before = env.graspable_count()
        outcome = self.env.step(action)
        reward = self.rewards.enabling_shift(
            scene_changed=outcome.scene_changed,
            graspable_before=before,
            graspable_after=env.graspable_count(),
        )
        return outcome, reward

    def count(self, step: Step) -> None:
        """Advance the counters past ``step`` (a lost object ends the episode)."""
        self.state.actions += 1
        self.state.episode_actions += 1
        failed = not step.outcome.success
        self.state.consecutive_failures = self.state.consecutive_failures + 1 if failed else 0
        if step.outcome.objects_lost > 0:
            self.state.needs_reset = True

    def end_episode(self) -> None:
        """End the scene's last transition: it has no s' (the next scene is another state)."""
        if self._pending_slot is not None:
            self.replay.terminate(self._pending_slot)
            self._pending_slot = None

    def _new_episode(self) -> None:
        ep = self.config.episode
        kind = str(self.rng.choice(SCENE_KINDS, p=scene_weights(self.config, self.state.actions)))
        floor = TRAINING_PACKED_SEED_FLOOR if kind == "packed" else 0
        seed = int(self.rng.integers(floor, 2**31 - 1))
        self.state.scene_kind = kind
        self.env.reset(kind=kind, objects=ep.objects, seed=seed)
        self.end_episode()
        self.state.episodes += 1
        self.state.episode_actions = 0
        self.state.consecutive_failures = 0
        self.state.needs_reset = False
