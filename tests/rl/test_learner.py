"""The TD update can fit: a fixed mini-batch is overfit (loss falls by 10x in 200 steps)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from adqn.perception.grid import HeightmapSpec
from adqn.perception.heightmap import Heightmaps
from adqn.rl.config import make_train_config
from adqn.rl.learner import QLearner
from adqn.rl.replay import Batch
from tests.rl.conftest import q_tolerance, tiny_overrides


def _batch(rng: np.random.Generator, n: int, spec: HeightmapSpec) -> tuple[Batch, list[Heightmaps]]:
    h, w = spec.shape
    maps = []
    for _ in range(n):
        depth = np.zeros((h, w), np.float32)
        r, c = rng.integers(8, h - 16, size=2)
        depth[r : r + 8, c : c + 8] = rng.uniform(0.02, 0.08)
        color = rng.integers(0, 255, size=(h, w, 3), dtype=np.uint8)
        maps.append(Heightmaps(color=color, valid=np.ones((h, w), bool), depth=depth, spec=spec))
    batch = Batch(
        indices=np.arange(n),
        color=np.stack([m.color for m in maps]),
        valid=np.stack([m.valid for m in maps]),
        depth=np.stack([m.depth for m in maps]),
        primitive=rng.integers(0, 2, n).astype(np.int8),
        rotation=rng.integers(0, 16, n).astype(np.int16),
        row=rng.integers(0, h, n).astype(np.int16),
        col=rng.integers(0, w, n).astype(np.int16),
        reward=rng.uniform(0, 1, n).astype(np.float32),
        next_max_q=rng.uniform(0, 1, n).astype(np.float32),
        done=np.zeros(n, bool),
        next_obs_id=np.full(n, -1, np.int64),
        demonstrated=np.zeros(n, bool),
    )
    return batch, maps


def test_fixed_minibatch_is_overfit() -> None:
    config = make_train_config(
        "cpu", "adqn", **tiny_overrides(learning_rate=1e-3, grasp_symmetry_labels=False)
    )
    learner = QLearner(config.network, config)
    batch, maps = _batch(np.random.default_rng(0), 4, config.heightmap)
    losses = [learner.update(batch, maps) for _ in range(200)]
    assert losses[-1] < losses[0] / 10, f"loss went from {losses[0]:.4f} to {losses[-1]:.4f}"


def test_q_maps_cover_every_rotation_and_pixel() -> None:
    config = make_train_config("cpu", "adqn", **tiny_overrides())
    learner = QLearner(config.network, config)
    _, maps = _batch(np.random.default_rng(1), 1, config.heightmap)
    q = learner.q_maps(maps[0])
    assert q.shift_q.shape == (16, 64, 64) and q.grasp_q.shape == (16, 64, 64)
    assert np.isfinite(q.shift_q).all() and np.isfinite(q.grasp_q).all()


def test_the_trained_cell_is_the_cell_the_policy_reads() -> None:
    # executed_q reads the same rotated-frame cell the loss trains; q_maps is what the policy picks from.
    # At rotations 0 and 4 (0 and 90 deg) the resampling is exact, so the two must agree.
    config = make_train_config("cpu", "adqn", **tiny_overrides())
    learner = QLearner(config.network, config)
    batch, maps = _batch(np.random.default_rng(2), 4, config.heightmap)
    batch = replace(batch, rotation=np.array([0, 4, 4, 0], np.int16))
    q = learner.q_maps(maps[0])
    # Four actions on the first observation.
    executed = learner.executed_q(batch, [maps[0]] * 4)
    # One forward of 4 rotated inputs against one of 16: they differ by the precision's rounding only.
    scale = float(max(np.abs(q.shift_q).max(), np.abs(q.grasp_q).max()))
    tolerance = q_tolerance(learner.compute.precision, scale)
    for i in range(4):
        head = q.grasp_q if batch.primitive[i] == 1 else q.shift_q
        expected = head[batch.rotation[i], batch.row[i], batch.col[i]]
        assert executed[i] == pytest.approx(expected, abs=tolerance)
