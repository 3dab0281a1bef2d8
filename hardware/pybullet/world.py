"""The simulated world: one PyBullet client, the fixed 240 Hz step, the table, the bin and the clock.

The world knows nothing of goals or learning. The robot base frame is the world frame; the table top
lies at ``CellConfig.table_height``. Every PyBullet call passes ``physicsClientId`` explicitly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from hardware.config import CellConfig
from hardware.interfaces import Clock

PHYSICS_HZ = 240
TIME_STEP = 1.0 / PHYSICS_HZ
GRAVITY = 9.81

# The table covers the robot's front half-space well beyond the workspace and the bin.
TABLE_X = (-0.30, 1.20)
TABLE_Y = (-0.80, 0.80)
TABLE_THICKNESS = 0.05
BIN_WALL = 0.01
# Bullet multiplies the two bodies' friction coefficients; 1.0 lets each object's own value act.
FURNITURE_FRICTION = 1.0


@dataclass(frozen=True)
class BinGeometry:
    """Where the bin is: centre of its outer floor face, outer size (x, y, height) and wall thickness."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    wall: float = BIN_WALL

    def contains_xy(self, point: np.ndarray, margin: float = 0.0) -> bool:
        """Whether (x, y) lies inside the bin's inner footprint shrunk by ``margin``."""
        half_x = self.size[0] / 2 - self.wall - margin
        half_y = self.size[1] / 2 - self.wall - margin
        return abs(point[0] - self.center[0]) <= half_x and abs(point[1] - self.center[1]) <= half_y

    @property
    def floor_top(self) -> float:
        """Height of the bin's inner floor surface."""
        return self.center[2] + self.wall


class SimWorld:
    """A PyBullet DIRECT (or GUI) client with gravity, a table and a bin, stepped at 240 Hz.

    Args:
        config: the cell whose table height and bin this world builds.
        gui: open the PyBullet GUI instead of a headless DIRECT client.
    """

    def __init__(self, config: CellConfig, *, gui: bool = False) -> None:
        self.config = config
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        if self.client < 0:
            raise RuntimeError("PyBullet could not open a physics client")
        self.steps = 0
        p.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=self.client)
        p.setTimeStep(TIME_STEP, physicsClientId=self.client)
        self.table_id = self._add_table()
        self.bin = BinGeometry(center=config.bin_position, size=config.bin_size)
        self.bin_id = self._add_bin()

    @property
    def time(self) -> float:
        """Simulated seconds since the world was built (steps / 240)."""
        return self.steps * TIME_STEP

    @property
    def is_connected(self) -> bool:
        """Whether the physics client is still open."""
        return self.client >= 0 and bool(p.isConnected(physicsClientId=self.client))

    def step(self, n: int = 1) -> None:
        """Advance physics by ``n`` fixed steps of 1/240 s."""
        for _ in range(n):
            p.stepSimulation(physicsClientId=self.client)
        self.steps += n

    def save_state(self) -> int:
        """Snapshot the physics state in memory; returns an id for :meth:`restore_state`."""
        return int(p.saveState(physicsClientId=self.client))

    def restore_state(self, state_id: int) -> None:
        """Return physics to a snapshot taken with :meth:`save_state` (same bodies must exist).

        The simulated clock keeps running forward: time is not part of the physics state.
        """
        p.restoreState(stateId=state_id, physicsClientId=self.client)

    def remove_state(self, state_id: int) -> None:
        """Free a snapshot taken with :meth:`save_state`."""
        p.removeState(state_id, physicsClientId=self.client)

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if self.is_connected:
            p.disconnect(physicsClientId=self.client)
        self.client = -1

    def _add_table(self) -> int:
        half = [(TABLE_X[1] - TABLE_X[0]) / 2, (TABLE_Y[1] - TABLE_Y[0]) / 2, TABLE_THICKNESS / 2]
        center = [
            (TABLE_X[0] + TABLE_X[1]) / 2,
            (TABLE_Y[0] + TABLE_Y[1]) / 2,
            self.config.table_height - TABLE_THICKNESS / 2,
        ]
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=self.client)
        visual = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half, rgbaColor=[0.55, 0.5, 0.45, 1.0], physicsClientId=self.client
        )
        body = p.createMultiBody(0.0, shape, visual, center, physicsClientId=self.client)
        p.changeDynamics(body, -1, lateralFriction=FURNITURE_FRICTION, physicsClientId=self.client)
        return int(body)

    def _add_bin(self) -> int:
        sx, sy, sz = self.bin.size
        w = self.bin.wall
        # Floor plus four walls, one static compound body; positions are relative to the floor centre.
        halves = [
            [sx / 2, sy / 2, w / 2],
            [w / 2, sy / 2, sz / 2],
            [w / 2, sy / 2, sz / 2],
            [sx / 2, w / 2, sz / 2],
            [sx / 2, w / 2, sz / 2],
        ]
        offsets = [
            [0.0, 0.0, w / 2],
            [sx / 2 - w / 2, 0.0, sz / 2],
            [-sx / 2 + w / 2, 0.0, sz / 2],
            [0.0, sy / 2 - w / 2, sz / 2],
            [0.0, -sy / 2 + w / 2, sz / 2],
        ]
        kinds = [p.GEOM_BOX] * len(halves)
        shape = p.createCollisionShapeArray(
            kinds, halfExtents=halves, collisionFramePositions=offsets, physicsClientId=self.client
        )
        visual = p.createVisualShapeArray(
            kinds,
            halfExtents=halves,
            visualFramePositions=offsets,
            rgbaColors=[[0.2, 0.35, 0.6, 1.0]] * len(halves),
            physicsClientId=self.client,
        )
        body = p.createMultiBody(0.0, shape, visual, list(self.bin.center), physicsClientId=self.client)
        p.changeDynamics(body, -1, lateralFriction=FURNITURE_FRICTION, physicsClientId=self.client)
        return int(body)


class SimClock(Clock):
    """Simulated time: ``now()`` is steps / 240 and ``sleep()`` steps physics."""

    def __init__(self, world: SimWorld) -> None:
        self.world = world

    def now(self) -> float:
        """Simulated seconds since the world was built."""
        return self.world.time

    def sleep(self, seconds: float) -> None:
        """Step physics for ``seconds`` (rounded to whole 1/240 s steps).

        Raises:
            ValueError: if ``seconds`` is negative or not finite.
        """
        if not np.isfinite(seconds) or seconds < 0:
            raise ValueError(f"sleep needs a finite, non-negative duration, got {seconds}")
        self.world.step(round(seconds * PHYSICS_HZ))
