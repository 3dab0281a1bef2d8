"""The replay buffer keeps its capacity, evicts the oldest and survives a restart from disk."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from adqn.rl.replay import ReplayBuffer, StoredObservation


def _obs(value: int) -> StoredObservation:
    color = np.full((8, 8, 3), value % 255, dtype=np.uint8)
    return StoredObservation(
        color=color, valid=np.ones((8, 8), bool), depth=np.full((8, 8), value / 1000, np.float32)
    )


def _fill(buffer: ReplayBuffer, n: int, start: int = 0) -> None:
    for i in range(start, start + n):
        obs_id = buffer.add_observation(_obs(i))
        slot = buffer.add(
            obs_id=obs_id, primitive=i % 2, rotation=i % 16, row=i % 8, col=0, reward=float(i), step=i
        )
        buffer.complete(slot, next_obs_id=obs_id, next_max_q=0.5)


def test_capacity_and_eviction_of_the_oldest(tmp_path: Path) -> None:
    buffer = ReplayBuffer(tmp_path, capacity=5)
    _fill(buffer, 12)
    assert len(buffer) == 5
    rewards = sorted(float(r) for r in buffer.records()["reward"])
    assert rewards == [7.0, 8.0, 9.0, 10.0, 11.0]
    # Observations of evicted transitions are deleted: disk stays bounded too.
    assert len(list((tmp_path / "obs").glob("*.npz"))) == 5


def test_slots_oldest_first_follow_the_ring_after_it_wraps(tmp_path: Path) -> None:
    buffer = ReplayBuffer(tmp_path, capacity=5)
    _fill(buffer, 7)
    slots = buffer.slots_oldest_first()
    batch = buffer.batch(slots)
    assert batch.reward.tolist() == [2.0, 3.0, 4.0, 5.0, 6.0]
    assert buffer.records()["reward"].tolist() == [2.0, 3.0, 4.0, 5.0, 6.0]


def test_samples_are_typed_and_hold_what_was_stored(tmp_path: Path) -> None:
    buffer = ReplayBuffer(tmp_path, capacity=10)
    _fill(buffer, 6)
    batch = buffer.sample(4, np.random.default_rng(0))
    assert batch is not None
    assert batch.color.shape == (4, 8, 8, 3)
    for i in range(4):
        stored = int(batch.reward[i])
        assert batch.color[i, 0, 0, 0] == stored
        assert batch.depth[i, 0, 0] == pytest.approx(stored / 1000, abs=1e-3)
        assert batch.rotation[i] == stored % 16


def test_incomplete_transitions_are_not_sampled(tmp_path: Path) -> None:
    buffer = ReplayBuffer(tmp_path, capacity=10)
    obs_id = buffer.add_observation(_obs(1))
    slot = buffer.add(obs_id=obs_id, primitive=1, rotation=0, row=0, col=0, reward=1.0, step=0)
    assert buffer.sample(4, np.random.default_rng(0)) is None
    buffer.terminate(slot)
    batch = buffer.sample(4, np.random.default_rng(0))
    assert batch is not None and bool(batch.done[0]) and batch.next_max_q[0] == 0.0


def test_survives_restart_and_drops_unflushed_observations(tmp_path: Path) -> None:
    buffer = ReplayBuffer(tmp_path, capacity=8)
    _fill(buffer, 6)
    buffer.flush()
    _fill(buffer, 2, start=6)  # written after the flush: lost with a crash
    reopened = ReplayBuffer(tmp_path, capacity=8)
    assert len(reopened) == 6
    assert sorted(reopened.records()["reward"].tolist()) == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    assert len(list((tmp_path / "obs").glob("*.npz"))) == 6
    _fill(reopened, 1, start=100)
    assert len(reopened) == 7


def test_reopening_with_another_capacity_is_refused(tmp_path: Path) -> None:
    buffer = ReplayBuffer(tmp_path, capacity=8)
    _fill(buffer, 2)
    buffer.flush()
    with pytest.raises(ValueError, match="capacity 8"):
        ReplayBuffer(tmp_path, capacity=16)


def test_demonstrated_transitions_are_flagged_through_a_restart(tmp_path: Path) -> None:
    buffer = ReplayBuffer(tmp_path, capacity=8)
    for i, shown in enumerate([False, True, False]):
        obs_id = buffer.add_observation(_obs(i))
        slot = buffer.add(
            obs_id=obs_id, primitive=0, rotation=0, row=0, col=0, reward=float(i), step=i, demonstrated=shown
        )
        buffer.terminate(slot)
    buffer.flush()
    reopened = ReplayBuffer(tmp_path, capacity=8)
    assert reopened.batch(reopened.slots_oldest_first()).demonstrated.tolist() == [False, True, False]


def test_a_replay_written_before_the_demonstrated_flag_reopens_unflagged(tmp_path: Path) -> None:
    buffer = ReplayBuffer(tmp_path, capacity=8)
    _fill(buffer, 3)
    buffer.flush()
    # The index as runs wrote it before transitions carried the flag.
    old_fields = [name for name in buffer.records().dtype.names or () if name != "demonstrated"]
    index = np.load(tmp_path / "index.npy")
    np.save(tmp_path / "index.npy", index[old_fields].astype([(n, index.dtype[n]) for n in old_fields]))
    reopened = ReplayBuffer(tmp_path, capacity=8)
    batch = reopened.batch(reopened.slots_oldest_first())
    assert batch.reward.tolist() == [0.0, 1.0, 2.0] and not batch.demonstrated.any()
