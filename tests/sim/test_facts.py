"""Simulator facts: poses, the held object, the Eq. 5 distance, objects that left the workspace."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from adqn.sim.facts import (
    held_object,
    nearest_object,
    nearest_object_distance,
    object_poses,
    objects_out_of_workspace,
)
from adqn.sim.objects import ObjectSpec, spawn
from hardware.config import Workspace

CUBE = ObjectSpec(kind="box", dimensions=(0.04, 0.04, 0.04))


def _two_finger_gripper(client: int, centre: tuple[float, float, float], gap: float) -> int:
    """A static palm with two box fingers on prismatic joints along x, ``gap`` apart between their faces."""
    finger = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.005, 0.01, 0.02], physicsClientId=client)
    palm = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.05, 0.01, 0.005], physicsClientId=client)
    offset = gap / 2 + 0.005
    return int(
        p.createMultiBody(
            0.0,
            palm,
            -1,
            centre,
            linkMasses=[0.05, 0.05],
            linkCollisionShapeIndices=[finger, finger],
            linkVisualShapeIndices=[-1, -1],
            linkPositions=[[-offset, 0.0, -0.03], [offset, 0.0, -0.03]],
            linkOrientations=[[0, 0, 0, 1]] * 2,
            linkInertialFramePositions=[[0, 0, 0]] * 2,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * 2,
            linkParentIndices=[0, 0],
            linkJointTypes=[p.JOINT_PRISMATIC] * 2,
            linkJointAxis=[[1, 0, 0]] * 2,
            physicsClientId=client,
        )
    )


def test_held_object_needs_both_fingers(client: int) -> None:
    cube = spawn(client, CUBE, (0.5, 0.0, 0.02), (0, 0, 0, 1))
    other = spawn(client, CUBE, (0.6, 0.0, 0.02), (0, 0, 0, 1))
    gripper = _two_finger_gripper(client, (0.5, 0.0, 0.05), gap=0.039)  # pads press 0.5 mm into the cube
    p.performCollisionDetection(physicsClientId=client)
    fingers = (0, 1)
    assert held_object(client, gripper_id=gripper, finger_links=fingers, object_ids=[other, cube]) == cube
    p.resetJointState(gripper, 0, -0.01, physicsClientId=client)  # left finger opens by 1 cm
    p.performCollisionDetection(physicsClientId=client)
    assert held_object(client, gripper_id=gripper, finger_links=fingers, object_ids=[other, cube]) is None
    assert p.getContactPoints(bodyA=gripper, bodyB=cube, linkIndexA=1, physicsClientId=client)


def test_nearest_object_distance_by_hand(client: int) -> None:
    a = spawn(client, CUBE, (0.50, 0.00, 0.02), (0, 0, 0, 1))
    b = spawn(client, CUBE, (0.60, 0.10, 0.02), (0, 0, 0, 1))
    gripper_centre = (0.58, 0.05, 0.10)
    # |(0.02, 0.05, -0.08)| = sqrt(0.0004 + 0.0025 + 0.0064) to b; |(-0.08, -0.05, -0.08)| to a.
    assert nearest_object(client, gripper_centre, [a, b]).body == b
    assert nearest_object_distance(client, gripper_centre, [a, b]) == pytest.approx(math.sqrt(0.0093))
    assert nearest_object_distance(client, gripper_centre, [a]) == pytest.approx(math.sqrt(0.0153))
    with pytest.raises(ValueError, match="no objects"):
        nearest_object(client, gripper_centre, [])
    with pytest.raises(ValueError, match="three finite"):
        nearest_object(client, (0.5, float("nan"), 0.1), [a])


def test_out_of_workspace_detection(client: int) -> None:
    inside = spawn(client, CUBE, (0.50, 0.00, 0.02), (0, 0, 0, 1))
    beyond_x = spawn(client, CUBE, (0.85, 0.00, 0.02), (0, 0, 0, 1))
    beyond_y = spawn(client, CUBE, (0.50, -0.25, 0.02), (0, 0, 0, 1))
    fallen = spawn(client, CUBE, (0.50, 0.10, -0.30), (0, 0, 0, 1))  # below the table top, as if dropped off
    on_edge = spawn(client, CUBE, (0.808, 0.224, 0.02), (0, 0, 0, 1))  # on the boundary counts as inside
    bodies = [inside, beyond_x, beyond_y, fallen, on_edge]
    assert objects_out_of_workspace(client, bodies, Workspace()) == [beyond_x, beyond_y, fallen]
    assert objects_out_of_workspace(client, [fallen], Workspace(), table_height=-0.5) == []


def test_object_poses_in_order(client: int) -> None:
    quat = (0.0, 0.0, math.sin(0.2), math.cos(0.2))
    a = spawn(client, CUBE, (0.5, 0.0, 0.02), quat)
    b = spawn(client, CUBE, (0.6, 0.1, 0.02), (0, 0, 0, 1))
    poses = object_poses(client, [b, a])
    assert [pose.body for pose in poses] == [b, a]
    assert np.allclose(poses[1].position, (0.5, 0.0, 0.02)) and np.allclose(poses[1].quat_xyzw, quat)
