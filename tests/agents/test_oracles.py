"""The privileged oracles: bound to the simulated cell, they run the protocol end to end."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from adqn.agents import make_agent
from adqn.agents.oracles import OracleAgent, PrivilegedAgent
from adqn.eval.cases import EvalCase
from adqn.eval.protocol import run_episode
from adqn.perception.grid import HeightmapSpec
from adqn.sim.env import SimEnv
from adqn.sim.objects import ObjectSpec
from adqn.sim.packed import PACKED_TRAY
from adqn.sim.scene import Scene, SceneObject
from hardware.config import CellConfig

# An adhesive pair of boxes too long (110 mm) to grasp across and flush along x, 35 mm off the y_min wall:
# neither admits a grasp until one is pushed out of the pair.
WIDE = ObjectSpec(kind="box", dimensions=(0.045, 0.11, 0.035), mass=0.1)
Y = -0.224 + 0.07 + 0.035 + 0.055


@pytest.fixture(scope="module")
def env() -> Iterator[SimEnv]:
    config = CellConfig()
    sim = SimEnv(config, HeightmapSpec.from_workspace(config.workspace), split="test", carry_to_bin=True)
    yield sim
    sim.close()


def _case() -> EvalCase:
    objects = tuple(
        SceneObject(spec=WIDE, position=(x, Y, 0.0176), quat_xyzw=(0, 0, 0, 1)) for x in (0.5575, 0.6025)
    )
    return EvalCase("pair", Scene(split="test", tray=PACKED_TRAY, objects=objects), 2, 4)


def test_oracles_come_from_the_registry_and_refuse_to_act_unbound() -> None:
    agent = make_agent("oracle-shift")
    assert isinstance(agent, OracleAgent) and isinstance(agent, PrivilegedAgent)
    assert agent.name == "oracle-shift" and agent.shifts
    assert not OracleAgent(shifts=False).shifts
    with pytest.raises(RuntimeError, match="bind"):
        agent.act(None, top_k=1)  # type: ignore[arg-type]


def test_oracle_shift_pushes_the_pair_apart_and_clears_it(env: SimEnv) -> None:
    outcome = run_episode(env, OracleAgent(shifts=True), _case(), top_k=3)
    primitives = [step.primitive for step in outcome.steps]
    assert primitives[0] == "shift"
    assert outcome.record.picks == 2 and outcome.end == "cleared"


def test_oracle_grasp_never_shifts(env: SimEnv) -> None:
    outcome = run_episode(env, OracleAgent(shifts=False), _case(), top_k=3)
    assert outcome.steps and all(step.primitive == "grasp" for step in outcome.steps)
    assert outcome.steps[0].score < 0  # nothing fits: its best grasp overlaps a neighbour
