"""Which objects admit a collision-free top-down grasp, measured from privileged simulator geometry.

A grasp of an object is the gripper straight above its centre, jaws open to the 2F-85's 85 mm, fingertips
where :func:`adqn.actions.make_action` puts them (20 mm below the object's top, at least 10 mm above the
table). It is feasible at a yaw if the two open fingers and the gripper's body, placed there as collision
boxes, stay clear of every other body and of the object itself (the object must fit between the jaws).
Only geometry is queried (``getClosestPoints`` with free collision shapes): nothing is stepped or moved,
so the check is cheap enough to run before every action of an oracle.

Box sizes are the gripper's in the cell's URDF: fingers 10 mm along the closing axis, 22 mm across it and
60 mm tall above the tips; the body 80 x 130 mm, from 60 to 200 mm above the tips.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p
from numpy.typing import NDArray

from adqn.actions import NUM_ROTATIONS, rotation_yaw
from hardware.config import GripperConfig
from hardware.pybullet.quiet import quiet_native_output

_JAWS = GripperConfig()  # the 2F-85 as the cell's configuration describes it
OPENING = _JAWS.max_width  # m between the open jaws' pads
FINGER_HALF = (
    _JAWS.finger_thickness / 2,
    _JAWS.finger_width / 2,
    0.03,
)  # along the closing axis, across it, up
JAWS_HALF = (OPENING / 2 + 2 * FINGER_HALF[0], FINGER_HALF[1], FINGER_HALF[2])  # pads and the gap
BODY_HALF = (0.04, 0.065, 0.07)
BODY_BOTTOM = 0.06  # m above the fingertips
GRASP_DEPTH = 0.02  # fingertips this far below the object's top (make_action's default)
MIN_TIP_HEIGHT = 0.01  # and never lower than this above the table
MARGIN = 0.002  # m of air a feasible grasp leaves around every box
QUERY_DISTANCE = 0.02  # clearances are measured up to this; anything farther counts as this far
NEAR = 0.25  # m: objects farther apart than this cannot touch each other's grasp boxes

# A grasp at yaw and yaw + pi is the same grasp: the first half of the network's rotations covers all.
GRASP_ROTATIONS: tuple[int, ...] = tuple(range(NUM_ROTATIONS // 2))


@dataclass(frozen=True)
class GraspFit:
    """How well a top-down grasp of one object fits at one yaw.

    Attributes:
        body: the object's body id.
        rotation: rotation index k (yaw k x 22.5 deg, the jaws' closing axis).
        clearance: the smallest distance from the grasp's boxes to any body (m, negative: overlap), capped
            at ``QUERY_DISTANCE``.
        position: the TCP position of the grasp (between the fingertips), base frame.
        surface_height: the object's top above the table (m), what a heightmap shows at its centre.
    """

    body: int
    rotation: int
    clearance: float
    position: NDArray[np.float64]
    surface_height: float

    @property
    def feasible(self) -> bool:
        """Whether the open gripper fits without touching anything."""
        return self.clearance > MARGIN


class GraspProbe:
    """The gripper's collision boxes in one client, for grasp-fit queries (remove them with :meth:`close`).

    Args:
        client_id: PyBullet client.
        table_height: table-top height (the grasp height's floor).
    """

    def __init__(self, client_id: int, *, table_height: float = 0.0) -> None:
        self.client_id = client_id
        self.table_height = table_height
        self._finger = p.createCollisionShape(p.GEOM_BOX, halfExtents=FINGER_HALF, physicsClientId=client_id)
        self._body = p.createCollisionShape(p.GEOM_BOX, halfExtents=BODY_HALF, physicsClientId=client_id)
        self._jaws = p.createCollisionShape(p.GEOM_BOX, halfExtents=JAWS_HALF, physicsClientId=client_id)

    def close(self) -> None:
        """Remove the probe's collision shapes from the client."""
        # Bullet prints a "TODO: dealloc" note for every removed shape; nothing is wrong.
        with quiet_native_output():
            for shape in (self._finger, self._body, self._jaws):
                p.removeCollisionShape(shape, physicsClientId=self.client_id)

    def __enter__(self) -> GraspProbe:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def fits(self, body: int, obstacles: Sequence[int]) -> list[GraspFit]:
        """The grasp fit of ``body`` at every distinct yaw (``GRASP_ROTATIONS``), against ``obstacles``."""
        cid = self.client_id
        centre = np.asarray(p.getBasePositionAndOrientation(body, physicsClientId=cid)[0])
        top = p.getAABB(body, physicsClientId=cid)[1][2]
        tip = self.table_height + max(top - self.table_height - GRASP_DEPTH, MIN_TIP_HEIGHT)
        tcp = np.array([centre[0], centre[1], tip])
        near = [b for b in obstacles if b != body and _near(cid, b, centre)]
        lift = np.array([0.0, 0.0, FINGER_HALF[2]])
        body_centre = list(tcp + np.array([0.0, 0.0, BODY_BOTTOM + BODY_HALF[2]]))
        fits = []
        for rotation in GRASP_ROTATIONS:
            yaw = rotation_yaw(rotation)
            quat = list(p.getQuaternionFromEuler([0.0, 0.0, yaw]))
            axis = np.array([math.cos(yaw), math.sin(yaw), 0.0])
            offset = OPENING / 2 + FINGER_HALF[0]
            fingers = [(self._finger, list(tcp + side * offset * axis + lift), quat) for side in (1.0, -1.0)]
            gripper_body = (self._body, body_centre, quat)
            # The object itself need only fit between the pads; anything else must stay out of the whole
            # span the jaws sweep while closing, so a thin wall between a pad and the object counts.
            clearance = self._clearance(body, [*fingers, gripper_body])
            jaws = [(self._jaws, list(tcp + lift), quat), gripper_body]
            for other in near:
                clearance = min(clearance, self._clearance(other, jaws))
            fits.append(GraspFit(body, rotation, clearance, tcp, top - self.table_height))
        return fits

    def _clearance(self, other: int, boxes: list[tuple[int, list[float], list[float]]]) -> float:
        clearance = QUERY_DISTANCE
        for shape, position, quat in boxes:
            points = p.getClosestPoints(
                bodyA=other,
                bodyB=-1,
                distance=QUERY_DISTANCE,
                collisionShapeB=shape,
                collisionShapePositionB=position,
                collisionShapeOrientationB=quat,
                physicsClientId=self.client_id,
            )
            clearance = min([clearance, *(float(point[8]) for point in points)])
        return clearance


def _near(client_id: int, body: int, centre: NDArray[np.float64]) -> bool:
    """Whether ``body``'s bounding box comes within ``NEAR`` of ``centre`` (walls are long, objects small)."""
    low, high = (np.asarray(v) for v in p.getAABB(body, physicsClientId=client_id))
    gap = np.maximum(0.0, np.maximum(low[:2] - centre[:2], centre[:2] - high[:2]))
    return float(np.linalg.norm(gap)) < NEAR


def best_fits(
    client_id: int, objects: Sequence[int], *, obstacles: Sequence[int] = (), table_height: float = 0.0
) -> list[GraspFit]:
    """Each object's best-fitting grasp (the yaw of largest clearance), in the order of ``objects``.

    Args:
        client_id: PyBullet client.
        objects: body ids of the objects to grasp; each is an obstacle to the others.
        obstacles: further bodies the gripper must not touch (the tray's walls).
        table_height: table-top height.
    """
    everything = [*objects, *obstacles]
    with GraspProbe(client_id, table_height=table_height) as probe:
        return [max(probe.fits(body, everything), key=lambda fit: fit.clearance) for body in objects]


def graspable_objects(
    client_id: int, objects: Sequence[int], *, obstacles: Sequence[int] = (), table_height: float = 0.0
) -> list[GraspFit]:
    """The objects that admit a collision-free top-down grasp now, each with its best-fitting grasp.

    Args:
        client_id: PyBullet client (a :class:`adqn.sim.env.SimEnv`'s ``client``, or a bare one).
        objects: body ids of the objects; each is an obstacle to the others.
        obstacles: further bodies the gripper must not touch (the tray's walls).
        table_height: table-top height.
    """
    fits = best_fits(client_id, objects, obstacles=obstacles, table_height=table_height)
    return [fit for fit in fits if fit.feasible]
