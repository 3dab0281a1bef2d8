"""The heuristic closes the jaws on faces that hold: a lone prism on its end faces (across its roof it
slides out of the jaws), a box still across its narrow side. Picked in the simulated cell through the
pick loop, from what the fixed cameras see."""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest

from adqn.agents import HeuristicAgent
from adqn.perception.grid import HeightmapSpec
from adqn.pickloop import LoopConfig, Outcome, PickLoop
from adqn.pickloop.loop import park
from adqn.pickloop.record import SimJudge
from adqn.sim.env import SimEnv
from adqn.sim.objects import ObjectSpec
from adqn.sim.scene import Scene, SceneObject
from hardware.config import CellConfig

CAMERAS = ("overhead", "oblique")
# 67 mm across its roof (sloped 44 deg from vertical, steeper than the jaws' friction holds), 63 mm along
# its ridge between two vertical end faces: graspable only along the ridge.
PRISM = ObjectSpec(kind="prism", dimensions=(0.067, 0.063, 0.035))
BOX = ObjectSpec(kind="box", dimensions=(0.07, 0.04, 0.03))


@pytest.fixture(scope="module")
def env() -> Iterator[SimEnv]:
    config = CellConfig()
    sim = SimEnv(config, HeightmapSpec.from_workspace(config.workspace), cameras=CAMERAS, split="test")
    yield sim
    sim.close()


def first_grasp(env: SimEnv, spec: ObjectSpec, *, z: float, yaw: float) -> tuple[Outcome, float, int]:
    """The outcome and yaw (rad) of the heuristic's first grasp at a lone object; objects in the bin."""
    half = yaw / 2
    lone = SceneObject(
        spec=spec, position=(0.58, 0.0, z), quat_xyzw=(0.0, 0.0, math.sin(half), math.cos(half))
    )
    env.reset(scene=Scene(objects=[lone]))
    park(env.cell)
    config = LoopConfig(cameras=CAMERAS, pipeline=False, max_actions=1)
    result = PickLoop(env.cell, HeuristicAgent(), config, judge=SimJudge(env)).run()
    cycle = result.timeline.cycles[0]
    assert cycle.action is not None and result.judge is not None
    in_bin = result.judge["in_bin"]
    assert isinstance(in_bin, int)
    return cycle.outcome, cycle.action.yaw, in_bin


def across(yaw: float, ridge: float) -> float:
    """The angle (rad, 0 to pi/2) between a closing yaw and a direction, modulo a half turn."""
    gap = (yaw - ridge) % math.pi
    return min(gap, math.pi - gap)


@pytest.mark.parametrize("yaw_deg", [0, 60, 120])
def test_a_lone_prism_is_picked_closing_along_its_ridge(env: SimEnv, yaw_deg: int) -> None:
    yaw = math.radians(yaw_deg)
    outcome, closing, in_bin = first_grasp(env, PRISM, z=0.035 / 3, yaw=yaw)
    # The ridge runs along the prism's own y axis: the jaws close along it, on the end faces.
    assert across(closing, yaw + math.pi / 2) <= math.radians(12)
    assert outcome is Outcome.PICKED and in_bin == 1


def test_a_lone_box_is_still_picked_across_its_narrow_side(env: SimEnv) -> None:
    yaw = math.radians(30)
    outcome, closing, in_bin = first_grasp(env, BOX, z=0.015, yaw=yaw)
    # The box's 40 mm side lies along its own y axis: the jaws close along it.
    assert across(closing, yaw + math.pi / 2) <= math.radians(12)
    assert outcome is Outcome.PICKED and in_bin == 1
