"""Training configuration and its presets.

``paper`` is Table 1 of the paper verbatim and meant for a GPU. ``cpu`` is sized for 2 CPU cores: the same
architecture family with ResNet-18 trunks, a small mini-batch, a replay sized for hours rather than days,
more exploration early on (Table 1's epsilon of 0.01 is nearly greedy from the first action), and the
bootstrap value max_a Q(s', a) stored when s' is first seen instead of recomputed for every replayed
sample (that recomputation is a 16-rotation forward pass per sample). ``fast`` is ``cpu`` with the fast
network (adqn.model.network.FeatureRotationNet): the trunks run once per state, not once per rotation.
Every number here is configuration.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from adqn.model.config import MODEL_PRESETS, ModelConfig
from adqn.perception.grid import HeightmapSpec
from adqn.rl.reward import RewardConfig

Method = Literal["adqn", "vpg", "grasp-only", "dqn", "q-learning"]
PresetName = Literal["cpu", "fast", "paper"]
METHODS: tuple[Method, ...] = ("adqn", "vpg", "grasp-only", "dqn", "q-learning")
# Vanilla online Q-learning (the paper's baseline 3, first half): one TD step on each transition, alone, as
# soon as its target is known; the target's max_a Q(s', a) comes from the online net when s' is seen (no
# target network). The replay is only the hand-over of the transition awaiting s' and the one just
# completed: two slots, never sampled.
Q_LEARNING: dict[str, object] = {
    "batch_size": 1,
    "updates_per_action": 1,
    "min_replay": 1,
    "replay_capacity": 2,
    "bootstrap": "stored",
    "target_sync_every": 1,
}


class EpisodeConfig(BaseModel):
    """How training scenes are made and when an episode ends."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    objects: int = Field(10, ge=1, le=30)
    max_actions: int = Field(30, ge=1, description="reset after this many actions")
    clutter_weight: float = Field(0.6, ge=0.0)
    adhesive_weight: float = Field(0.2, ge=0.0)
    stack_weight: float = Field(0.2, ge=0.0)
    # Packed tray scenes (adqn.sim.packed: blocks flush against each other and the walls, where most
    # objects admit no grasp until something is shifted), drawn from seeds no test or validation case uses.
    packed_weight: float = Field(0.0, ge=0.0, description="weight of packed tray scenes once ramped in")
    packed_ramp_actions: int = Field(
        0, ge=0, description="actions over which packed_weight grows linearly from 0 (0: from the start)"
    )
    max_consecutive_failures: int = Field(
        10, ge=1, description="reset after this many failed actions in a row"
    )
    # Clutter of the procedural shape families' training ranges (adqn.sim.families: plates, dominoes,
    # bars, spheres, cylinders on their side, cups); off by default, so the presets train as before.
    shape_families_weight: float = Field(0.0, ge=0.0, description="weight of shape-family clutter scenes")


SceneKind = Literal["clutter", "adhesive", "stack", "packed", "families"]


class DemonstrationConfig(BaseModel):
    """Actions a privileged oracle (adqn.agents.oracles) takes in place of epsilon-greedy's.

    In packed trays nearly every push the untrained network tries frees nothing, so the replay holds too
    few rewarded shifts to learn from. With probability ``fraction`` (falling linearly to 0 over
    ``until_actions``; 0 keeps it constant) an action in a scene of ``scenes`` is the oracle's: a grasp that
    fits or a push that frees one (``oracle-shift``; ``oracle-grasp`` for grasp-only). The oracle reads
    object poses, but what is stored is only the Q-map cell it chose and what came of it: the network's
    inputs stay heightmaps, and the policy is evaluated without it.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    fraction: float = Field(0.0, ge=0.0, le=1.0, description="probability an action is the oracle's")
    until_actions: int = Field(0, ge=0, description="actions over which fraction falls to 0 (0: constant)")
    scenes: tuple[SceneKind, ...] = ("packed",)
    # DQfD's large-margin loss (Hester et al. 2018): TD learning alone ranks a demonstrated cell above the
    # rest only where its reward says so, and a push that frees a grasp is rewarded less than the grasp it
    # frees, so one rewarded push among thousands of failed ones barely moves the shift head. The margin
    # term asks the demonstrated cell's Q to exceed its rivals at that rotation by ``margin``, weighted by
    # ``margin_weight`` against the TD loss. Rivals "other-head" are the other head's choosable cells: the
    # shift-or-grasp choice. "all" adds the same head's cells farther than ``margin_same_m``; a Q map is
    # smooth over about its features' stride (3 cm in the fast preset), so a margin over nearer cells
    # cannot be met and only fights the TD loss.
    margin: float = Field(0.0, ge=0.0, description="large-margin loss on demonstrated cells (0: off)")
    margin_weight: float = Field(1.0, ge=0.0, description="weight of the margin loss against the TD loss")
    margin_rivals: Literal["other-head", "all"] = "other-head"
    margin_same_m: float = Field(
        0.05, ge=0.0, description="with rivals 'all': same-head cells this close (m) are the same action"
    )

    def probability(self, actions: int, scene: str) -> float:
        """The chance that the next action, after ``actions`` in a ``scene`` scene, is the oracle's."""
        if scene not in self.scenes:
            return 0.0
        if self.until_actions == 0:
            return self.fraction
        return self.fraction * max(0.0, 1.0 - actions / self.until_actions)


