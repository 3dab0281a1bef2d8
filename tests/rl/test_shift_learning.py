"""What training for packed clutter adds: packed scenes ramped in, shifts credited for enabling a grasp,
Double DQN bootstraps, and mini-batches balanced over outcomes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pydantic
import pytest

from adqn.cli.main import main
from adqn.eval.cases import PACKED_CASES_DIR, VALIDATION_CASES_DIR, read_index
from adqn.perception.grid import HeightmapSpec
from adqn.policy import double_q_value
from adqn.rl.collect import TRAINING_PACKED_SEED_FLOOR, Collector, scene_weights
from adqn.rl.config import make_train_config
from adqn.rl.replay import ReplayBuffer, StoredObservation
from adqn.rl.reward import RewardConfig, RewardModel
from adqn.sim.env import SimEnv
from adqn.sim.scene import Scene
from hardware.config import CellConfig
from tests.rl.conftest import tiny_overrides


def test_packed_scenes_ramp_in_over_the_configured_actions() -> None:
    config = make_train_config(
        "cpu", "adqn", episode={"packed_weight": 1.0, "packed_ramp_actions": 1000}, heightmap={}
    )
    assert scene_weights(config, 0)[3] == 0.0
    halfway, done, later = (scene_weights(config, n)[3] for n in (500, 1000, 5000))
    assert halfway == pytest.approx(0.5 / 1.5)
    assert done == later == pytest.approx(0.5)
    assert scene_weights(make_train_config("cpu", "adqn"), 10_000)[3] == 0.0  # off by default


class _RecordingEnv:
    """Records the scenes the collector asks for (nothing else is used here)."""

    def __init__(self) -> None:
        self.resets: list[tuple[str, int]] = []

    def reset(self, *, kind: str, objects: int, seed: int) -> None:
        self.resets.append((kind, seed))


def test_packed_training_seeds_stay_clear_of_every_evaluation_seed(tmp_path: Path) -> None:
    config = make_train_config(
        "cpu",
        "adqn",
        episode={"clutter_weight": 1.0, "adhesive_weight": 0.0, "stack_weight": 0.0, "packed_weight": 3.0},
    )
    env = _RecordingEnv()
    collector = Collector(
        config,
        env,  # type: ignore[arg-type]
        ReplayBuffer(tmp_path, 10),
        RewardModel(config.reward),
        np.random.default_rng(0),
    )
    for _ in range(200):
        collector._new_episode()
    kinds = {kind for kind, _ in env.resets}
    assert kinds == {"clutter", "packed"}
    assert min(seed for kind, seed in env.resets if kind == "packed") >= TRAINING_PACKED_SEED_FLOOR
    evaluation_seeds = {
        entry.seed
        for folder in (PACKED_CASES_DIR, VALIDATION_CASES_DIR)
        for entry in read_index(folder).cases
    }
    assert max(evaluation_seeds) < TRAINING_PACKED_SEED_FLOOR


def test_a_shift_earns_only_when_it_makes_a_grasp_possible() -> None:
    rewards = RewardModel(RewardConfig(shift_credit="enables-grasp"))
    assert rewards.enabling_shift(scene_changed=True, graspable_before=1, graspable_after=2) == 0.5
    assert rewards.enabling_shift(scene_changed=True, graspable_before=2, graspable_after=2) == -0.25
    assert rewards.enabling_shift(scene_changed=False, graspable_before=1, graspable_after=1) == -0.25


def test_double_q_reads_the_target_at_the_online_argmax() -> None:
    depth = np.full((8, 8), 0.05, dtype=np.float32)  # every cell holds an object: every cell is allowed
    online_shift, online_grasp = np.zeros((2, 8, 8)), np.zeros((2, 8, 8))
    online_grasp[1, 3, 4] = 5.0  # the online net's best action
    target_shift, target_grasp = np.full((2, 8, 8), 9.0), np.full((2, 8, 8), 9.0)
    target_grasp[1, 3, 4] = 0.7
    value = double_q_value((online_shift, online_grasp), (target_shift, target_grasp), depth)
    assert value == pytest.approx(0.7)  # not the target's own max (9)


def test_double_q_is_refused_without_a_target_network() -> None:
    with pytest.raises(pydantic.ValidationError, match="double_q needs a target network"):
        make_train_config("cpu", "q-learning", double_q=True)


def _replay_with(tmp_path: Path, groups: list[tuple[int, float]]) -> ReplayBuffer:
    replay = ReplayBuffer(tmp_path / "replay", len(groups))
    spec = HeightmapSpec(x_min=0.0, x_max=0.016, y_min=0.0, y_max=0.016, resolution=0.002)
    obs = StoredObservation(
        color=np.zeros((*spec.shape, 3), np.uint8),
        valid=np.ones(spec.shape, bool),
        depth=np.zeros(spec.shape, np.float32),
    )
    for step, (primitive, reward) in enumerate(groups):
        slot = replay.add(
            obs_id=replay.add_observation(obs),
            primitive=primitive,
            rotation=0,
            row=0,
            col=0,
            reward=reward,
            step=step,
        )
        replay.terminate(slot)
    return replay


def test_outcome_balance_draws_rare_successful_shifts_as_often_as_common_failures(tmp_path: Path) -> None:
    # 97 failed grasps, one success, one rewarded shift, one useless shift.
    replay = _replay_with(tmp_path, [(1, 0.0)] * 97 + [(1, 1.0), (0, 0.5), (0, -0.25)])
    rng = np.random.default_rng(0)
    drawn = [replay.sample(1, rng, balance="outcome") for _ in range(2000)]
    rewarded_shifts = sum(1 for b in drawn if b is not None and b.primitive[0] == 0 and b.reward[0] > 0)
    failed_grasps = sum(1 for b in drawn if b is not None and b.primitive[0] == 1 and b.reward[0] <= 0)
    assert 400 < rewarded_shifts < 600 and 400 < failed_grasps < 600
    uniform = [replay.sample(1, rng) for _ in range(2000)]
    assert sum(1 for b in uniform if b is not None and b.primitive[0] == 0 and b.reward[0] > 0) < 60
    with pytest.raises(ValueError, match="'uniform' or 'outcome'"):
        replay.sample(1, rng, balance="prioritised")


def test_the_cell_counts_graspable_objects_as_the_packed_suite_recorded() -> None:
    entries = read_index(PACKED_CASES_DIR).cases[:3]
    env = SimEnv(CellConfig(), HeightmapSpec(), split="test", seed=0)
    try:
        for entry in entries:
            env.reset(scene=Scene.load(PACKED_CASES_DIR / entry.file))
            assert env.graspable_count() == entry.graspable_at_start, entry.name
    finally:
        env.close()


@pytest.mark.slow
def test_a_packed_run_with_every_option_trains_in_the_cell(tmp_path: Path) -> None:
    overrides = tiny_overrides(
        double_q=True,
        replay_balance="outcome",
        reward={"shift_credit": "enables-grasp"},
        episode={
            "objects": 3,
            "max_actions": 3,
            "packed_weight": 1.0,
            "clutter_weight": 0.0,
            "adhesive_weight": 0.0,
            "stack_weight": 0.0,
        },
        epsilon_start=1.0,
        epsilon_min=1.0,
    )
    flags = [arg for key, value in overrides.items() for arg in ("--set", f"{key}={json.dumps(value)}")]
    run = tmp_path / "run"
    assert (
        main(["train", "--preset", "fast", "--out", str(run), "--max-actions", "4", "--no-progress", *flags])
        == 0
    )
    log = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    assert len(log) == 4
    for record in log:
        if record["primitive"] == "shift":
            assert record["reward"] in (0.5, -0.25)
