"""Privileged simulator facts, for training rewards and evaluation only (a real cell has none of them).

Object poses, which object the gripper holds, how far the gripper is from the nearest object (the
paper's Eq. 5 distance) and which objects left the workspace.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p
from numpy.typing import ArrayLike, NDArray

from hardware.config import Workspace

# An object this far below the table top has fallen off the table.
FELL_BELOW = 0.02


@dataclass(frozen=True)
class ObjectPose:
    """Where one body is: its base frame (centre of mass) in the robot base frame."""

    body: int
    position: NDArray[np.float64]
    quat_xyzw: NDArray[np.float64]


@dataclass(frozen=True)
class NearestObject:
    """The object nearest to a point and its Euclidean distance (m)."""

    body: int
    distance: float


def object_poses(client_id: int, bodies: Sequence[int]) -> list[ObjectPose]:
    """Current poses of ``bodies``, in the same order."""
    poses = []
    for body in bodies:
        position, quat = p.getBasePositionAndOrientation(body, physicsClientId=client_id)
        poses.append(ObjectPose(body, np.array(position), np.array(quat)))
    return poses


def held_object(
    client_id: int, *, gripper_id: int, finger_links: tuple[int, int], object_ids: Sequence[int]
) -> int | None:
    """The object touched by both fingers, or None.

    Where several objects touch both fingers, the one pressed hardest (largest total normal force) is
    the held one.

    Args:
        client_id: PyBullet client.
        gripper_id: body id of the gripper (or of the arm carrying it).
        finger_links: link indices of the two fingers (or their pads) on that body.
        object_ids: candidate objects.
    """
    best, best_force = None, -1.0
    for body in object_ids:
        forces = []
        for link in finger_links:
            contacts = p.getContactPoints(
                bodyA=gripper_id, bodyB=body, linkIndexA=link, physicsClientId=client_id
            )
            forces.append(sum(c[9] for c in contacts) if contacts else None)
        if forces[0] is None or forces[1] is None:
            continue
        total = float(forces[0] + forces[1])
        if total > best_force:
            best, best_force = body, total
    return best


def nearest_object(client_id: int, point: ArrayLike, object_ids: Sequence[int]) -> NearestObject:
    """The object whose centre is nearest to ``point`` (3D Euclidean distance, the paper's Eq. 5).

    Args:
        client_id: PyBullet client.
        point: (x, y, z) in the base frame, e.g. the gripper's centre between the fingertips.
        object_ids: the objects to measure to.

    Raises:
        ValueError: if there are no objects or the point is not three finite numbers.
    """
    target = np.asarray(point, dtype=np.float64)
    if target.shape != (3,) or not np.isfinite(target).all():
        raise ValueError(f"point must be three finite coordinates, got {np.asarray(point).tolist()}")
    if not object_ids:
        raise ValueError("no objects to measure the distance to")
    distances = [
        float(np.linalg.norm(pose.position - target)) for pose in object_poses(client_id, object_ids)
    ]
    index = int(np.argmin(distances))
    return NearestObject(object_ids[index], distances[index])


def nearest_object_distance(client_id: int, point: ArrayLike, object_ids: Sequence[int]) -> float:
    """Distance (m) from ``point`` to the nearest object centre (see :func:`nearest_object`)."""
    return nearest_object(client_id, point, object_ids).distance


def objects_out_of_workspace(
    client_id: int, object_ids: Sequence[int], workspace: Workspace, *, table_height: float = 0.0
) -> list[int]:
    """The objects whose centre left the workspace footprint or fell below the table top.

    Args:
        client_id: PyBullet client.
        object_ids: the objects to check.
        workspace: the workspace footprint (x, y limits) in the base frame.
        table_height: table-top height; an object 2 cm below it has fallen off.
    """
    return [
        pose.body
        for pose in object_poses(client_id, object_ids)
        if not workspace.contains(pose.position) or pose.position[2] < table_height - FELL_BELOW
    ]
