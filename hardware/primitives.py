"""Motion primitives on any :class:`~hardware.cell.Cell`: grasp, place in the bin, shift, go home.

Training, evaluation and the pick loop all run these same functions. Each plans every segment it can
before anything moves, so an unreachable target raises :class:`UnreachablePoseError` with the cell
untouched. Phase durations are trajectory durations and the gripper's reported move times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hardware.cell import Cell
from hardware.errors import SafetyViolation, UnreachablePoseError
from hardware.transforms import Matrix4, make_transform, top_down_rotation
from hardware.types import JointTrajectory

# Height of the TCP above the bin's rim when the jaws open over it.
DROP_CLEARANCE = 0.10  # m
# A segment planned ahead is re-planned when the arm starts this far (rad, any joint) from its first sample.
REPLAN_TOLERANCE = 1e-3


@dataclass(frozen=True)
class Phase:
    """One timed step of a primitive (cell-clock seconds)."""

    name: str
    duration: float


@dataclass(frozen=True)
class PrimitiveResult:
    """Phases of a finished primitive and the joint angles it ended at."""

    phases: tuple[Phase, ...]
    end_joints: NDArray[np.float64]

    @property
    def duration(self) -> float:
        """Total time of all phases, s."""
        return float(sum(phase.duration for phase in self.phases))

    def phase(self, name: str) -> Phase:
        """The phase called ``name``."""
        for phase in self.phases:
            if phase.name == name:
                return phase
        raise KeyError(f"no phase {name!r}; phases: {[p.name for p in self.phases]}")


@dataclass(frozen=True)
class GraspResult(PrimitiveResult):
    """A grasp attempt: whether the jaws report an object after the lift, and their width (m)."""

    holding: bool = False
    width: float = 0.0


@dataclass(frozen=True)
class PlaceResult(PrimitiveResult):
    """Carrying to the bin and opening there."""


@dataclass(frozen=True)
class ShiftResult(PrimitiveResult):
    """A straight push with the jaws closed."""


@dataclass(frozen=True)
class MoveResult(PrimitiveResult):
    """A plain joint move (home, observation posture)."""


def execute_grasp(
    cell: Cell,
    *,
    position: ArrayLike,
    yaw: float,
    width: float,
    q_start: ArrayLike | None = None,
) -> GraspResult:
    """Open, approach from above, descend, close, lift; report whether the jaws hold something.

    Args:
        cell: the cell to act on.
        position: TCP target (between the fingertips) in the base frame, m.
        yaw: direction of the jaws' closing axis, rad (yaw and yaw + pi are the same grasp; the one
            nearer the current wrist angle is used).
        width: opening before closing, m.
        q_start: joint angles the plan starts from (default: the arm's measured posture).

    Raises:
        UnreachablePoseError: if the pre-grasp, grasp or lift pose cannot be reached (nothing moved).
        SafetyViolation: if the TCP target is below the table top.
        ValueError: if width is outside the gripper's stroke or an input is not finite.
    """
    config = cell.config
    target = _target(cell, position)
    if not (math.isfinite(width) and 0.0 <= width <= cell.gripper.max_width):
        raise ValueError(f"grasp width must be in [0, {cell.gripper.max_width}] m, got {width}")
    q0 = _start(cell, q_start)
    yaw_used, q_pre = _top_down_ik(cell, target + _up(config.approach_height), yaw, q0)
    rotation = top_down_rotation(yaw_used)
    approach = cell.planner.move_joints(q0, q_pre)
    descend = cell.planner.move_linear(q_pre, make_transform(rotation, target))
    lift = cell.planner.move_linear(descend.end, make_transform(rotation, target + _up(config.lift_height)))

    phases = [Phase("open", cell.gripper.move(width))]
    phases += [_run(cell, "approach", approach), _run_linear(cell, "descend", descend, rotation, target)]
    phases.append(Phase("close", cell.gripper.grasp()))
    phases.append(_run_linear(cell, "lift", lift, rotation, target + _up(config.lift_height)))
    state = cell.gripper.state()
    return GraspResult(
        phases=tuple(phases),
        end_joints=cell.arm.joint_positions(),
        holding=state.object_detected,
        width=state.width,
    )


def place_in_bin(cell: Cell, *, q_start: ArrayLike | None = None) -> PlaceResult:
    """Carry what the jaws hold to above the bin and open there.

    Raises:
        UnreachablePoseError: if the drop pose above the bin cannot be reached (nothing moved).
    """
    config = cell.config
    q0 = _start(cell, q_start)
    bx, by, bz = config.bin_position
    drop = np.array([bx, by, bz + config.bin_size[2] + DROP_CLEARANCE])
    # Turn the wrist with the base, so the carry is mostly a joint-1 swing.
    T_now = cell.model.fk_tcp(q0)
    yaw_now = math.atan2(T_now[1, 0], T_now[0, 0])
    swing = math.atan2(by, bx) - math.atan2(T_now[1, 3], T_now[0, 3])
    _, q_drop = _top_down_ik(cell, drop, yaw_now + swing, q0)
    carry = cell.planner.move_joints(q0, q_drop)
    phases = (_run(cell, "carry", carry), Phase("release", cell.gripper.open()))
    return PlaceResult(phases=phases, end_joints=cell.arm.joint_positions())


def execute_shift(
    cell: Cell,
    *,
    position: ArrayLike,
    yaw: float,
    push_length: float | None = None,
    q_start: ArrayLike | None = None,
) -> ShiftResult:
    """Close the jaws, descend beside the start point, push straight along ``yaw``, retract upward.

    Args:
        cell: the cell to act on.
        position: where the closed fingertips touch down, base frame, m.
        yaw: push direction in the table plane, rad.
        push_length: push distance, m (default: the configured push length).
        q_start: joint angles the plan starts from (default: the arm's measured posture).

    Raises:
        UnreachablePoseError: if any pose along the push cannot be reached (nothing moved).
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
    yaw_used, q_above = _top_down_ik(cell, start + up, yaw, q0)
    rotation = top_down_rotation(yaw_used)
    approach = cell.planner.move_joints(q0, q_above)
    descend = cell.planner.move_linear(q_above, make_transform(rotation, start))
    push = cell.planner.move_linear(descend.end, make_transform(rotation, end))
    retract = cell.planner.move_linear(push.end, make_transform(rotation, end + up))

    phases = [Phase("close", cell.gripper.grasp()), _run(cell, "approach", approach)]
    for name, trajectory, goal in (
        ("descend", descend, start),
        ("push", push, end),
        ("retract", retract, end + up),
    ):
        phases.append(_run_linear(cell, name, trajectory, rotation, goal))
    return ShiftResult(phases=tuple(phases), end_joints=cell.arm.joint_positions())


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


def _run_linear(
    cell: Cell, name: str, planned: JointTrajectory, rotation: NDArray[np.float64], goal: NDArray[np.float64]
) -> Phase:
    """Run a straight-line segment planned ahead; re-plan it from the measured joints if contact (an
    object under the fingers, a stalled grasp) has moved the arm off the planned start."""
    q_now = cell.arm.joint_positions()
    if float(np.max(np.abs(q_now - planned.start))) > REPLAN_TOLERANCE:
        planned = cell.planner.move_linear(q_now, make_transform(rotation, goal))
    return _run(cell, name, planned)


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


def _top_down_ik(
    cell: Cell, position: NDArray[np.float64], yaw: float, q_seed: NDArray[np.float64]
) -> tuple[float, NDArray[np.float64]]:
    """IK of a top-down TCP at ``yaw`` or ``yaw + pi`` (the jaws are symmetric): the one nearer the seed.

    Returns:
        The yaw used and its joint angles.

    Raises:
        UnreachablePoseError: if neither orientation is reachable.
    """
    solutions: list[tuple[float, float, NDArray[np.float64]]] = []
    errors: list[str] = []
    for candidate in (yaw, yaw + math.pi):
        wrapped = math.atan2(math.sin(candidate), math.cos(candidate))
        T: Matrix4 = make_transform(top_down_rotation(wrapped), position)
        try:
            q = cell.model.ik(T, q_seed)
        except UnreachablePoseError as err:
            errors.append(str(err))
            continue
        solutions.append((float(np.abs(q - q_seed).max()), wrapped, q))
    if not solutions:
        raise UnreachablePoseError(
            f"top-down TCP at {np.round(position, 4).tolist()} is unreachable at yaw "
            f"{math.degrees(yaw):.1f} deg and its opposite: {errors[0]}"
        )
    _, yaw_used, q = min(solutions, key=lambda s: s[0])
    return yaw_used, q
