"""Heightmaps of a PyBullet-rendered scene (two noisy D435-like views) against the simulator's truth."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from adqn.perception.grid import HeightmapSpec
from adqn.sim.env import SimEnv
from adqn.sim.objects import ObjectSpec
from adqn.sim.scene import Scene, SceneObject
from hardware.config import CellConfig

# (x, y, sides) of boxes resting flat, upright: their top faces are the true heights.
BOXES = [
    (0.45, -0.12, (0.05, 0.05, 0.05)),
    (0.60, 0.05, (0.04, 0.08, 0.03)),
    (0.72, -0.05, (0.06, 0.04, 0.08)),
    (0.52, 0.15, (0.03, 0.03, 0.10)),
]


@pytest.fixture(scope="module")
def observed() -> tuple[SimEnv, np.ndarray, list[int]]:
    objects = tuple(
        SceneObject(
            spec=ObjectSpec(kind="box", dimensions=sides, mass=0.1),
            position=(x, y, sides[2] / 2),
            quat_xyzw=(0.0, 0.0, 0.0, 1.0),
        )
        for x, y, sides in BOXES
    )
    env = SimEnv(CellConfig(), HeightmapSpec())
    env.reset(scene=Scene(name="boxes", objects=objects))
    heightmaps = env.observe()
    yield env, heightmaps.depth, list(env.objects)
    env.close()


def _footprint(
    spec: HeightmapSpec, center: np.ndarray, sides: tuple[float, ...], shrink: float
) -> np.ndarray:
    rows, cols = np.mgrid[0 : spec.height, 0 : spec.width]
    x = spec.x_min + (cols + 0.5) * spec.resolution
    y = spec.y_min + (rows + 0.5) * spec.resolution
    return (np.abs(x - center[0]) < sides[0] / 2 - shrink) & (np.abs(y - center[1]) < sides[1] / 2 - shrink)


def test_object_heights_match_the_simulator(observed: tuple[SimEnv, np.ndarray, list[int]]) -> None:
    env, depth, bodies = observed
    errors = []
    for body, (_, _, sides) in zip(bodies, BOXES, strict=True):
        position, _ = p.getBasePositionAndOrientation(body, physicsClientId=env.client)
        top = position[2] + sides[2] / 2
        mask = _footprint(env.spec, np.asarray(position), sides, shrink=0.004)
        assert mask.sum() > 20
        errors.append(np.abs(depth[mask] - top))
    median = float(np.median(np.concatenate(errors)))
    assert median < 0.003, f"median height error on object pixels {median * 1000:.2f} mm"


def test_bare_table_reads_zero(observed: tuple[SimEnv, np.ndarray, list[int]]) -> None:
    env, depth, bodies = observed
    clear = np.ones_like(depth, dtype=bool)
    for body, (_, _, sides) in zip(bodies, BOXES, strict=True):
        position, _ = p.getBasePositionAndOrientation(body, physicsClientId=env.client)
        grown = tuple(s + 0.03 for s in sides)
        clear &= ~_footprint(env.spec, np.asarray(position), grown, shrink=0.0)
    assert float(np.median(np.abs(depth[clear]))) < 0.002
