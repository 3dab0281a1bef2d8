"""The steps of one pick-loop cycle: view, look, screen, decide, act (plan, execute, verify, place).

Each step records its phases on the :class:`~adqn.pickloop.timeline.CycleRecord` and returns a
:class:`~adqn.pickloop.outcome.Stop` when the run must end, never raises one. The cell is seen through
a :class:`Station`: its devices behind recorders, so every motion is analysed and every release verified.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, replace

import numpy as np

from adqn.actions import Primitive
from adqn.agents import Agent, Observation, RankedActions
from adqn.execution import ActionPlan, Refusal, plan_action
from adqn.perception.grid import HeightmapSpec
from adqn.pickloop.config import LoopConfig
from adqn.pickloop.outcome import Stop, StopReason
from adqn.pickloop.overlap import (
    OnClear,
    Preshaped,
    carry_and_release,
    carry_plan,
    execute_preshaped,
    preshape_steps,
    preshaped_phases,
)
from adqn.pickloop.pipeline import DECIDER_ERRORS, decision_stop, perceive
from adqn.pickloop.release import confirm_release, settle_pending, take_back
from adqn.pickloop.station import Station
from adqn.pickloop.timeline import CycleRecord, Outcome, PhaseKind, PhaseRecord, Rejection
from adqn.pickloop.timing import capture_record
from hardware.blending import from_measured
from hardware.cell import Cell
from hardware.errors import NOT_EXECUTABLE
from hardware.primitives import (
    REPLAN_TOLERANCE,
    ArmStep,
    Phase,
    move_to_observation,
    place_in_bin,
    plan_place,
)
from hardware.types import RGBDFrame

logger = logging.getLogger(__name__)

# Parking above the bin reuses the carry to the bin; its phases are named for what they are here.
RETREAT_PHASES = {"carry": "retreat", "release": "open"}


def park(cell: Cell) -> list[Phase]:
    """Move the arm above the bin, opening the jaws there: the loop's place out of the cameras' view.

    It is out of the fixed cameras' view, inside the safety envelope, and where every pick ends, so the
    next approach is the same as after a pick.

    Returns:
        The phases: ``retreat`` (the joint move) and ``open``.

    Raises:
        UnreachablePoseError: if the pose above the bin cannot be reached (nothing moved).
    """
    parked = place_in_bin(cell)
    return [Phase(RETREAT_PHASES.get(phase.name, phase.name), phase.duration) for phase in parked.phases]


@dataclass
class Streaks:
    """Consecutive clear, bad and idle (no executable action) observations."""

    clear: int = 0
    bad: int = 0
    idle: int = 0


def prepare_view(station: Station, cycle: CycleRecord) -> Stop | None:
    """Put the arm where the cameras can see: the observation pose (flange camera) or out of view."""
    q = station.arm.joint_positions()
    try:
        if station.guard.on_arm:
            target = np.asarray(station.cell.config.observation_joints)
            if float(np.abs(q - target).max()) > 1e-3:
                station.timed(list(move_to_observation(station.cell).phases), cycle, clear=False)
        elif station.guard.in_view(q):
            stop = settle_pending(station, cycle)  # nothing leaves the bin still in the jaws
            if stop is not None:
                return stop
            station.timed(park(station.cell), cycle, clear=False)
    except NOT_EXECUTABLE as err:
        return Stop(StopReason.MOTION_REFUSED, f"cannot move to the viewing posture: {err}")
    return None


def capture(
    station: Station, cycle: CycleRecord, config: LoopConfig, *, name: str = "capture"
) -> list[RGBDFrame]:
    """A frame from each camera (a capture phase called ``name``)."""
    start = time.perf_counter()
    frames = [station.cell.camera(camera).capture() for camera in config.cameras]
    record = capture_record(len(frames), time.perf_counter() - start, config.capture_time_per_frame)
    cycle.phases.append(replace(record, name=name))
    return frames


def look(
    station: Station,
    cycle: CycleRecord,
    config: LoopConfig,
    spec: HeightmapSpec,
    *,
    frames: list[RGBDFrame] | None = None,
) -> Observation:
    """Capture a frame from each camera (unless ``frames`` were just captured) and fuse the heightmaps,
    leveled with ``config.level_table`` (capture and perception phases)."""
    if frames is None:
        frames = capture(station, cycle, config)
    start = time.perf_counter()
    observation = perceive(frames, spec, level_table=config.level_table)
    cycle.phases.append(PhaseRecord("perception", PhaseKind.COMPUTE, time.perf_counter() - start))
    return observation


def screen(
    observation: Observation, cycle: CycleRecord, config: LoopConfig, streaks: Streaks
) -> Observation | Stop | None:
    """The observation if it is worth deciding on; None if not (too little seen, nothing there) or a
    stop once that has gone on for too long."""
    heightmaps, frames = observation.heightmaps, observation.frames
    if heightmaps.coverage < config.min_coverage:
        cycle.outcome = Outcome.BAD_OBSERVATION
        valid = sum(bool(np.any(frame.depth > 0)) for frame in frames)
        cycle.detail = (
            f"the cameras saw {heightmaps.coverage:.0%} of the workspace "
            f"(need {config.min_coverage:.0%}); "
            f"{valid} of {len(frames)} frames had valid depth"
        )
        streaks.bad += 1
        if streaks.bad > config.max_bad_observations:
            return Stop(StopReason.NO_OBSERVATION, f"{streaks.bad} bad observations in a row: {cycle.detail}")
        return None
    streaks.bad = 0
    cycle.object_pixels = int((heightmaps.depth > config.object_height).sum())
    if cycle.object_pixels < config.clear_pixels:
        cycle.outcome = Outcome.CLEAR
        streaks.clear += 1
        if streaks.clear >= config.clear_observations:
            return Stop(StopReason.CLEAR, f"no object in {streaks.clear} observations in a row")
        return None
    streaks.clear = 0
    return observation


def decide(agent: Agent, observation: Observation, cycle: CycleRecord, *, top_k: int) -> RankedActions | Stop:
    """Ask the agent for ranked actions (the inference phase); a server that fails stops the run."""
    start = time.perf_counter()
    try:
        proposal = agent.act(observation, top_k=top_k)
    except DECIDER_ERRORS as err:
        cycle.phases.append(PhaseRecord("inference", PhaseKind.COMPUTE, time.perf_counter() - start))
        return decision_stop(err)
    cycle.phases.append(PhaseRecord("inference", PhaseKind.COMPUTE, time.perf_counter() - start))
    cycle.proposed = len(proposal.actions)
    return proposal


def act(
    station: Station,
    cycle: CycleRecord,
    proposal: RankedActions,
    *,
    first: tuple[int, ActionPlan] | None = None,
    on_clear: OnClear | None = None,
) -> Stop | None:
    """Execute the best proposed action the planner accepts; the next ranked one if it refuses.

    Args:
        station: the cell as the loop drives it.
        cycle: the record to fill.
        proposal: the ranked actions.
        first: an action already planned (rank and plan; the ranks before it were refused), used while
            the arm is still where that plan starts.
        on_clear: called during a carry to the bin once the arm has left the cameras' view.
    """
    for rank, action in enumerate(proposal.actions):
        plan: ActionPlan | Refusal | None = None
        if first is not None:
            if rank < first[0]:
                continue
            q_now, q_planned = station.arm.joint_positions(), first[1].joint_waypoints[0]
            if rank == first[0] and float(np.abs(q_now - q_planned).max()) <= REPLAN_TOLERANCE:
                plan = first[1]
        if plan is None:
            start = time.perf_counter()
            q_now = station.arm.joint_positions()
            plan = plan_action(station.cell, action, q_start=q_now, blend=station.blend)
            cycle.phases.append(PhaseRecord("check", PhaseKind.COMPUTE, time.perf_counter() - start))
        if isinstance(plan, Refusal):
            logger.debug("cycle %d: action %d refused: %s", cycle.index, rank, plan.describe())
            cycle.rejections.append(Rejection(rank, plan.describe()))
            continue
        started = station.cell.clock.now()
        cycle.action, cycle.rank = action, rank
        done = _execute(station, cycle, plan, on_clear)
        if isinstance(done, Refusal):  # not an attempt: a rejection, and the next ranked action is tried
            logger.warning(
                "cycle %d: the arm refused action %d on its way: %s", cycle.index, rank, done.reason
            )
            cycle.action = cycle.rank = None
            cycle.phases += station.timer.aborted(station.arm.drain(), station.cell.clock.now() - started)
            cycle.rejections.append(Rejection(rank, done.describe()))
            continue
        return done
    cycle.outcome = Outcome.NO_ACTION
    cycle.detail = f"none of the {len(proposal.actions)} proposed actions could be executed"
    return None


def _execute(
    station: Station, cycle: CycleRecord, plan: ActionPlan, on_clear: OnClear | None
) -> Refusal | Stop | None:
    """Run a planned shift, or a grasp and what follows it; a refusal on the way is returned."""
    clear = not station.guard.in_view(station.arm.joint_positions())
    grasp = plan.action.primitive is Primitive.GRASP
    station.gripper.before_open = None
    steps, carry = plan.motion.steps, None
    if grasp and isinstance(steps[-1], ArmStep) and steps[-1].name == "carry":
        # A blended pick: the jaws are read as the lift hands over to the carry, which runs on from there.
        carry = steps[-1]
        plan = replace(plan, motion=replace(plan.motion, steps=steps[:-1]))
    if preshape_steps(station, plan) is None:  # no approach to hide the last release's check behind
        stop = settle_pending(station, cycle)
        if stop is not None:
            return stop
    run, preshaped = execute_preshaped(station, plan)
    if run.refusal is not None:
        return run.refusal
    records, clear = station.timer.records(list(run.phases), station.arm.drain(), clear=clear)
    if preshaped is not None and preshaped.stuck:
        return _back_to_bin(station, cycle, plan, preshaped, records)
    cycle.phases += records if preshaped is None else preshaped_phases(records, preshaped)
    if not grasp:
        cycle.outcome = Outcome.SHIFTED
        return None
    return _verify_and_place(station, cycle, clear=clear, on_clear=on_clear, carry=carry)


def _verify_and_place(
    station: Station,
    cycle: CycleRecord,
    *,
    clear: bool,
    on_clear: OnClear | None,
    carry: ArmStep | None = None,
) -> Stop | None:
    """After a grasp: read the jaws; release a miss, carry a hold to the bin and check it went in.

    With ``carry`` (a blended pick, the arm still rising) the carry runs whatever the jaws hold, and a
    miss opens them above the bin: the arm cannot stop where it is, and the next pick starts there.
    """
    start = time.perf_counter()
    state = station.gripper.state()
    cycle.phases.append(PhaseRecord("verify", PhaseKind.VERIFY, time.perf_counter() - start))
    cycle.gripper_width = state.width
    held = state.object_detected
    if not held and carry is None:
        station.timed([Phase("release", station.gripper.open())], cycle, clear=clear)
        cycle.outcome = Outcome.MISSED
        return None
    try:
        place = plan_place(station.cell) if carry is None else carry_plan(carry)
    except NOT_EXECUTABLE as err:
        return Stop(StopReason.MOTION_REFUSED, f"holding an object but cannot reach the bin: {err}")
    started = station.cell.clock.now()
    try:
        carry_and_release(station, cycle, place, clear=clear, on_clear=on_clear, held=held)
    except NOT_EXECUTABLE as err:  # the arm refused the carry: the jaws may hold an object over the tray
        cycle.phases += station.timer.aborted(station.arm.drain(), station.cell.clock.now() - started)
        return Stop(StopReason.MOTION_REFUSED, f"the arm refused the carry to the bin: {err}")
    if not held:
        cycle.outcome = Outcome.MISSED
        return None
    # The jaws were read over the bin just before they opened: still holding means it reached the bin.
    at_bin = station.gripper.before_open
    if at_bin is not None and not at_bin.object_detected:
        cycle.outcome = Outcome.DROPPED
        cycle.detail = f"the jaws closed to {at_bin.width * 1000:.1f} mm on the way to the bin"
        return None
    # It counts once it has left the jaws: one that stays on a finger would be counted again next pick.
    held_width = state.width if at_bin is None else at_bin.width
    if station.confirms_on_approach:  # checked as the next approach starts (adqn.pickloop.release)
        station.releases.defer(held_width, cycle)
    else:
        stop = confirm_release(station, cycle, held=held_width)
        if stop is not None:
            return stop
    cycle.outcome = Outcome.PICKED
    return None


def _back_to_bin(
    station: Station, cycle: CycleRecord, plan: ActionPlan, jaws: Preshaped, records: list[PhaseRecord]
) -> Stop | None:
    """The release check at the start of an approach met the last pick's object: turn the arm back to
    the bin from where it was, still moving, and release the object there again at rest.

    The action is not attempted: the cycle ends without one (the next looks again), or with the stop
    if the object stays in the jaws.
    """
    assert jaws.cut is not None
    cut, approach = jaws.cut, plan.motion.steps[1]
    assert isinstance(approach, ArmStep)
    check = PhaseRecord("confirm", PhaseKind.GRIPPER, jaws.confirm, bound=0.0)
    # The piece of the approach ran beside the check, which started with it.
    moved = [replace(r, name="aborted_motion", overlap=min(jaws.confirm, r.duration)) for r in records]
    cycle.phases += [check, *moved]
    cycle.action = cycle.rank = None
    read = jaws.read
    stopped = "" if read is None else f" (closing on it, the jaws stopped at {read.width * 1000:.1f} mm)"
    cycle.detail = f"the last pick's object stayed in the jaws{stopped}: taken back to the bin"
    logger.warning("cycle %d: %s", cycle.index, cycle.detail)
    try:
        back = station.cell.planner.move_joints(
            cut.positions[0],
            approach.trajectory.start,
            start_velocity=cut.velocities[0],
            start_acceleration=cut.accelerations[0] if cut.accelerations.size else None,
        )
        back = from_measured(back, station.arm.joint_positions())  # from where the servo's lag left it
        station.arm.execute(back)
    except NOT_EXECUTABLE as err:
        pending = station.releases.take()
        if pending is not None:
            take_back(pending, found_in=cycle)
        return Stop(StopReason.MOTION_REFUSED, f"cannot return to the bin with an object in the jaws: {err}")
    station.timed([Phase("retreat", back.duration)], cycle, clear=False)
    if not station.gripper.state().object_detected:
        # It slipped off on the way back, perhaps onto the workspace, where it would be picked and counted
        # again: its pick is taken back.
        pending = station.releases.take()
        if pending is not None:
            take_back(pending, found_in=cycle, why="its object fell from the jaws on the way back to the bin")
        return None
    return settle_pending(station, cycle)
