"""Motions that overlap in a fast cell's pick: the jaws that move while the arm does, and the capture
taken during the carry.

With jaws that can move during an arm motion (the gripper's ``start_move``) and the fast cell's motion
(``--blend``), a pick's jaws open to the grasp width during the approach (pre-shaped, not at rest
before it), and over the bin they start opening during the end of the carry: the arm waits only until
they have let the object fall (:data:`RELEASE_GAP` wider than they held); during the next approach
they close on the held width once to confirm the object left them (:mod:`adqn.pickloop.release`), then
open to the next grasp's width. The carry pauses for no time where the arm has
left the fixed cameras' view, so the next observation is captured there while the arm moves on.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from adqn.execution import ActionPlan, Execution, Refusal, Stage, execute_plan
from adqn.pickloop.pipeline import split_at
from adqn.pickloop.release import CONFIRM_POLL, CONFIRM_SETTLE, confirm_width
from adqn.pickloop.station import PendingRelease, Station
from adqn.pickloop.timeline import CycleRecord, PhaseKind, PhaseRecord
from hardware.blending import from_measured
from hardware.errors import NOT_EXECUTABLE
from hardware.primitives import ArmStep, GripperCommand, GripperStep, Phase, PrimitivePlan
from hardware.types import GripperState, JointTrajectory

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


@dataclass(frozen=True)
class Preshaped:
    """How the jaws moved during a pre-shaped grasp's approach.

    Attributes:
        opening: seconds they took to open to the grasp width, from the approach's start (or from the
            release check's reading).
        confirm: seconds of the last pick's release check before that (closing, settling, the reading);
            0 when there was none.
        cut: where the check met the last pick's object, the approach was cut at the reading (the rest
            of it not run, the grasp not attempted); None where the check found the jaws empty.
        read: what the jaws reported at that reading.
    """

    opening: float
    confirm: float = 0.0
    cut: JointTrajectory | None = None
    read: GripperState | None = None

    @property
    def stuck(self) -> bool:
        """The check met the last pick's object (see ``cut``)."""
        return self.cut is not None


def preshape_steps(station: Station, plan: ActionPlan) -> tuple[GripperStep, ArmStep] | None:
    """A grasp's opening and the approach it can run beside, where the jaws move with the arm; None
    where the plan is not such a grasp or the jaws would not be open before the descent."""
    steps = plan.motion.steps
    opening, approach = (steps[0], steps[1]) if len(steps) > 1 else (None, None)
    if not (
        station.jaws_move_with_arm
        and isinstance(opening, GripperStep)
        and opening.command is GripperCommand.MOVE
        and isinstance(approach, ArmStep)
        and approach.name == "approach"
    ):
        return None
    pending = station.releases.pending
    if pending is None:
        needed = jaws_time(station, opening.width)
    else:  # close to confirm, settle and read, then open to the grasp width
        confirm = confirm_width(pending.held)
        needed = jaws_time(station, confirm) + CONFIRM_SETTLE + _reopen_time(station, confirm, opening.width)
    return (opening, approach) if needed <= approach.trajectory.duration else None


def jaws_time(station: Station, width: float) -> float:
    """Seconds the jaws take from where they are to ``width``: each jaw's travel where the gripper can
    tell (its ``move_time``), else the change of width at the gripper's speed."""
    move_time = getattr(station.gripper.inner, "move_time", None)
    if move_time is not None:
        return float(move_time(width))
    return abs(width - station.gripper.state().width) / station.cell.config.gripper.speed


def _reopen_time(station: Station, confirm: float, grasp: float) -> float:
    """Seconds from the release check's width to the grasp width at the gripper's speed: not yet known
    from each jaw's travel while the check is still to close them."""
    return abs(grasp - confirm) / station.cell.config.gripper.speed


def execute_preshaped(station: Station, plan: ActionPlan) -> tuple[Execution, Preshaped | None]:
    """Run ``plan``; where the jaws move with the arm, a grasp's opening runs during its approach, and
    with it the check that the last pick's object left the jaws (:mod:`adqn.pickloop.release`).

    The caller settles a pending release at rest first where :func:`preshape_steps` finds no room.

    Returns:
        What ran, and how the jaws moved during the approach (None: the plan ran as planned, its
        opening at rest before the approach).
    """
    found = preshape_steps(station, plan)
    if found is None:
        return execute_plan(station.cell, plan), None
    opening, _ = found
    pending = station.releases.take()
    if pending is None:
        moving = station.gripper.start_move(opening.width)
        assert moving is not None  # jaws_move_with_arm: the gripper can
        run = replace(plan, motion=replace(plan.motion, steps=plan.motion.steps[1:]))
        return execute_plan(station.cell, run), Preshaped(moving)
    return _checked_approach(station, plan, pending)


