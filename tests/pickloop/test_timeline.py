"""The timeline's serial, executed and bound totals; the view test; the motion timer."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest

from adqn.pickloop import LoopConfig
from adqn.pickloop.timeline import CycleRecord, Outcome, PhaseKind, PhaseRecord, Timeline
from adqn.pickloop.timing import MotionTimer, ViewGuard
from hardware.config import CellConfig, MotionLimits
from hardware.pybullet.cell import SimCell, build_sim_cell

C, K, M, G = PhaseKind.CAPTURE, PhaseKind.COMPUTE, PhaseKind.MOTION, PhaseKind.GRIPPER


def observe(inference: float = 0.2) -> list[PhaseRecord]:
    return [
        PhaseRecord("capture", C, 0.1),
        PhaseRecord("perception", K, 0.5),
        PhaseRecord("inference", K, inference),
        PhaseRecord("check", K, 0.05),
    ]


def pick(carry_clear_from: float | None) -> list[PhaseRecord]:
    clear = carry_clear_from is not None
    return [
        PhaseRecord("approach", M, 1.0, bound=0.8),
        PhaseRecord("close", G, 0.5, bound=0.5),
        PhaseRecord("lift", M, 0.7, bound=0.6),
        PhaseRecord("verify", PhaseKind.VERIFY, 0.01),
        PhaseRecord("carry", M, 1.0, bound=0.9, clear_from=carry_clear_from),
        PhaseRecord("release", G, 0.2, bound=0.2, clear_from=0.0 if clear else None),
    ]


def timeline_of(*phase_lists: list[PhaseRecord]) -> Timeline:
    timeline = Timeline()
    for i, phases in enumerate(phase_lists):
        timeline.add(CycleRecord(index=i, phases=phases, outcome=Outcome.PICKED))
    return timeline


def test_phases_run_in_turn_are_placed_one_after_another() -> None:
    timeline = timeline_of(observe() + pick(0.4), observe() + pick(0.4))
    starts = [phase.start for cycle in timeline.cycles for phase in cycle.phases]
    durations = [phase.duration for cycle in timeline.cycles for phase in cycle.phases]
    assert starts == pytest.approx(np.concatenate([[0.0], np.cumsum(durations)[:-1]]))
    totals = timeline.totals()
    serial = 2 * (0.85 + 3.41)
    assert totals.serial == pytest.approx(serial)
    assert totals.pipelined == pytest.approx(serial) and totals.hidden == pytest.approx(0.0)
    assert timeline.ends == pytest.approx([serial / 2, serial])


def test_phases_that_ran_beside_the_motion_keep_their_start_and_move_nothing() -> None:
    first = observe() + pick(0.4)
    timeline = timeline_of(first)
    end = timeline.cursor
    # The next observation was captured 0.6 s into the carry (1.2 s before the cycle ended) and decided
    # on in 0.75 s: it was ready 0.45 s before the release ended.
    at = end - 1.2
    overlapped = [
        replace(phase, start=at + offset) for phase, offset in zip(observe(), (0, 0.1, 0.6, 0.8), strict=True)
    ]
    timeline.add(CycleRecord(index=1, phases=overlapped + pick(0.4), outcome=Outcome.PICKED))
    totals = timeline.totals()
    assert totals.serial == pytest.approx(2 * (0.85 + 3.41))
    assert totals.pipelined == pytest.approx(end + 3.41)
    assert totals.hidden == pytest.approx(0.85)
    assert timeline.cycles[1].phases[4].start == pytest.approx(end)  # the approach starts at once


def test_a_decision_late_for_the_release_ends_after_it() -> None:
    timeline = timeline_of(observe() + pick(0.4))
    end = timeline.cursor
    late = [replace(observe()[0], start=end - 0.2)]
    timeline.add(
        CycleRecord(index=1, phases=[*late, replace(observe()[1], start=end - 0.1)], outcome=Outcome.CLEAR)
    )
    assert timeline.executed_time == pytest.approx(end + 0.4)  # perception ran 0.4 s past the release
    assert timeline.cursor == pytest.approx(end)


def test_a_check_after_the_last_cycle_is_placed_after_it_and_counted_in_it() -> None:
    timeline = timeline_of(observe() + pick(0.4))
    end = timeline.cursor
    timeline.add_to_last([PhaseRecord("confirm", G, 0.3)])
    (cycle,) = timeline.cycles
    assert cycle.phases[-1].name == "confirm" and cycle.phases[-1].start == pytest.approx(end)
    assert timeline.executed_time == pytest.approx(end + 0.3) == timeline.serial_time
    with pytest.raises(ValueError, match="no cycle"):
        Timeline().add_to_last([PhaseRecord("confirm", G, 0.3)])


def test_phase_totals_add_up_to_the_serial_time() -> None:
    timeline = timeline_of(observe() + pick(0.4), observe() + pick(None))
    totals = timeline.phase_totals()
    assert sum(total for _, total, _ in totals.values()) == pytest.approx(timeline.serial_time)
    assert totals["carry"] == (M, pytest.approx(2.0), 2)
    assert list(totals)[:2] == ["capture", "perception"]


@pytest.fixture(scope="module")
def cell() -> Iterator[SimCell]:
    with build_sim_cell(CellConfig()) as sim:
        yield sim


def test_the_rest_and_bin_postures_are_out_of_the_fixed_cameras_view(cell: SimCell) -> None:
    guard = ViewGuard(cell, ("overhead", "oblique"))
    assert not guard.on_arm
    assert not guard.in_view(np.asarray(cell.config.rest_joints))
    assert guard.in_view(np.asarray(cell.config.home_joints))  # the TCP hangs over the workspace
    q_drop = cell.model.ik_top_down(
        [0.30, 0.45, 0.26], math.radians(56.0), np.asarray(cell.config.home_joints)
    )
    assert not guard.in_view(q_drop)
    assert ViewGuard(cell, ("wrist",)).in_view(np.asarray(cell.config.rest_joints))


def test_the_timer_finds_where_a_move_leaves_the_view_and_retimes_it_at_full_speed(cell: SimCell) -> None:
    slow = CellConfig(motion=MotionLimits(velocity_scale=0.5))
    with build_sim_cell(slow) as slow_cell:
        timer = MotionTimer(slow_cell, ViewGuard(slow_cell, ("overhead", "oblique")))
        trajectory = slow_cell.planner.move_joints(slow.home_joints, slow.rest_joints)
        record = timer.motion("retreat", trajectory)
    full = cell.planner.move_joints(slow.home_joints, slow.rest_joints)
    assert record.duration == pytest.approx(trajectory.duration)
    assert record.bound == pytest.approx(full.duration, rel=1e-6)
    assert record.bound < record.duration
    assert record.clear_from is not None and 0.0 < record.clear_from < record.duration
    back = timer.motion("approach", slow_cell.planner.move_joints(slow.rest_joints, slow.home_joints))
    assert back.clear_from is None  # it ends over the workspace


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("cameras", (), "at least one camera"),
        ("top_k", 0, "top_k"),
        ("max_actions", 0, "max_actions"),
        ("max_duration", -1.0, "max_duration"),
        ("capture_time_per_frame", -0.1, "capture_time_per_frame"),
        ("min_coverage", 1.5, "min_coverage"),
    ],
)
def test_bad_loop_settings_are_refused(field: str, value: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        LoopConfig(**{field: value})  # type: ignore[arg-type]
