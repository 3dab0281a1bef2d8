"""The pick-loop pictures, drawn from a hand-made timeline: sizes, content, and the rate they plot."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from adqn.pickloop.figures import (
    figure_paths,
    plot_rate,
    plot_timeline,
    rate_between_cycles,
    rate_curve,
    write_figures,
)
from adqn.pickloop.timeline import CycleRecord, Outcome, Timeline
from tests.pickloop.test_timeline import observe, pick


def hand_made() -> Timeline:
    """Three cycles: a pick (4.26 s), a miss (the same phases), a pick whose observation ran
    beside the release before it."""
    timeline = Timeline()
    for index, outcome, clear_from in (
        (0, Outcome.PICKED, 0.4),
        (1, Outcome.MISSED, 0.4),
    ):
        timeline.add(CycleRecord(index=index, phases=observe() + pick(clear_from), outcome=outcome))
    at, overlapped = timeline.cursor - 0.85, []
    for phase in observe():
        overlapped.append(replace(phase, start=at))
        at += phase.duration
    timeline.add(CycleRecord(index=2, phases=overlapped + pick(None), outcome=Outcome.PICKED))
    return timeline


def test_the_rate_curve_is_picks_over_cell_time() -> None:
    curve = rate_curve(hand_made())
    cycle = 0.85 + 3.41
    assert curve.t_cell == pytest.approx([cycle, 2 * cycle, 3 * cycle])
    assert list(curve.picks) == [1, 1, 2]
    assert curve.serial_per_hour == pytest.approx([3600 / cycle, 3600 / (2 * cycle), 2 * 3600 / (3 * cycle)])
    # Cycle 2's capture and compute (0.85 s) ran beside the carry and release before it.
    assert curve.t_pipelined == pytest.approx([cycle, 2 * cycle, 3 * cycle - 0.85])
    assert (curve.pipelined_per_hour >= curve.serial_per_hour).all()


def test_both_pictures_are_drawn_beside_the_report(tmp_path: Path) -> None:
    report = tmp_path / "runs" / "seed0.json"
    paths = write_figures(hand_made(), report, title="heuristic")
    assert paths == figure_paths(report)
    assert paths.timeline.name == "seed0-timeline.png" and paths.rate.name == "seed0-rate.png"
    timeline, rate = cv2.imread(str(paths.timeline)), cv2.imread(str(paths.rate))
    assert timeline is not None and timeline.shape == (550, 1000, 3)
    assert rate is not None and rate.shape == (450, 800, 3)
    # Each phase has its own colour: the bars hold many distinct non-grey colours.
    pixels = timeline.reshape(-1, 3).astype(int)
    coloured = pixels[np.ptp(pixels, axis=1) > 40]
    assert len(np.unique(coloured // 16, axis=0)) >= 8


def test_an_empty_timeline_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no cycle"):
        plot_timeline(Timeline(), tmp_path / "t.png")
    with pytest.raises(ValueError, match="no cycle"):
        plot_rate(Timeline(), tmp_path / "r.png")


def test_between_picks_the_rate_falls_as_one_over_t() -> None:
    points = rate_between_cycles(np.array([10.0, 20.0]), np.array([1, 1]), samples=11)
    assert points[0] == pytest.approx([0.0, 0.0])
    assert points[1:10, 1] == pytest.approx(0.0)  # before the first cycle ends nothing is picked
    assert points[10] == pytest.approx([10.0, 360.0])
    assert points[-1] == pytest.approx([20.0, 180.0])
    assert np.all(np.diff(points[10:, 1]) < 0)
