"""Motions that overlap in a fast cell's pick: the jaws that move while the arm does, and the capture
taken during the carry.

With jaws that can move during an arm motion (the gripper's ``start_move``) and the fast cell's motion
(``--blend``), a pick's jaws open to the grasp width during the approach (pre-shaped, not at rest
before it), and over the bin they start opening during the end of the carry: the arm waits only until
they have let the object fall (:data:`RELEASE_GAP` wider than they held); they open on during the
next approach. The carry pauses for no time where the arm has
left the fixed cameras' view, so the next observation is captured there while the arm moves on.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from adqn.execution import ActionPlan, Execution, execute_plan
from adqn.pickloop.pipeline import split_at
from adqn.pickloop.station import Station
from adqn.pickloop.timeline import CycleRecord, PhaseKind, PhaseRecord
from hardware.blending import from_measured
from hardware.primitives import ArmStep, GripperCommand, GripperStep, Phase, PrimitivePlan
from hardware.types import JointTrajectory

# The TCP is this far inside the bin's rim before the jaws may open over it.
BIN_MARGIN = 0.04  # m
# Jaws this much wider than they held have let the object go (12 mm clear of it each side).
RELEASE_GAP = 0.025  # m
# Jaws this close to a width have reached it (fully open jaws settle a fraction of a millimetre short).
WIDTH_SLACK = 0.001  # m

# Called once the carry has left every fixed camera's view: seconds into the carry, the joints it ends
# at, and whether the jaws held an object after the lift.
OnClear = Callable[[float, NDArray[np.float64], bool], None]


def carry_plan(carry: ArmStep) -> PrimitivePlan:
    """A blended pick's carry and the opening above the bin after it."""
    return PrimitivePlan(steps=(carry, GripperStep("release", GripperCommand.OPEN)), yaw=0.0)


def execute_preshaped(station: Station, plan: ActionPlan) -> tuple[Execution, float | None]:
    """Run ``plan``; where the jaws move with the arm, a grasp's opening runs during its approach.

    Returns:
        What ran, and the seconds the pre-shaping jaws took during the approach (None: the plan ran
        as planned, its opening at rest before the approach).
    """
    steps = plan.motion.steps
    opening, approach = (steps[0], steps[1]) if len(steps) > 1 else (None, None)
    if not (
        station.jaws_move_with_arm
        and isinstance(opening, GripperStep)
        and opening.command is GripperCommand.MOVE
        and isinstance(approach, ArmStep)
        and approach.name == "approach"
    ):
        return execute_plan(station.cell, plan), None
    needed = abs(opening.width - station.gripper.state().width) / station.cell.config.gripper.speed
    if needed > approach.trajectory.duration:  # the jaws would not be open before the descent
        return execute_plan(station.cell, plan), None
    moving = station.gripper.start_move(opening.width)
    assert moving is not None  # jaws_move_with_arm: the gripper can
    rest = replace(plan, motion=replace(plan.motion, steps=steps[1:]))
    return execute_plan(station.cell, rest), moving


def preshaped_phases(records: list[PhaseRecord], opening: float) -> list[PhaseRecord]:
    """``records`` of a pre-shaped grasp (its approach first) with the jaws' ``opening`` (s) before the
    approach, which starts with it: the approach's first ``opening`` seconds ran beside it."""
    approach = records[0]
    jaws = PhaseRecord("open", PhaseKind.GRIPPER, opening, bound=opening)
    return [jaws, replace(approach, overlap=min(opening, approach.duration)), *records[1:]]


def carry_and_release(
    station: Station,
    cycle: CycleRecord,
    place: PrimitivePlan,
    *,
    clear: bool,
    on_clear: OnClear | None,
    held: bool,
) -> None:
    """Carry to the bin and open there.

    The carry pauses for no time where the arm has left the cameras' view, so that ``on_clear``
    captures the next observation there while the arm moves on, and where jaws that can move during
    an arm motion start to open above the bin, so that they are open as the carry ends.
    """
    carry = place.steps[0]
    assert isinstance(carry, ArmStep)  # plan_place's first step is the carry
    trajectory = carry.trajectory
    events: list[tuple[float, Callable[[], object]]] = []
    cut = None if on_clear is None else station.timer.clear_from(trajectory)
    if on_clear is not None and cut is not None:
        events.append((cut, lambda: on_clear(cut, trajectory.end, held)))
    width = min(station.gripper.max_width, station.gripper.state().width + RELEASE_GAP)
    opening = _opening_start(station, trajectory, width)
    if opening is not None:
        events.append((opening, lambda: station.gripper.start_open()))
    _run_with_events(station, trajectory, sorted(events, key=lambda event: event[0]))
    station.arm.drain()
    # All of the opening at rest, or of one under way as much as lets the object fall.
    rest = station.gripper.open() if opening is None else _until_open(station, width)
    overlap = 0.0 if opening is None else trajectory.duration - opening
    phases = [Phase("carry", trajectory.duration), Phase("release", overlap + rest)]
    records, _ = station.timer.records(phases, [trajectory], clear=clear)
    records[-1] = replace(records[-1], overlap=overlap)
    cycle.phases += records


def _until_open(station: Station, width: float) -> float:
    """Wait until the opening jaws are ``width`` (m) apart, or as long as they could take to get
    there; the time waited on the cell's clock, s."""
    clock, step = station.cell.clock, station.cell.config.motion.sample_period
    start = clock.now()
    limit = station.gripper.max_width / station.cell.config.gripper.speed
    while station.gripper.state().width < width - WIDTH_SLACK and clock.now() - start < limit:
        clock.sleep(step)
    return clock.now() - start


def _run_with_events(
    station: Station, trajectory: JointTrajectory, events: list[tuple[float, Callable[[], object]]]
) -> None:
    """Execute ``trajectory``, calling each event's callback when the arm is that far into it (s)."""
    done, rest = 0.0, trajectory
    for at, callback in events:
        if at - done > 0.0 and at < trajectory.duration:
            try:
                before, rest = split_at(rest, at - done)
            except ValueError:  # within a sample of an end: no motion to cut off
                before = None
            if before is not None:
                station.arm.execute(_resumed(station, before, done))
                done += before.duration
        callback()
    if rest.duration > 0.0 or done == 0.0:
        station.arm.execute(_resumed(station, rest, done))


def _resumed(station: Station, piece: JointTrajectory, into: float) -> JointTrajectory:
    """A piece of a carry: one that starts moving (after a cut, or a blended lift) starts where the
    servo's lag left the arm."""
    moving = into > 0.0 or bool(np.any(piece.velocities[0]))
    return from_measured(piece, station.arm.joint_positions()) if moving else piece


def _opening_start(station: Station, trajectory: JointTrajectory, width: float) -> float | None:
    """Seconds into the carry at which to start opening the jaws to ``width`` so that they are open as
    it ends, but not before the TCP is above the bin's opening; None if the jaws cannot move while the
    arm does or the station moves from rest to rest."""
    if not station.jaws_move_with_arm:
        return None
    config = station.cell.config
    needed = max(0.0, width - station.gripper.state().width) / config.gripper.speed
    (bx, by, _), (sx, sy, _) = config.bin_position, config.bin_size
    times = trajectory.times - trajectory.times[0]
    for i in range(len(times)):
        x, y = station.cell.model.fk_tcp(trajectory.positions[i])[:2, 3]
        if abs(x - bx) <= sx / 2 - BIN_MARGIN and abs(y - by) <= sy / 2 - BIN_MARGIN:
            return float(max(times[i], trajectory.duration - needed))
    return None