class _JawCheck:
    """The release check's readings during an approach: from the end of the jaws' closing stroke until
    they stop, at the latest when only the time to open to the grasp width before the descent is left
    (``last``, s into the approach); jaws still short of their target then count as holding."""

    def __init__(self, station: Station, grasp_width: float, first: float, last: float) -> None:
        self.station, self.grasp_width, self.last = station, grasp_width, last
        self.at = min(first, last)  # s into the approach of the latest reading
        self.opening: float | None = None  # the opening's duration, once the jaws were found empty
        self.state: GripperState | None = None

    def read(self) -> Again | bool | None:
        """Read the jaws: open them to the grasp width if empty (None); read again while they still
        move (:class:`Again`); False once they stopped on an object."""
        self.state = state = self.station.gripper.state()
        if not state.object_detected:
            self.opening = self.station.gripper.start_move(self.grasp_width)
            return None
        if state.is_moving and self.at + CONFIRM_POLL <= self.last:
            self.at += CONFIRM_POLL
            return Again(CONFIRM_POLL)
        return False


def _checked_approach(
    station: Station, plan: ActionPlan, pending: PendingRelease
) -> tuple[Execution, Preshaped | None]:
    """A pre-shaped grasp whose approach starts with the check of the last pick's release; the pending
    release stays pending if the check met the object or the arm refused the approach."""
    opening, approach = plan.motion.steps[0], plan.motion.steps[1]
    assert isinstance(opening, GripperStep) and isinstance(approach, ArmStep)  # preshape_steps found them
    confirm = confirm_width(pending.held)
    closing = station.gripper.start_move(confirm)
    assert closing is not None  # jaws_move_with_arm: the gripper can
    trajectory = approach.trajectory
    last = trajectory.duration - _reopen_time(station, confirm, opening.width)
    check = _JawCheck(station, opening.width, closing + CONFIRM_SETTLE, last)
    try:
        pieces, cut = _run_with_events(station, trajectory, [(check.at, check.read)])
    except NOT_EXECUTABLE as err:  # the arm refused a piece: the release is settled at rest by the caller
        station.releases.pending = pending
        return Execution((), Refusal.from_error(err, Stage.EXECUTE)), None
    if cut is not None:  # the jaws met the object: the approach stopped where they were read
        station.releases.pending = pending
        jaws = Preshaped(0.0, confirm=check.at, cut=cut, read=check.state)
        return Execution((Phase("approach", trajectory.duration - cut.duration),)), jaws
    assert check.opening is not None  # not cut: a reading found the jaws empty and opened them
    station.arm.merge(pieces, trajectory)  # one planned motion, however the check cut it
    rest = replace(plan, motion=replace(plan.motion, steps=plan.motion.steps[2:]))
    execution = execute_plan(station.cell, rest)
    phases = (Phase("approach", trajectory.duration), *execution.phases)
    return Execution(phases, execution.refusal), Preshaped(check.opening, confirm=check.at)


def preshaped_phases(records: list[PhaseRecord], jaws: Preshaped) -> list[PhaseRecord]:
    """``records`` of a pre-shaped grasp (its approach first) with the jaws' phases before the
    approach, which starts with them: the release check (``confirm``, a verification with no bound)
    and the opening to the grasp width ran during the approach's first seconds."""
    approach = records[0]
    beside = [PhaseRecord("open", PhaseKind.GRIPPER, jaws.opening, bound=jaws.opening)]
    if jaws.confirm > 0.0:
        beside.insert(0, PhaseRecord("confirm", PhaseKind.GRIPPER, jaws.confirm, bound=0.0))
    overlap = min(jaws.confirm + jaws.opening, approach.duration)
    return [*beside, replace(approach, overlap=overlap), *records[1:]]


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
    _run_with_events(station, trajectory, events)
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


@dataclass(frozen=True)
class Again:
    """What an event's callback returns to be called again ``after`` seconds further into the motion."""

    after: float


def _run_with_events(
    station: Station, trajectory: JointTrajectory, events: list[tuple[float, Callable[[], object]]]
) -> tuple[int, JointTrajectory | None]:
    """Execute ``trajectory``, calling each event's callback when the arm is that far into it (s); a
    callback that returns False stops the arm's motion there, one that returns :class:`Again` is
    called again that much later.

    Returns:
        How many pieces the arm executed, and the part of ``trajectory`` left unrun (None: all of it ran).
    """
    done, rest, pieces = 0.0, trajectory, 0
    queue = sorted(events, key=lambda event: event[0])
    while queue:
        at, callback = queue.pop(0)
        if at - done > 0.0 and at < trajectory.duration:
            try:
                before, rest = split_at(rest, at - done)
            except ValueError:  # within a sample of an end: no motion to cut off
                before = None
            if before is not None:
                station.arm.execute(_resumed(station, before, done))
                done, pieces = done + before.duration, pieces + 1
        result = callback()
        if result is False:
            return pieces, rest
        if isinstance(result, Again):
            bisect.insort(queue, (at + result.after, callback), key=lambda event: event[0])
    if rest.duration > 0.0 or done == 0.0:
        station.arm.execute(_resumed(station, rest, done))
        pieces += 1
    return pieces, None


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
