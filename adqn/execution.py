"""From an action to a motion: the one place that checks an action, solves and plans it, and runs it.

:func:`plan_action` turns an :class:`~adqn.actions.Action` into the primitive's planned steps
(:class:`ActionPlan`: every joint trajectory it will execute, solved once), or says why not
(:class:`Refusal`: a kind and a one-line reason). :func:`execute_plan` then runs exactly that plan on the
cell through :func:`hardware.primitives.run_step`. The pick loop and the simulated environment both go
through here; the loop adds the cell controller's checks (``check=True``: workspace, table clearance,
the jaws' stroke, every waypoint reachable top-down), the training environment lets the arm try what
the motion planner can plan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from adqn.actions import Action, Primitive
from hardware.cell import Cell
from hardware.errors import NOT_EXECUTABLE, JointLimitError, UnreachablePoseError
from hardware.primitives import (
    Phase,
    PrimitivePlan,
    TopDownIK,
    plan_grasp,
    plan_shift,
    run_step,
    solve_top_down,
)
from hardware.transforms import make_transform, top_down_rotation

# The fingertips must stay this far above the table top (the safety layer's default margin).
TABLE_CLEARANCE = 0.005  # m


class RefusalKind(str, Enum):
    """Why an action is not executed."""

    NOT_FINITE = "not_finite"  # the action's pose has a NaN or an infinity
    OUTSIDE_WORKSPACE = "outside_workspace"  # the target or a push's end lies off the footprint
    BELOW_TABLE = "below_table"  # the fingertips would go below the table clearance
    GRIPPER_STROKE = "gripper_stroke"  # the grasp's opening does not fit the jaws
    UNREACHABLE = "unreachable"  # no IK solution (or a straight line leaves the arm's reach)
    JOINT_LIMIT = "joint_limit"  # a motion would pass a soft joint limit
    SAFETY = "safety"  # the safety layer refused a command


class Stage(str, Enum):
    """Where the refusal came from."""

    CHECK = "check"  # the controller's checks before any motion was planned
    PLAN = "plan"  # the motion planner could not plan a segment; nothing moved
    EXECUTE = (
        "execute"  # refused while running (a re-planned segment, the safety layer); the arm may have moved
    )


@dataclass(frozen=True)
class Refusal:
    """An action the cell must not (or could not) execute, and why."""

    kind: RefusalKind
    reason: str
    stage: Stage = Stage.CHECK

    def describe(self) -> str:
        """One line for logs and reports: what the planner or the arm refused reads "not executable: ..."."""
        return self.reason if self.stage is Stage.CHECK else f"not executable: {self.reason}"

    @classmethod
    def from_error(cls, err: ValueError, stage: Stage) -> Refusal:
        """The refusal of a motion error of the hardware layer (one of ``NOT_EXECUTABLE``)."""
        if isinstance(err, UnreachablePoseError):
            kind = RefusalKind.UNREACHABLE
        elif isinstance(err, JointLimitError):
            kind = RefusalKind.JOINT_LIMIT
        else:
            kind = RefusalKind.SAFETY
        return cls(kind, str(err), stage)


@dataclass(frozen=True)
class ActionPlan:
    """An action planned for the cell: the primitive's steps, each arm motion a joint trajectory."""

    action: Action
    motion: PrimitivePlan

    @property
    def yaw(self) -> float:
        """The wrist yaw the motion uses (the action's or its opposite), rad."""
        return self.motion.yaw

    @property
    def joint_waypoints(self) -> tuple[NDArray[np.float64], ...]:
        """Joints at the start and at the end of each planned arm motion, rad."""
        return self.motion.joint_waypoints


@dataclass(frozen=True)
class Execution:
    """What running a plan did: the phases that finished, and the refusal that stopped it, if any."""

    phases: tuple[Phase, ...]
    refusal: Refusal | None = None


