"""The simulated environment: a motion the arm refuses fails that action and nothing else."""

from __future__ import annotations

from collections.abc import Iterator
from types import SimpleNamespace

import numpy as np
import pytest

from adqn import execution
from adqn.actions import Primitive, make_action
from adqn.execution import Execution
from adqn.perception.grid import HeightmapSpec
from adqn.sim import env as env_module
from adqn.sim.env import SimEnv
from hardware.config import CellConfig
from hardware.errors import NOT_EXECUTABLE, JointLimitError

CAMERAS = ("overhead",)


@pytest.fixture(scope="module")
def sim_env() -> Iterator[SimEnv]:
    spec = HeightmapSpec(x_min=0.36, x_max=0.808, y_min=-0.224, y_max=0.224, resolution=0.007)
    env = SimEnv(CellConfig(), spec, cameras=CAMERAS, split="train", seed=0)
    env.reset(kind="clutter", objects=2, seed=1)
    yield env
    env.close()


@pytest.mark.parametrize("error", NOT_EXECUTABLE)
def test_a_refused_motion_fails_the_action_and_the_env_carries_on(
    sim_env: SimEnv, monkeypatch: pytest.MonkeyPatch, error: type[ValueError]
) -> None:
    def refuse(*args: object, **kwargs: object) -> None:
        raise error("joint4 = 157.5 deg is outside its soft range [-107.0, 154.0] deg")

    monkeypatch.setattr(execution, "plan_shift", refuse)
    heightmaps = sim_env.observe()
    action = make_action(
        Primitive.SHIFT, row=30, col=30, rotation=3, surface_height=0.0, spec=sim_env.spec, num_rotations=16
    )
    result = sim_env.step(action)
    assert not result.success and result.error is not None and "joint4" in result.error
    assert result.objects_left == 2
    assert sim_env.observe().depth.shape == heightmaps.depth.shape  # the env still works


def test_an_arm_that_cannot_return_to_rest_is_reset_there(
    sim_env: SimEnv, monkeypatch: pytest.MonkeyPatch
) -> None:
    rest = np.asarray(sim_env.cell_config.rest_joints)

    def shift_leaving_the_arm_elsewhere(*args: object, **kwargs: object) -> Execution:
        sim_env.cell.sim_arm.reset(rest + 0.1)
        return Execution(phases=())

    monkeypatch.setattr(env_module, "plan_action", lambda *args, **kwargs: SimpleNamespace())
    monkeypatch.setattr(env_module, "execute_plan", shift_leaving_the_arm_elsewhere)
    planner = sim_env.cell.planner
    plan = planner.move_joints
    calls: list[int] = []

    def first_refused(*args: object, **kwargs: object) -> object:
        calls.append(1)
        if len(calls) == 1:
            raise JointLimitError("trajectory sample 0 (t = 0.000 s) puts joint4 at 157.5 deg")
        return plan(*args, **kwargs)

    monkeypatch.setattr(planner, "move_joints", first_refused)
    action = make_action(
        Primitive.SHIFT, row=30, col=30, rotation=3, surface_height=0.0, spec=sim_env.spec, num_rotations=16
    )
    result = sim_env.step(action)
    assert result.error is not None and "reset there" in result.error and "joint4" in result.error
    assert np.allclose(sim_env.cell.arm.joint_positions(), rest, atol=1e-3)
    sim_env.step(action)  # the next action plans from rest again


def test_the_joint_limit_error_is_among_the_refusals() -> None:
    assert JointLimitError in NOT_EXECUTABLE
