"""Failure memory: no third failed grasp in a row at one spot, in evaluation runs and in the pick loop."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from adqn.actions import Action, Primitive, make_action
from adqn.agents import HeuristicAgent, Observation, RankedActions
from adqn.agents.memory import FailureMemory, RememberingAgent
from adqn.eval.cases import EvalCase
from adqn.eval.protocol import run_episode
from adqn.perception.grid import HeightmapSpec
from adqn.pickloop import LoopConfig, PickLoop
from adqn.pickloop.record import SimJudge
from adqn.pickloop.report import build_report, markdown_summary
from adqn.sim.env import SimEnv
from adqn.sim.objects import ObjectSpec
from adqn.sim.scene import Scene, SceneObject
from hardware.config import CellConfig
from tests.pickloop import cell_view, sim_env

SPEC = HeightmapSpec()
EMPTY = (0.45, -0.15)  # bare table, far from the box: a grasp there always closes on nothing
BOX = (0.60, 0.05)


def grasp(x: float, y: float, *, score: float = 1.0, rotation: int = 0) -> Action:
    row, col = SPEC.base_to_pixel(x, y)
    return make_action(
        Primitive.GRASP, row=row, col=col, rotation=rotation, surface_height=0.0, spec=SPEC, score=score
    )


class BestGraspFails:
    """Ranks a grasp on bare table first (it always fails), then the heuristic's grasps."""

    name = "best-fails"
    spec = None

    def __init__(self, *, others: bool = True) -> None:
        self.heuristic = HeuristicAgent()
        self.others = others
        self.calls = 0

    def act(self, observation: Observation, *, top_k: int = 10) -> RankedActions:
        self.calls += 1
        rest = self.heuristic.act(observation, top_k=top_k).actions if self.others else []
        return RankedActions([grasp(*EMPTY, score=9.0), *rest][:top_k])


def box_case(limit: int) -> EvalCase:
    box = ObjectSpec(kind="box", dimensions=(0.05, 0.03, 0.04), mass=0.05)
    obj = SceneObject(spec=box, position=(*BOX, 0.02), quat_xyzw=(0.0, 0.0, 0.0, 1.0))
    return EvalCase("box", Scene(name="box", split="test", objects=(obj,)), 1, limit, "paper")


@pytest.fixture(scope="module")
def env() -> Iterator[SimEnv]:
    cell = SimEnv(CellConfig(), SPEC, split="test", carry_to_bin=True)
    yield cell
    cell.close()


def test_the_memory_blocks_a_spot_after_two_failures_in_a_row() -> None:
    memory = FailureMemory()
    here, near, far = grasp(0.5, 0.0), grasp(0.51, 0.01), grasp(0.6, 0.0)
    memory.record(here, False)
    assert memory.allows(near) and memory.blocked_spot is None
    memory.record(near, False)  # 14 mm away: the same spot
    assert not memory.allows(here) and memory.allows(far)
    shift = make_action(Primitive.SHIFT, row=10, col=10, rotation=0, surface_height=0.0, spec=SPEC)
    assert memory.allows(shift)
    memory.record(here, False)  # a third there (an agent without the memory's filter) is counted
    assert memory.repeated_failures == 1
    memory.record(shift, True)  # anything else in between ends the streak
    assert memory.allows(here) and memory.blocked_spot is None
    memory.record(here, False)
    memory.record(far, False)  # elsewhere: a new streak of one
    assert memory.allows(here) and memory.allows(far)
    with pytest.raises(ValueError, match="positive"):
        FailureMemory(radius=0.0)


def test_a_run_whose_best_grasp_always_fails_goes_elsewhere_on_the_third_action(env: SimEnv) -> None:
    counting = FailureMemory(avoid=False)  # the same agent, only counted
    stuck = run_episode(env, BestGraspFails(), box_case(limit=5), memory=counting)
    assert [a.success for a in stuck.record.actions] == [False] * 5
    assert stuck.record.picks == 0 and stuck.record.repeated_failures == 3
    assert stuck.to_dict()["repeated_failures"] == 3
    freed = run_episode(env, BestGraspFails(), box_case(limit=5))  # the default: the memory avoids
    first, second, third = freed.steps[:3]
    assert [first.success, second.success] == [False, False]
    assert third.primitive == "grasp" and third.success  # the heuristic's grasp on the box
    assert freed.record.picks == 1 and freed.end == "cleared" and freed.record.repeated_failures == 0


def test_with_nothing_else_proposed_the_third_action_shifts_across_the_spot(env: SimEnv) -> None:
    outcome = run_episode(env, BestGraspFails(others=False), box_case(limit=4))
    assert [s.primitive for s in outcome.steps] == ["grasp", "grasp", "shift", "grasp"]
    assert outcome.record.repeated_failures == 0


def test_the_pick_loop_does_not_grasp_a_failed_spot_a_third_time() -> None:
    scene = box_case(limit=1).scene
    with sim_env(scene=scene) as env:
        agent = RememberingAgent(BestGraspFails())
        result = PickLoop(
            cell_view(env.cell), agent, LoopConfig(cameras=("overhead",), max_actions=3), judge=SimJudge(env)
        ).run()
    actions = [c.action for c in result.timeline.cycles if c.action is not None]
    assert len(actions) == 3
    assert [np.allclose(a.position[:2], EMPTY, atol=0.003) for a in actions] == [True, True, False]
    report = build_report(result)
    assert report["repeated_failures"] == 0 and "0 repeated failures" in markdown_summary(report)
