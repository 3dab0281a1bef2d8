"""Shared by the pick-loop tests: simulated cells with scenes, and devices that fail on purpose."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from adqn.perception.grid import HeightmapSpec
from adqn.pickloop.loop import park
from adqn.sim.arrangements import make_scene
from adqn.sim.env import SimEnv
from adqn.sim.scene import Scene
from hardware.cell import Cell
from hardware.config import CellConfig, Workspace
from hardware.errors import RobotFaultError
from hardware.interfaces import Arm, ArmWrapper, CameraWrapper, Gripper, GripperWrapper, RGBDCamera
from hardware.types import JointTrajectory, RGBDFrame

# Objects dropped here pile up around the workspace centre (the scene generator shrinks it by 0.10 m).
CENTRE = Workspace(x_min=0.47, x_max=0.70, y_min=-0.115, y_max=0.115)


@contextmanager
def sim_env(*, objects: int = 3, seed: int = 1, scene: Scene | None = None) -> Iterator[SimEnv]:
    """The default simulated cell with a clutter of test-split objects (or ``scene``) loaded."""
    config = CellConfig()
    env = SimEnv(config, HeightmapSpec.from_workspace(config.workspace), split="test", seed=seed)
    try:
        if scene is None:
            env.reset(kind="clutter", objects=objects, seed=seed)
        else:
            env.reset(scene=scene)
        park(env.cell)  # the loop's start: above the bin (the environment's rest lies outside the safety box)
        yield env
    finally:
        env.close()


def centre_scene(objects: int, seed: int, path: Path | None = None) -> Scene:
    """A pile of test-split objects at the workspace centre (optionally saved to ``path``)."""
    scene = make_scene("clutter", objects, seed, "test", CENTRE)
    if path is not None:
        scene.save(path)
    return scene


def cell_view(
    cell: Cell,
    *,
    arm: Arm | None = None,
    gripper: Gripper | None = None,
    cameras: dict[str, RGBDCamera] | None = None,
) -> Cell:
    """The same cell with some devices swapped for the given ones."""
    return Cell(
        config=cell.config,
        arm=arm or cell.arm,
        gripper=gripper or cell.gripper,
        clock=cell.clock,
        model=cell.model,
        planner=cell.planner,
        cameras=cameras if cameras is not None else dict(cell.cameras),
    )


class EmptyDepthCamera(CameraWrapper):
    """A camera whose first ``failures`` captures come back with no valid depth pixel."""

    def __init__(self, inner: RGBDCamera, *, failures: int) -> None:
        super().__init__(inner)
        self.failures = failures
        self.captures = 0

    def capture(self) -> RGBDFrame:
        frame = self.inner.capture()
        self.captures += 1
        if self.captures <= self.failures:
            frame.depth = np.zeros_like(frame.depth)
        return frame


class FaultyArm(ArmWrapper):
    """An arm that reports a controller fault on its ``fail_at``-th trajectory (1-based)."""

    def __init__(self, inner: Arm, *, fail_at: int) -> None:
        super().__init__(inner)
        self.fail_at = fail_at
        self.executed = 0
        self.stops = 0

    def execute(self, trajectory: JointTrajectory) -> None:
        self.executed += 1
        if self.executed == self.fail_at:
            raise RobotFaultError("joint 4 torque limit exceeded (injected)")
        self.inner.execute(trajectory)

    def stop(self) -> None:
        self.stops += 1
        self.inner.stop()


class HookedGripper(GripperWrapper):
    """A gripper that calls ``on_grasp`` as each grasp starts (to inject events mid-motion)."""

    def __init__(self, inner: Gripper, on_grasp: Callable[[], None]) -> None:
        super().__init__(inner)
        self.on_grasp = on_grasp

    def grasp(self, *, speed: float | None = None, force: float | None = None) -> float:
        self.on_grasp()
        return self.inner.grasp(speed=speed, force=force)