def plan_action(
    cell: Cell, action: Action, *, q_start: ArrayLike | None = None, check: bool = True, blend: bool = False
) -> ActionPlan | Refusal:
    """Plan ``action`` from joints ``q_start`` (default: the arm's measured ones); nothing moves.

    Args:
        cell: the cell to plan for.
        action: the shift or grasp.
        q_start: joint angles the motion starts from, rad.
        check: run the controller's checks first: the target (and a shift's end) inside the workspace
            footprint, the fingertips above the table clearance, a grasp's opening within the jaws, and
            every waypoint reachable top-down at the yaw or its opposite. Their IK of the approach pose
            is the one the motion uses.
        blend: plan a grasp as a fast cell's pick, through its via points without stopping and on to
            the bin (:func:`~hardware.primitives.plan_grasp`).

    Returns:
        The plan, or why the action is refused (a planner error is a refusal, not an exception).

    Raises:
        ValueError: without ``check``, for a width or push the primitives reject as input.
    """
    q0 = cell.arm.joint_positions() if q_start is None else np.asarray(q_start, dtype=np.float64)
    above: TopDownIK | None = None
    if check:
        refusal = _check_pose(cell, action)
        if refusal is not None:
            return refusal
        reached = _check_reach(cell, action, q0)
        if isinstance(reached, Refusal):
            return reached
        above = reached
    try:
        if action.primitive is Primitive.GRASP:
            motion = plan_grasp(
                cell,
                position=action.position,
                yaw=action.yaw,
                width=_width(cell, action),
                q_start=q0,
                above=above,
                blend=blend,
            )
        else:
            length = None if action.push is None else float(math.hypot(action.push[0], action.push[1]))
            motion = plan_shift(
                cell, position=action.position, yaw=action.yaw, push_length=length, q_start=q0, above=above
            )
    except NOT_EXECUTABLE as err:
        return Refusal.from_error(err, Stage.PLAN)
    return ActionPlan(action, motion)


def execute_plan(cell: Cell, plan: ActionPlan) -> Execution:
    """Run ``plan``'s steps on the cell in order; a motion refused on the way ends it as a refusal.

    Device faults (``HardwareError``) propagate: they stop the cell, not just the action.
    """
    phases: list[Phase] = []
    for step in plan.motion.steps:
        try:
            phases.append(run_step(cell, step))
        except NOT_EXECUTABLE as err:
            return Execution(tuple(phases), Refusal.from_error(err, Stage.EXECUTE))
    return Execution(tuple(phases))


def _width(cell: Cell, action: Action) -> float:
    return cell.gripper.max_width if action.width is None else action.width


def _check_pose(cell: Cell, action: Action) -> Refusal | None:
    """The checks that need no kinematics: a finite pose in the workspace, above the table, jaws that fit."""
    config = cell.config
    position = np.asarray(action.position, dtype=np.float64)
    if position.shape != (3,) or not np.isfinite(position).all() or not math.isfinite(action.yaw):
        return Refusal(
            RefusalKind.NOT_FINITE,
            f"the action's pose is not finite: position {position.tolist()}, yaw {action.yaw}",
        )
    if not config.workspace.contains(position):
        where = np.round(position, 3).tolist()
        return Refusal(
            RefusalKind.OUTSIDE_WORKSPACE, f"target {where} m lies outside the workspace footprint"
        )
    floor = config.table_height + TABLE_CLEARANCE
    if position[2] < floor:
        return Refusal(
            RefusalKind.BELOW_TABLE,
            f"target z {position[2]:.4f} m is below the table clearance at {floor:.4f} m",
        )
    if action.primitive is Primitive.GRASP:
        width, stroke = _width(cell, action), cell.gripper.max_width
        if not 0.0 < width <= stroke:
            reason = f"grasp width {width:.4f} m is outside the jaws' stroke (0, {stroke}] m"
            return Refusal(RefusalKind.GRIPPER_STROKE, reason)
        return None
    end = np.asarray(action.end_position, dtype=np.float64)
    if not config.workspace.contains(end):
        where = np.round(end, 3).tolist()
        return Refusal(
            RefusalKind.OUTSIDE_WORKSPACE, f"the push would end at {where} m, outside the workspace footprint"
        )
    return None


def _check_reach(cell: Cell, action: Action, q0: NDArray[np.float64]) -> TopDownIK | Refusal:
    """Whether one top-down yaw (the action's or its opposite) reaches every waypoint from ``q0``.

    Returns:
        The IK of the approach pose (for the motion to use), or the refusal.
    """
    position = np.asarray(action.position, dtype=np.float64)
    up = np.array([0.0, 0.0, cell.config.approach_height])
    if action.primitive is Primitive.GRASP:
        rest = [position]
    else:
        end = np.asarray(action.end_position, dtype=np.float64)
        rest = [position, end, end + up]
    above = solve_top_down(cell, position + up, action.yaw, q0)
    for yaw, q_above in above.candidates:
        if isinstance(q_above, str):
            continue
        rotation = top_down_rotation(yaw)
        if all(cell.model.is_reachable(make_transform(rotation, pose), q0) for pose in rest):
            return above
    yaw = math.degrees(action.yaw)
    reason = f"no top-down pose at yaw {yaw:.1f} deg (or its opposite) reaches every waypoint"
    return Refusal(RefusalKind.UNREACHABLE, reason)
