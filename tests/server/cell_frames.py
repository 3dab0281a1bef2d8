"""Frames of the simulated cell's overhead and oblique D435-like cameras, for the server's tests."""

from __future__ import annotations

from collections.abc import Sequence

from adqn.sim.env import SimEnv
from adqn.sim.objects import ObjectSpec
from adqn.sim.scene import Scene, SceneObject
from hardware.config import CellConfig
from hardware.types import RGBDFrame
from tests.inference import TINY_SPEC

Box = tuple[float, float, tuple[float, float, float]]  # x, y and sides (m)


def render_scenes(scenes: Sequence[Sequence[Box]]) -> list[list[RGBDFrame]]:
    """One capture (overhead, oblique) of each scene of boxes resting on the table."""
    env = SimEnv(CellConfig(), TINY_SPEC)
    try:
        captures = []
        for index, boxes in enumerate(scenes):
            objects = tuple(
                SceneObject(
                    spec=ObjectSpec(kind="box", dimensions=sides),
                    position=(x, y, sides[2] / 2),
                    quat_xyzw=(0, 0, 0, 1),
                )
                for x, y, sides in boxes
            )
            env.reset(scene=Scene(name=f"boxes {index}", objects=objects))
            captures.append(env.capture())
        return captures
    finally:
        env.close()
