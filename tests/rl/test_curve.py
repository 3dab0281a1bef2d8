"""The figures that say whether a run is learning: rolling success, greedy vs explored, Q ranking."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from matplotlib.figure import Figure

from adqn.rl.curve import (
    learning_blocks,
    plot_training_curves,
    ranking_auc,
    rolling_grasp_success,
    training_curve_figure,
)


def grasp(action: int, success: bool, q: float, *, explored: bool = False) -> dict[str, object]:
    return {
        "action": action,
        "primitive": "grasp",
        "success": success,
        "q": q,
        "explored": explored,
        "epsilon": 0.1,
    }


def shift(action: int) -> dict[str, object]:
    return {
        "action": action,
        "primitive": "shift",
        "success": True,
        "q": 0.3,
        "explored": False,
        "epsilon": 0.1,
    }


def test_ranking_auc_is_the_chance_that_a_success_outranks_a_failure() -> None:
    assert ranking_auc([0.9, 0.8], [0.1, 0.2]) == 1.0
    assert ranking_auc([0.1], [0.9]) == 0.0
    assert ranking_auc([0.5, 0.5], [0.5]) == 0.5
    assert ranking_auc([0.3, 0.7], [0.5]) == 0.5
    assert ranking_auc([], [0.5]) is None


def test_blocks_tell_the_greedy_policy_from_exploration() -> None:
    records = [
        grasp(1, True, 0.9),
        grasp(2, False, 0.2, explored=True),
        shift(3),
        grasp(4, True, 0.8),
        grasp(5, False, 0.7),
        grasp(6, True, 0.6, explored=True),
    ]
    first, second = learning_blocks(records, block=3)
    assert (first.first, first.last, first.grasps, first.shifts) == (1, 3, 2, 1)
    assert first.grasp_success == 0.5 and first.greedy_grasps == 1 and first.greedy_success == 1.0
    assert first.q_auc == 1.0 and first.mean_q == pytest.approx(0.55)
    assert second.greedy_grasps == 2 and second.greedy_success == 0.5
    assert second.q_auc == pytest.approx(0.5)  # 0.8 > 0.7 but 0.6 < 0.7


def test_logs_without_the_explored_flag_give_no_greedy_figure() -> None:
    records = [{k: v for k, v in grasp(i, i % 2 == 0, 0.5).items() if k != "explored"} for i in range(1, 5)]
    (block,) = learning_blocks(records, block=10)
    assert block.greedy_grasps is None and block.greedy_success is None and block.grasp_success == 0.5
    with pytest.raises(ValueError, match="at least 1"):
        learning_blocks(records, block=0)


def test_rolling_success_and_the_curve_with_its_greedy_line(tmp_path: Path) -> None:
    records = [grasp(i, i > 2, 0.5, explored=i == 4) for i in range(1, 7)]
    x, y = rolling_grasp_success(records, window=2)
    assert x.tolist() == [1, 2, 3, 4, 5, 6] and y.tolist() == [0.0, 0.0, 0.5, 1.0, 1.0, 1.0]
    x, y = rolling_grasp_success(records, window=2, greedy_only=True)
    assert x.tolist() == [1, 2, 3, 5, 6]
    log = tmp_path / "log.jsonl"
    log.write_text("".join(json.dumps(r) + "\n" for r in records))
    runs = {"adqn": log, "empty": tmp_path / "missing.jsonl"}
    out = plot_training_curves(runs, tmp_path / "curve.png", window=2)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    fig = training_curve_figure(runs, window=2)
    (ax,) = fig.axes
    assert [line.get_label() for line in ax.lines] == ["adqn, all grasps", "adqn, greedy grasps only"]
    # The run without a log is named in the picture, not drawn as an empty curve.
    assert [t.get_text() for t in ax.texts] == ["empty: 0 actions, 0 grasps: a curve needs at least 2 grasps"]
    assert fig.legends and legend_inside(fig, tmp_path / "again.png")


def legend_inside(fig: Figure, out: Path) -> bool:
    """Whether every legend of ``fig`` lies within the saved picture."""
    fig.savefig(out)
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    width, height = fig.canvas.get_width_height()
    for legend in fig.legends:
        box = legend.get_window_extent(renderer)
        if box.x0 < 0 or box.y0 < 0 or box.x1 > width or box.y1 > height:
            return False
    return True


def test_a_run_too_short_for_a_curve_says_so_instead(tmp_path: Path) -> None:
    records = [grasp(i, i % 3 == 0, 0.5) if i % 4 else shift(i) for i in range(1, 13)]
    log = tmp_path / "log.jsonl"
    log.write_text("".join(json.dumps(r) + "\n" for r in records))
    fig = training_curve_figure({"adqn": log}, window=50)
    (ax,) = fig.axes
    assert not ax.lines and not fig.legends
    assert [t.get_text() for t in ax.texts] == [
        "adqn: 12 actions, 9 grasps: a curve needs at least 50 grasps"
    ]
    assert plot_training_curves({"adqn": log}, tmp_path / "curve.png").stat().st_size > 0
