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
from hardware.pybullet.furniture import BIN_WALL, PHYSICS_HZ, add_bin, add_table, connect_direct

TIME_STEP = 1.0 / PHYSICS_HZ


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
        self.client = connect_direct(gui=gui)
        self.steps = 0
        self.table_id = add_table(self.client, height=config.table_height)
        self.bin = BinGeometry(center=config.bin_position, size=config.bin_size)
        self.bin_id = add_bin(self.client, config.bin_position, config.bin_size, wall=self.bin.wall)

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
