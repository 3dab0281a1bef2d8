"""Motion primitives on any :class:`~hardware.cell.Cell`: grasp, place in the bin, shift, go home.

Training, evaluation and the pick loop all run these same functions. A grasp or a shift is planned
first (:func:`plan_grasp`, :func:`plan_shift`: every segment it can, before anything moves, so an
unreachable target raises :class:`UnreachablePoseError` with the cell untouched), then its steps run one
by one (:func:`run_step`). Phase durations are trajectory durations and the gripper's reported move times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hardware.blending import from_measured, plan_blended_pick
from hardware.cell import Cell
from hardware.errors import SafetyViolation, UnreachablePoseError
from hardware.plans import (
    ArmStep,
    GraspResult,
    GripperCommand,
    GripperStep,
    MoveResult,
    Phase,
    PlaceResult,
    PrimitivePlan,
    ShiftResult,
    Step,
)
from hardware.transforms import Matrix4, make_transform, top_down_rotation
from hardware.types import JointTrajectory

# Height of the TCP above the bin's rim when the jaws open over it.
DROP_CLEARANCE = 0.10  # m
# A segment planned ahead is re-planned when the arm starts this far (rad, any joint) from its first sample.
REPLAN_TOLERANCE = 1e-3


@dataclass(frozen=True)
class TopDownIK:
    """IK of a top-down TCP at one position for a yaw and its opposite (the jaws are symmetric).

    Attributes:
        position: the TCP position, base frame, m.
        yaw: the yaw asked for, rad.
        q_seed: the joints both solves started from.
        candidates: per wrapped yaw (the given one first), its joint angles or why it is unreachable.
    """

    position: NDArray[np.float64]
    yaw: float
    q_seed: NDArray[np.float64]
    candidates: tuple[tuple[float, NDArray[np.float64] | str], ...]

    def nearest(self) -> tuple[float, NDArray[np.float64]]:
        """The reachable yaw whose joints lie nearest the seed, and those joints.

        Raises:
            UnreachablePoseError: if neither orientation is reachable.
        """
        solutions = [(yaw, q) for yaw, q in self.candidates if not isinstance(q, str)]
        if not solutions:
            errors = [q for _, q in self.candidates if isinstance(q, str)]
            raise UnreachablePoseError(
                f"top-down TCP at {np.round(self.position, 4).tolist()} is unreachable at yaw "
                f"{math.degrees(self.yaw):.1f} deg and its opposite: {errors[0]}"
            )
        return min(solutions, key=lambda s: float(np.abs(s[1] - self.q_seed).max()))


def solve_top_down(
    cell: Cell, position: NDArray[np.float64], yaw: float, q_seed: NDArray[np.float64]
) -> TopDownIK:
    """Solve the IK of a top-down TCP at ``position`` for ``yaw`` and ``yaw + pi``, both from ``q_seed``."""
    candidates: list[tuple[float, NDArray[np.float64] | str]] = []
    for candidate in (yaw, yaw + math.pi):
        wrapped = math.atan2(math.sin(candidate), math.cos(candidate))
        T: Matrix4 = make_transform(top_down_rotation(wrapped), position)
        try:
            candidates.append((wrapped, cell.model.ik(T, q_seed)))
        except UnreachablePoseError as err:
            candidates.append((wrapped, str(err)))
    return TopDownIK(position=position, yaw=yaw, q_seed=q_seed, candidates=tuple(candidates))


def plan_grasp(
    cell: Cell,
    *,
    position: ArrayLike,
    yaw: float,
    width: float,
    q_start: ArrayLike | None = None,
    above: TopDownIK | None = None,
    blend: bool = False,
) -> PrimitivePlan:
    """Plan a grasp: open, approach from above, descend, close, lift. Nothing moves.

    With ``blend`` the pick is timed like a fast cell's (:mod:`hardware.blending`): the approach passes
    the pre-grasp pose descending, the lift ends rising and the plan goes on with the carry to above the
    bin (a last ``carry`` step, after which the jaws still have to be opened); where that cannot be
    planned within the limits, the grasp is planned from rest to rest as without it.

    Args:
        cell: the cell to plan for.
        position: TCP target (between the fingertips) in the base frame, m.
        yaw: direction of the jaws' closing axis, rad (yaw and yaw + pi are the same grasp; the one
            nearer the current wrist angle is used).
        width: opening before closing, m.
        q_start: joint angles the plan starts from (default: the arm's measured posture).
        above: the pre-grasp pose's IK already solved from ``q_start`` (it is not solved again).
        blend: pass the via points moving and carry on to the bin.

    Raises:
        UnreachablePoseError: if the pre-grasp, grasp or lift pose (or with ``blend``, the drop pose)
            cannot be reached.
        SafetyViolation: if the TCP target is below the table top.
        ValueError: if width is outside the gripper's stroke or an input is not finite.
    """
    config = cell.config
    target = _target(cell, position)
    if not (math.isfinite(width) and 0.0 <= width <= cell.gripper.max_width):
        raise ValueError(f"grasp width must be in [0, {cell.gripper.max_width}] m, got {width}")
    q0 = _start(cell, q_start)
    if above is None:
        above = solve_top_down(cell, target + _up(config.approach_height), yaw, q0)
    yaw_used, q_pre = above.nearest()
    rotation = top_down_rotation(yaw_used)
    grasp_pose = make_transform(rotation, target)
    lift_pose = make_transform(rotation, target + _up(config.lift_height))
    if blend:
        blended = _blended_grasp(cell, q0, q_pre, grasp_pose, lift_pose, width)
        if blended is not None:
            return PrimitivePlan(steps=blended, yaw=yaw_used)
    approach = cell.planner.move_joints(q0, q_pre)
    descend = cell.planner.move_linear(q_pre, grasp_pose)
    lift = cell.planner.move_linear(descend.end, lift_pose)
    steps: tuple[Step, ...] = (
        GripperStep("open", GripperCommand.MOVE, width),
        ArmStep("approach", approach),
        ArmStep("descend", descend, grasp_pose),
        GripperStep("close", GripperCommand.GRASP),
        ArmStep("lift", lift, lift_pose),
    )
    return PrimitivePlan(steps=steps, yaw=yaw_used)


def _blended_grasp(
    cell: Cell,
    q0: NDArray[np.float64],
    q_pre: NDArray[np.float64],
    grasp_pose: Matrix4,
    lift_pose: Matrix4,
    width: float,
) -> tuple[Step, ...] | None:
    """The steps of a blended pick, or None where its via points cannot be passed moving."""
    try:
        q_lift = cell.model.ik(lift_pose, q_pre)
        _, q_drop = drop_joints(cell, q_lift)
        pick = plan_blended_pick(
            cell, q_start=q0, q_pre=q_pre, grasp_pose=grasp_pose, lift_pose=lift_pose, q_drop=q_drop
        )
    except (UnreachablePoseError, ValueError, RuntimeError):
        return None  # e.g. a line near a singularity that must slow down: plan it from rest to rest
    return (
        GripperStep("open", GripperCommand.MOVE, width),
        ArmStep("approach", pick.approach, resume=True),
        # Entered or left moving, the lines are not re-planned from rest when contact shifts the arm.
        ArmStep("descend", pick.descend, resume=True),
        GripperStep("close", GripperCommand.GRASP),
        ArmStep("lift", pick.lift, resume=True),
        ArmStep("carry", pick.carry, resume=True),
    )


def execute_grasp(
    cell: Cell,
    *,
    position: ArrayLike,
    yaw: float,
    width: float,
    q_start: ArrayLike | None = None,
) -> GraspResult:
    """Open, approach from above, descend, close, lift; report whether the jaws hold something.

    The arguments and errors are those of :func:`plan_grasp`; nothing moves unless the whole grasp plans.
    """
    plan = plan_grasp(cell, position=position, yaw=yaw, width=width, q_start=q_start)
    phases = tuple(run_step(cell, step) for step in plan.steps)
    state = cell.gripper.state()
    return GraspResult(
        phases=phases,
        end_joints=cell.arm.joint_positions(),
        holding=state.object_detected,
        width=state.width,
    )


def plan_place(cell: Cell, *, q_start: ArrayLike | None = None) -> PrimitivePlan:
    """Plan the carry to above the bin and the opening there (``carry``, ``release``). Nothing moves.

    Raises:
        UnreachablePoseError: if the drop pose above the bin cannot be reached.
    """
    q0 = _start(cell, q_start)
    yaw, q_drop = drop_joints(cell, q0)
    steps = (
        ArmStep("carry", cell.planner.move_joints(q0, q_drop)),
        GripperStep("release", GripperCommand.OPEN),
    )
    return PrimitivePlan(steps=steps, yaw=yaw)


def drop_joints(cell: Cell, q_from: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
    """The wrist yaw and joints of the drop pose above the bin for a carry from ``q_from``.

    Raises:
        UnreachablePoseError: if the drop pose cannot be reached.
    """
    config = cell.config
    bx, by, bz = config.bin_position
    drop = np.array([bx, by, bz + config.bin_size[2] + DROP_CLEARANCE])
    # Turn the wrist with the base, so the carry is mostly a joint-1 swing.
    T_now = cell.model.fk_tcp(q_from)
    yaw_now = math.atan2(T_now[1, 0], T_now[0, 0])
    swing = math.atan2(by, bx) - math.atan2(T_now[1, 3], T_now[0, 3])
    return solve_top_down(cell, drop, yaw_now + swing, q_from).nearest()


def place_in_bin(cell: Cell, *, q_start: ArrayLike | None = None) -> PlaceResult:
    """Carry what the jaws hold to above the bin and open there.

    Raises:
        UnreachablePoseError: if the drop pose above the bin cannot be reached (nothing moved).
    """
    plan = plan_place(cell, q_start=q_start)
    phases = tuple(run_step(cell, step) for step in plan.steps)
    return PlaceResult(phases=phases, end_joints=cell.arm.joint_positions())


def plan_shift(
    cell: Cell,
    *,
    position: ArrayLike,
    yaw: float,
    push_length: float | None = None,
    q_start: ArrayLike | None = None,
    above: TopDownIK | None = None,
) -> PrimitivePlan:
    """Plan a shift: close the jaws, descend beside the start point, push along ``yaw``, retract upward.

    Args:
        cell: the cell to plan for.
        position: where the closed fingertips touch down, base frame, m.
        yaw: push direction in the table plane, rad.
        push_length: push distance, m (default: the configured push length).
        q_start: joint angles the plan starts from (default: the arm's measured posture).
        above: the IK of the pose above ``position`` already solved from ``q_start`` (not solved again).

    Raises:
        UnreachablePoseError: if any pose along the push cannot be reached.
        SafetyViolation: if the touch-down point is below the table top.
        ValueError: if ``push_length`` is not positive or an input is not finite.
    """
    config = cell.config
    length = config.push_length if push_length is None else push_length
    if not (math.isfinite(length) and length > 0.0):
        raise ValueError(f"push length must be a positive distance in metres, got {length}")
    start = _target(cell, position)
    end = start + length * np.array([math.cos(yaw), math.sin(yaw), 0.0])
    up = _up(config.approach_height)
    q0 = _start(cell, q_start)
    # The closed jaws push the same either way round; keep the wrist near where it is.
    if above is None:
        above = solve_top_down(cell, start + up, yaw, q0)
    yaw_used, q_above = above.nearest()
    rotation = top_down_rotation(yaw_used)
    steps: list[Step] = [
        GripperStep("close", GripperCommand.GRASP),
        ArmStep("approach", cell.planner.move_joints(q0, q_above)),
    ]
    q = q_above
    for name, goal in (("descend", start), ("push", end), ("retract", end + up)):
        pose = make_transform(rotation, goal)
        trajectory = cell.planner.move_linear(q, pose)
        steps.append(ArmStep(name, trajectory, pose))
        q = trajectory.end
    return PrimitivePlan(steps=tuple(steps), yaw=yaw_used)


def execute_shift(
    cell: Cell,
    *,
    position: ArrayLike,
    yaw: float,
    push_length: float | None = None,
    q_start: ArrayLike | None = None,
) -> ShiftResult:
    """Close the jaws, descend beside the start point, push straight along ``yaw``, retract upward.

    The arguments and errors are those of :func:`plan_shift`; nothing moves unless the whole shift plans.
    """
    plan = plan_shift(cell, position=position, yaw=yaw, push_length=push_length, q_start=q_start)
    phases = tuple(run_step(cell, step) for step in plan.steps)
    return ShiftResult(phases=phases, end_joints=cell.arm.joint_positions())


def run_step(cell: Cell, step: Step) -> Phase:
    """Run one planned step on the cell and time it.

    A straight-line segment is re-planned from the measured joints if contact (an object under the
    fingers, a stalled grasp) has moved the arm off its planned start; a motion that starts moving is
    started from where the servo's lag has left the arm (:func:`~hardware.blending.from_measured`).

    Raises:
        UnreachablePoseError: if such a re-plan cannot reach the goal.
        SafetyViolation, JointLimitError: if the arm's safety layer refuses the motion.
    """
    if isinstance(step, GripperStep):
        if step.command is GripperCommand.MOVE:
            return Phase(step.name, cell.gripper.move(step.width))
        if step.command is GripperCommand.GRASP:
            return Phase(step.name, cell.gripper.grasp())
        return Phase(step.name, cell.gripper.open())
    trajectory = step.trajectory
    q_now = cell.arm.joint_positions()
    if float(np.max(np.abs(q_now - trajectory.start))) > REPLAN_TOLERANCE:
        if step.line_goal is not None:
            trajectory = cell.planner.move_linear(q_now, step.line_goal)
        elif step.resume:  # the arm lags the plan at speed, or contact moved it while the jaws closed
            trajectory = from_measured(trajectory, q_now)
    return _run(cell, step.name, trajectory)


def move_home(cell: Cell, *, q_start: ArrayLike | None = None) -> MoveResult:
    """Joint move to the configured home posture."""
    return _move_to(cell, "home", np.asarray(cell.config.home_joints), q_start)


def move_to_observation(cell: Cell, *, q_start: ArrayLike | None = None) -> MoveResult:
    """Joint move to the configured observation posture (the flange camera's viewpoint)."""
    return _move_to(cell, "observe", np.asarray(cell.config.observation_joints), q_start)


def _move_to(cell: Cell, name: str, q_goal: NDArray[np.float64], q_start: ArrayLike | None) -> MoveResult:
    trajectory = cell.planner.move_joints(_start(cell, q_start), q_goal)
    return MoveResult(phases=(_run(cell, name, trajectory),), end_joints=cell.arm.joint_positions())


def _run(cell: Cell, name: str, trajectory: JointTrajectory) -> Phase:
    cell.arm.execute(trajectory)
    return Phase(name, trajectory.duration)


def _up(height: float) -> NDArray[np.float64]:
    return np.array([0.0, 0.0, height])


def _start(cell: Cell, q_start: ArrayLike | None) -> NDArray[np.float64]:
    if q_start is None:
        return cell.arm.joint_positions()
    q = np.asarray(q_start, dtype=np.float64).reshape(-1)
    if q.shape != (cell.arm.dof,) or not np.isfinite(q).all():
        raise ValueError(f"q_start must be {cell.arm.dof} finite joint angles (rad), got {q.tolist()}")
    return q


def _target(cell: Cell, position: ArrayLike) -> NDArray[np.float64]:
    target = np.asarray(position, dtype=np.float64).reshape(-1)
    if target.shape != (3,) or not np.isfinite(target).all():
        raise ValueError(f"position must be 3 finite coordinates (m), got {np.asarray(position).tolist()}")
    if target[2] < cell.config.table_height:
        raise SafetyViolation(
            f"TCP target z = {target[2]:.4f} m is below the table top at {cell.config.table_height:.4f} m"
        )
    return target
