"""Vanilla Q-learning: each transition is learned from once, alone, when its target is known, and no target
network is kept or used."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from adqn.perception.heightmap import Heightmaps
from adqn.rl.config import Q_LEARNING, make_train_config
from adqn.rl.learner import QLearner
from adqn.rl.replay import Batch, ReplayBuffer, StoredObservation
from adqn.rl.updates import Updates
from tests.rl.conftest import tiny_overrides


def _overrides() -> dict[str, object]:
    """The tiny run's settings without the replay settings Q-learning fixes itself."""
    return {k: v for k, v in tiny_overrides().items() if k not in Q_LEARNING}


def _observation(rng: np.random.Generator, shape: tuple[int, int]) -> StoredObservation:
    depth = np.zeros(shape, np.float32)
    r, c = rng.integers(8, shape[0] - 16, size=2)
    depth[r : r + 8, c : c + 8] = rng.uniform(0.02, 0.08)
    color = rng.integers(0, 255, size=(*shape, 3), dtype=np.uint8)
    return StoredObservation(color=color, valid=np.ones(shape, bool), depth=depth)


def test_the_preset_is_vanilla_q_learning_and_impossible_settings_are_refused() -> None:
    for preset in ("cpu", "paper"):  # the paper preset's replay of 500,000 and batch of 64 give way
        config = make_train_config(preset, "q-learning")
        assert {key: getattr(config, key) for key in Q_LEARNING} == Q_LEARNING
        assert not config.keeps_target and not config.network.attention
        assert config.primitives == ("shift", "grasp")
    assert make_train_config("cpu", "dqn").keeps_target
    for impossible in ({"batch_size": 4}, {"bootstrap": "target"}, {"replay_capacity": 1000}):
        with pytest.raises(ValueError, match=r"method 'q-learning' .* no replay and no target network"):
            make_train_config("cpu", "q-learning", **impossible)


def test_no_target_network_is_kept_or_used() -> None:
    config = make_train_config("cpu", "q-learning", **_overrides())
    learner = QLearner(config.network, config)
    assert learner.target is None
    assert "target" not in learner.state_dict()
    with pytest.raises(ValueError, match="keeps no target network"):
        learner.sync_target()
    rng = np.random.default_rng(0)
    obs = _observation(rng, config.heightmap.shape).heightmaps(config.heightmap)
    with pytest.raises(ValueError, match="keeps no target network"):
        learner.q_maps(obs, network="target")
    # A resumed learner restores from the same entries.
    QLearner(config.network, config).load_state_dict(learner.state_dict())


def test_each_update_uses_exactly_the_latest_transition(tmp_path: Path) -> None:
    config = make_train_config("cpu", "q-learning", **_overrides())
    learner = QLearner(config.network, config)
    replay = ReplayBuffer(tmp_path / "replay", config.replay_capacity)
    rng = np.random.default_rng(1)
    updates = Updates(config, learner, replay, rng)
    seen: list[Batch] = []
    real_update = learner.update

    def recording(batch: Batch, states: list[Heightmaps]) -> float:
        seen.append(batch)
        return real_update(batch, states)

    learner.update = recording  # type: ignore[method-assign]
    shape = config.heightmap.shape

    def act(step: int, obs_id: int) -> int:
        return replay.add(
            obs_id=obs_id,
            primitive=step % 2,
            rotation=step,
            row=10,
            col=20 + step,
            reward=0.1 * step,
            step=step,
        )

    # Step 0: the first action waits for its s'; nothing to learn from yet.
    pending = act(0, replay.add_observation(_observation(rng, shape)))
    assert updates.learn() is None and not seen
    # Steps 1 and 2: s' completes the previous action, which alone is learned from, with its stored value.
    for step in (1, 2):
        obs_id = replay.add_observation(_observation(rng, shape))
        replay.complete(pending, next_obs_id=obs_id, next_max_q=0.5 + step)
        before = {k: v.clone() for k, v in learner.online.state_dict().items()}
        pending = act(step, obs_id)
        assert updates.learn() is not None
        assert len(seen) == step
        batch = seen[-1]
        assert len(batch.indices) == 1
        assert batch.rotation[0] == step - 1 and batch.reward[0] == pytest.approx(0.1 * (step - 1))
        assert batch.next_max_q[0] == pytest.approx(0.5 + step) and not batch.done[0]
        assert any(not torch.equal(before[k], v) for k, v in learner.online.state_dict().items())
    # Step 3 clears the table: the completed step 2, then the terminal step 3 itself, once each.
    obs_id = replay.add_observation(_observation(rng, shape))
    replay.complete(pending, next_obs_id=obs_id, next_max_q=0.25)
    replay.terminate(act(3, obs_id))
    updates.learn()
    assert [int(b.rotation[0]) for b in seen[2:]] == [2, 3]
    assert bool(seen[-1].done[0]) and seen[-1].next_max_q[0] == 0.0
    # Nothing new: no update, and no transition is ever learned from twice.
    assert updates.learn() is None and len(seen) == 4
    assert learner.updates == 4
    # A resumed run carries on from the newest transition learned.
    resumed = Updates(config, learner, replay, rng)
    resumed.load_state_dict(updates.state_dict())
    assert resumed.learn() is None and len(seen) == 4
