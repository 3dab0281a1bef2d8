"""The physics client's settings and the static furniture: the table and the bin.

One implementation for the simulated cell (``SimWorld``) and for scene work in bare clients (scene
generation, tests), so a scene settled in either rests the same way in the other.
"""

from __future__ import annotations

import pybullet as p

from hardware.pybullet.boxes import box_compound_shapes
from hardware.pybullet.quiet import quiet_native_output

PHYSICS_HZ = 240
GRAVITY = 9.81
SOLVER_ITERATIONS = 100

# Table top in the base frame: well beyond the default workspace (x 0.36..0.808, y +-0.224) and the bin.
TABLE_CENTER_XY = (0.45, 0.0)
TABLE_SIZE = (1.50, 1.60, 0.05)
# Bullet multiplies the two bodies' friction coefficients; 1.0 makes each object's own value the one
# that acts between it and the table.
TABLE_FRICTION = 1.0
BIN_WALL = 0.01
BIN_RGBA = (0.2, 0.35, 0.6, 1.0)


def connect_direct(*, gui: bool = False) -> int:
    """A new PyBullet client (headless unless ``gui``) with gravity, a 240 Hz step and the solver settings.

    Raises:
        RuntimeError: if PyBullet cannot open a client.
    """
    with quiet_native_output():
        client_id = p.connect(p.GUI if gui else p.DIRECT)
    if client_id < 0:
        raise RuntimeError("PyBullet could not open a physics client")
    p.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=client_id)
    p.setTimeStep(1.0 / PHYSICS_HZ, physicsClientId=client_id)
    p.setPhysicsEngineParameter(numSolverIterations=SOLVER_ITERATIONS, physicsClientId=client_id)
    return int(client_id)


def add_table(
    client_id: int,
    *,
    height: float = 0.0,
    center_xy: tuple[float, float] = TABLE_CENTER_XY,
    size: tuple[float, float, float] = TABLE_SIZE,
) -> int:
    """Add the table: a static box whose top face is at z = ``height``.

    Args:
        client_id: PyBullet client.
        height: table-top height in the base frame (m).
        center_xy: centre of the table top (m).
        size: table sides x, y and thickness (m).

    Returns:
        The table's body id.

    Raises:
        ValueError: if a side is not positive.
    """
    if min(size) <= 0:
        raise ValueError(f"table sides must be positive, got {size}")
    half = [size[0] / 2, size[1] / 2, size[2] / 2]
    center = [center_xy[0], center_xy[1], height - size[2] / 2]
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client_id)
    visual = p.createVisualShape(
        p.GEOM_BOX, halfExtents=half, rgbaColor=[0.55, 0.5, 0.45, 1.0], physicsClientId=client_id
    )
    body = p.createMultiBody(0.0, shape, visual, center, physicsClientId=client_id)
    p.changeDynamics(body, -1, lateralFriction=TABLE_FRICTION, physicsClientId=client_id)
    return int(body)


def add_bin(
    client_id: int,
    position: tuple[float, float, float],
    size: tuple[float, float, float],
    *,
    wall: float = BIN_WALL,
) -> int:
    """Add an open static bin: a floor and four walls in one body.

    Args:
        client_id: PyBullet client.
        position: centre of the bin's outer bottom face (``CellConfig.bin_position``).
        size: outer sides x, y and height (``CellConfig.bin_size``).
        wall: wall and floor thickness (m).

    Returns:
        The bin's body id.

    Raises:
        ValueError: if the walls do not fit inside the bin's sides.
    """
    sx, sy, sz = size
    if wall <= 0 or min(sx, sy, sz) <= 2 * wall:
        raise ValueError(f"bin sides {size} must exceed twice the wall thickness {wall}")
    halves = [
        [sx / 2, sy / 2, wall / 2],
        [wall / 2, sy / 2, sz / 2],
        [wall / 2, sy / 2, sz / 2],
        [sx / 2, wall / 2, sz / 2],
        [sx / 2, wall / 2, sz / 2],
    ]
    offsets = [
        [0.0, 0.0, wall / 2],
        [sx / 2 - wall / 2, 0.0, sz / 2],
        [-sx / 2 + wall / 2, 0.0, sz / 2],
        [0.0, sy / 2 - wall / 2, sz / 2],
        [0.0, -sy / 2 + wall / 2, sz / 2],
    ]
    shape, visual = box_compound_shapes(client_id, halves, offsets, BIN_RGBA)
    body = p.createMultiBody(0.0, shape, visual, list(position), physicsClientId=client_id)
    return int(body)
