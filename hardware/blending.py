"""A pick timed like a fast cell's: via points passed moving, the lift and the carry one motion.

The approach is a joint move that reaches the pre-grasp pose already descending, at the velocity with
which the straight descent starts; the lift leaves the grasp straight up and ends still rising, and the
carry to the bin goes on from that velocity. Only the grasp (to close the jaws) and the drop pose (to
open them) are passed at rest. Each segment is a ruckig trajectory; the straight ones keep their
Cartesian limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hardware.cell import Cell
from hardware.transforms import Matrix4
from hardware.types import JointTrajectory


@dataclass(frozen=True)
class BlendedPick:
    """The four arm motions of a blended pick, each starting in the state the one before ends in."""

    approach: JointTrajectory
    descend: JointTrajectory
    lift: JointTrajectory
    carry: JointTrajectory


def blend_speed(cell: Cell) -> float:
    """TCP speed at the blended via points (pre-grasp on the way down, the lift's end on the way up), m/s:
    the straight lines' speed cap, so neither line slows down to meet the joint move."""
    return cell.config.motion.cartesian_speed * cell.config.motion.velocity_scale


def plan_blended_pick(
    cell: Cell,
    *,
    q_start: NDArray[np.float64],
    q_pre: NDArray[np.float64],
    grasp_pose: Matrix4,
    lift_pose: Matrix4,
    q_drop: NDArray[np.float64],
) -> BlendedPick:
    """Plan approach, descend, lift and carry through the pre-grasp and lift poses without stopping.

    Args:
        cell: the cell (its planner and limits).
        q_start: joints at rest where the approach starts, rad.
        q_pre: joints at the pre-grasp pose, rad.
        grasp_pose: TCP pose where the jaws close (reached at rest).
        lift_pose: TCP pose straight above it where the lift hands over to the carry.
        q_drop: joints above the bin, reached at rest, rad.

    Raises:
        UnreachablePoseError: if a line leaves the arm's reach or cannot be entered or left moving within
            the joint limits.
        ValueError: if a via velocity is beyond the joint limits.
    """
    planner, speed = cell.planner, blend_speed(cell)
    descend = planner.move_linear(q_pre, grasp_pose, start_speed=speed)
    approach = planner.move_joints(
        q_start, q_pre, goal_velocity=descend.velocities[0], goal_acceleration=descend.accelerations[0]
    )
    lift = planner.move_linear(descend.end, lift_pose, end_speed=speed)
    carry = planner.move_joints(
        lift.end, q_drop, start_velocity=lift.velocities[-1], start_acceleration=lift.accelerations[-1]
    )
    return BlendedPick(approach=approach, descend=descend, lift=lift, carry=carry)


def from_measured(trajectory: JointTrajectory, q_now: NDArray[np.float64]) -> JointTrajectory:
    """``trajectory`` started where the arm measurably is: the offset from its first sample fades out
    linearly over its duration, so it still ends exactly where planned.

    A motion that starts moving (after a via point, or a carry cut where a capture was taken) begins where
    the servo's lag at speed has left the arm, a little behind the plan; a joint controller refuses a
    start far from the measured posture, and re-planning from rest would brake the arm.
    """
    offset = np.asarray(q_now, dtype=np.float64) - trajectory.start
    duration = trajectory.duration
    if duration <= 0.0 or not np.any(offset):
        return trajectory
    fade = 1.0 - (trajectory.times - trajectory.times[0]) / duration
    return JointTrajectory(
        times=trajectory.times,
        positions=trajectory.positions + fade[:, None] * offset,
        velocities=trajectory.velocities - offset / duration,
        accelerations=trajectory.accelerations,
    )
