"""The predictor's Q maps on the tiny model are pinned: the shared forward pass (inputs, rotation, read-back)
gives what it gave before it was shared by the predictor and the learner."""

from __future__ import annotations

from pathlib import Path

import pytest

from adqn.inference.predictor import TorchPredictor
from tests.inference import box_scene, write_checkpoint

# (primitive, rotation, row, col, Q) of the five best actions on box scene 0 seen from two views.
BEST = [
    ("grasp", 1, 26, 19, 3.24418568611145),
    ("grasp", 15, 19, 24, 3.0375983715057373),
    ("grasp", 11, 9, 21, 2.5632619857788086),
    ("grasp", 11, 17, 25, 2.3658084869384766),
    ("grasp", 2, 25, 11, 2.2218639850616455),
]


def test_the_tiny_models_best_actions_are_pinned(tmp_path: Path) -> None:
    write_checkpoint(tmp_path / "run" / "checkpoints" / "latest.pt")
    predictor = TorchPredictor.from_checkpoint(tmp_path / "run")
    result = predictor.predict(box_scene(0, views=2), top_k=5)
    got = [(a.primitive.value, a.rotation, a.row, a.col) for a in result.actions]
    assert got == [b[:4] for b in BEST]
    # Bitwise on the recording machine; other CPUs' kernels may round differently.
    assert [a.score for a in result.actions] == pytest.approx([b[4] for b in BEST], rel=1e-5)
    assert result.shift_q.shape == result.grasp_q.shape == (16, 32, 32)