class TrainConfig(BaseModel):
    """Everything the trainer needs; built once from a preset plus overrides."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    preset: PresetName = "cpu"
    method: Method = "adqn"
    # The cpu preset steps Adam at 1e-3, Table 1 at 1e-4. On the 1,168 grasps of a 1,500-action cpu run,
    # fitting grasp success from scratch reached a held-out ranking AUC of 0.73 in 300 updates at 1e-3
    # and 0.62 at 1e-4 (benchmarks/replay_fit.py): with one small update per action the cpu budget has
    # no room for the slower rate.
    learning_rate: float = Field(1e-3, gt=0.0)
    # The cpu preset discounts by 0.5 (VPG's value), the paper preset by Table 1's 0.9. With 0.9 the
    # bootstrapped max over 16 x 224 x 224 actions swamps the 0/1 grasp reward: a cpu run at 0.9 had Q
    # near 1 / (1 - 0.9) after 500 actions, and its Q at executed grasps no better than chance at telling
    # successes from failures (BENCHMARKS.md, training run).
    gamma: float = Field(0.5, ge=0.0, lt=1.0)
    batch_size: int = Field(4, ge=1)
    replay_capacity: int = Field(20_000, ge=1)
    updates_per_action: int = Field(1, ge=0)
    min_replay: int = Field(4, ge=1, description="updates start once this many transitions are ready")
    target_sync_every: int = Field(50, ge=1, description="copy the online net to the target every N updates")
    # "stored": max_a Q(s', a) from the online net when s' is first seen; "target": recomputed by the target
    # net for every replayed sample (Algorithm 1 as written; a 16-rotation forward pass per sample).
    bootstrap: Literal["stored", "target"] = "stored"
    # Double DQN (van Hasselt et al. 2016): the bootstrap is the target net's Q at the online net's best
    # action instead of the max of one net, whose max over thousands of cells is biased upwards.
    double_q: bool = False
    # "outcome": mini-batches drawn evenly over grasp successes, grasp failures, rewarded shifts and the
    # other shifts, so rare successful shifts are not drowned; "uniform": every ready transition alike.
    replay_balance: Literal["uniform", "outcome"] = "uniform"
    epsilon_start: float = Field(0.5, ge=0.0, le=1.0)
    epsilon_discount: float = Field(0.98, gt=0.0, le=1.0, description="multiplied in once per episode")
    epsilon_min: float = Field(0.05, ge=0.0, le=1.0)
    max_episodes: int = Field(4000, ge=1)
    grasp_symmetry_labels: bool = Field(True, description="also train yaw + pi with the same target")
    huber_delta: float = Field(1.0, gt=0.0)
    # "auto": bf16 autocast where the CPU computes bf16 natively (AMX, AVX-512 BF16), fp32 elsewhere; resolved
    # once when the learner is built (adqn.rl.learner.resolve_compute) and recorded in the run's checkpoints.
    precision: Literal["auto", "fp32", "bf16"] = "auto"
    channels_last: bool | Literal["auto"] = "auto"
    checkpoint_every: int = Field(25, ge=1, description="actions between checkpoints")
    snapshot_every: int = Field(
        250, ge=0, description="actions between kept model snapshots (checkpoints/actions-N.pt); 0: none"
    )
    seed: int = 0
    episode: EpisodeConfig = EpisodeConfig()
    reward: RewardConfig = RewardConfig()
    demonstrations: DemonstrationConfig = DemonstrationConfig()
    heightmap: HeightmapSpec = HeightmapSpec()
    cameras: tuple[str, ...] = ("overhead", "oblique")
    model: ModelConfig | None = Field(None, description="the network; None takes the preset's")
    remove_picked_objects: bool = Field(
        True, description="training removes a held object instead of carrying it to the bin (same outcome)"
    )
    domain_randomisation: dict[str, float] = Field(
        default_factory=dict,
        description="each episode in a cell drawn anew up to these `adqn eval --perturb` levels (adqn.sim."
        'perturb), e.g. {"camera_mm": 3, "camera_deg": 1, "depth_noise": 2}; empty: off',
    )

    @field_validator("domain_randomisation")
    @classmethod
    def _known_perturbations(cls, value: dict[str, float]) -> dict[str, float]:
        if value:  # the simulator is imported only by a run that randomises
            from adqn.sim.perturb import Perturbation

            Perturbation.from_mapping(value)  # unknown keys and ranges refused with the valid ones
        return value

    @model_validator(mode="after")
    def _consistent(self) -> TrainConfig:
        if self.method == "vpg" and self.reward.kind != "vpg":
            raise ValueError("method 'vpg' trains with the VPG reward: set reward.kind to 'vpg'")
        if self.method != "vpg" and self.reward.kind == "vpg":
            raise ValueError(f"method {self.method!r} uses the paper reward, not the VPG reward")
        if self.snapshot_every % self.checkpoint_every:
            raise ValueError(
                f"snapshot_every ({self.snapshot_every}) must be a multiple of checkpoint_every "
                f"({self.checkpoint_every}): snapshots are taken at checkpoints"
            )
        if self.epsilon_min > self.epsilon_start:
            raise ValueError("epsilon_min must not exceed epsilon_start")
        self._check_margin()
        if self.method == "q-learning":
            self._check_q_learning()
            if self.double_q:
                raise ValueError("double_q needs a target network, which method 'q-learning' does not keep")
        size = self.network.heightmap_size
        if self.heightmap.shape != (size, size):
            raise ValueError(
                f"the heightmap grid is {self.heightmap.shape[0]} x {self.heightmap.shape[1]} pixels but the "
                f"network expects {size} x {size}: change heightmap.resolution or model.heightmap_size"
            )
        return self

    def _check_margin(self) -> None:
        """Refuse a demonstration margin that can never act (no demonstrations, or no rival head)."""
        shown = self.demonstrations
        if shown.margin == 0.0:
            return
        if shown.fraction == 0.0:
            raise ValueError(
                "demonstrations.margin ranks demonstrated actions, and demonstrations.fraction is 0: set a "
                "fraction above 0 or the margin to 0"
            )
        if shown.margin_rivals == "other-head" and len(self.primitives) < 2:
            raise ValueError(
                f"method {self.method!r} has one head, so demonstrations.margin_rivals 'other-head' leaves "
                "the margin no rival: set margin_rivals 'all' or the margin to 0"
            )

    def _check_q_learning(self) -> None:
        """Refuse settings vanilla Q-learning cannot honour (it has no replay and no target network)."""
        wrong = {key: getattr(self, key) for key, value in Q_LEARNING.items() if getattr(self, key) != value}
        if wrong:
            given = ", ".join(f"{key}={value!r}" for key, value in wrong.items())
            needed = ", ".join(f"{key}={Q_LEARNING[key]!r}" for key in wrong)
            raise ValueError(
                f"method 'q-learning' learns from each transition once, as it happens, with no replay and no "
                f"target network: {given} is impossible, it needs {needed}"
            )

    @property
    def keeps_target(self) -> bool:
        """Whether the learner keeps a target network (vanilla Q-learning bootstraps from the online one)."""
        return self.method != "q-learning"

    @property
    def network(self) -> ModelConfig:
        """The network this config trains: the preset's (or ``model``), with attention per method."""
        base = self.model if self.model is not None else MODEL_PRESETS[self.preset]
        return base.model_copy(update={"attention": self.attention})

    @property
    def attention(self) -> bool:
        """Whether the trunks carry CBAM blocks (the VPG, DQN and Q-learning baselines have none)."""
        return self.method in ("adqn", "grasp-only")

    @property
    def primitives(self) -> tuple[str, ...]:
        """Primitives the method may choose."""
        return ("grasp",) if self.method == "grasp-only" else ("shift", "grasp")


