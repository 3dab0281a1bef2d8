"""The shift/grasp Q-scale figure and the training log's blocks of shift use."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from adqn.rl.curve import learning_blocks
from adqn.rl.q_scale import head_values, plot_q_scale


def _records(n: int, *, best: bool) -> list[dict[str, object]]:
    rng = np.random.default_rng(0)
    out: list[dict[str, object]] = []
    for i in range(n):
        shift = i % 4 == 0
        record: dict[str, object] = {
            "action": i + 1,
            "primitive": "shift" if shift else "grasp",
            "reward": 0.5 if shift and i % 8 == 0 else (-0.25 if shift else float(i % 3 == 0)),
            "success": (not shift) and i % 3 == 0,
            "q": float(rng.normal(1.0, 0.2)),
            "max_shift_q": float(rng.normal(3.0, 0.3)),
            "max_grasp_q": float(rng.normal(2.0, 0.3)),
            "epsilon": 0.1,
            "scene": "packed" if i >= n // 2 else "clutter",
        }
        if best:
            record["best_shift_q"] = float(rng.normal(1.0, 0.2))
            record["best_grasp_q"] = float(rng.normal(1.5, 0.2))
        out.append(record)
    return out


def test_the_best_admissible_q_is_read_where_the_log_has_it() -> None:
    values, field = head_values(_records(40, best=True))
    assert field == "best" and abs(values["grasp"].mean() - 1.5) < 0.2
    values, field = head_values(_records(40, best=False))
    assert field == "max" and abs(values["shift"].mean() - 3.0) < 0.3


def test_the_q_scale_figure_is_a_picture_of_every_run(tmp_path: Path) -> None:
    out = plot_q_scale({"new": _records(90, best=True), "old": _records(30, best=False)}, tmp_path / "q.png")
    image = cv2.imread(str(out))
    assert image is not None and image.shape[0] > 400 and image.std() > 10


def test_blocks_count_rewarded_shifts_and_packed_scenes() -> None:
    blocks = learning_blocks(_records(16, best=True), block=8)
    assert [b.shifts for b in blocks] == [2, 2]
    assert [b.rewarded_shifts for b in blocks] == [1, 1]
    assert [b.packed for b in blocks] == [0.0, 1.0]