PRESETS: dict[str, dict[str, object]] = {
    "cpu": {},
    # The cpu preset's learning with the fast network (trunks once per state, rotations on the features).
    "fast": {"preset": "fast"},
    "paper": {
        "preset": "paper",
        "learning_rate": 1e-4,
        "gamma": 0.9,
        "batch_size": 64,
        "replay_capacity": 500_000,
        "epsilon_start": 0.01,
        "epsilon_discount": 0.95,
        "epsilon_min": 0.0,
        "max_episodes": 4000,
        "bootstrap": "target",
        "precision": "fp32",
        "channels_last": False,
        "min_replay": 64,
    },
}


def make_train_config(preset: str, method: str = "adqn", **overrides: object) -> TrainConfig:
    """The training config of a preset for a method, with field overrides.

    Raises:
        ValueError: for an unknown preset or method, or an impossible combination.
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose one of {sorted(PRESETS)}")
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {list(METHODS)}")
    values: dict[str, object] = {**PRESETS[preset], "method": method}
    if method == "vpg":
        values["reward"] = RewardConfig(kind="vpg")
    if method == "q-learning":
        values.update(Q_LEARNING)
    values.update(overrides)
    return TrainConfig.model_validate(values)


def epsilon_at(config: TrainConfig, episode: int) -> float:
    """Exploration rate after ``episode`` completed episodes (Table 1: start times discount^episode)."""
    return max(config.epsilon_min, config.epsilon_start * config.epsilon_discount**episode)
