"""From an action to a motion: the checks name what is wrong, the plan is solved once and run as planned."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest
from numpy.typing import NDArray

from adqn.actions import Action, Primitive, make_action
from adqn.execution import (
    ActionPlan,
    Refusal,
    RefusalKind,
    Stage,
    execute_plan,
    plan_action,
)
from adqn.perception.grid import HeightmapSpec
from hardware.cell import Cell
from hardware.config import CellConfig, Workspace
from hardware.errors import JointLimitError, SafetyViolation, UnreachablePoseError
from hardware.interfaces import Arm, ArmWrapper
from hardware.primitives import ArmStep, GripperStep
from hardware.pybullet.cell import SimCell, build_sim_cell
from hardware.types import JointTrajectory


@pytest.fixture(scope="module")
def cell() -> Iterator[SimCell]:
    with build_sim_cell(CellConfig()) as sim:
        yield sim


@pytest.fixture
def rest(cell: SimCell) -> Iterator[NDArray[np.float64]]:
    q = np.asarray(cell.config.rest_joints, dtype=np.float64)
    cell.sim_arm.reset(q)
    yield q
    cell.sim_arm.reset(q)


def _grasp(cell: Cell, **pixel: int) -> Action:
    spec = HeightmapSpec.from_workspace(cell.config.workspace)
    where = {"row": 112, "col": 112, "rotation": 3} | pixel
    return make_action(Primitive.GRASP, surface_height=0.03, spec=spec, **where)


def _reason(result: ActionPlan | Refusal) -> str:
    return result.describe() if isinstance(result, Refusal) else ""


def test_the_check_passes_a_reachable_grasp_and_names_what_is_wrong_with_others(cell: SimCell) -> None:
    spec = HeightmapSpec.from_workspace(cell.config.workspace)
    q = np.asarray(cell.config.rest_joints)
    good = make_action(Primitive.GRASP, row=112, col=112, rotation=3, surface_height=0.03, spec=spec)
    assert isinstance(plan_action(cell, good, q_start=q), ActionPlan)
    outside = replace(good, position=np.array([0.2, 0.0, 0.03]))
    assert "outside the workspace" in _reason(plan_action(cell, outside, q_start=q))
    low = replace(good, position=good.position - np.array([0.0, 0.0, 0.05]))
    assert "below the table" in _reason(plan_action(cell, low, q_start=q))
    push_out = make_action(Primitive.SHIFT, row=112, col=220, rotation=0, surface_height=0.0, spec=spec)
    assert "push would end" in _reason(plan_action(cell, push_out, q_start=q))


def test_the_check_refuses_a_target_the_arm_cannot_reach() -> None:
    far = CellConfig(workspace=Workspace(x_min=0.36, x_max=1.30, y_min=-0.2, y_max=0.2))
    with build_sim_cell(far) as sim:
        spec = HeightmapSpec.from_workspace(far.workspace)
        action = make_action(Primitive.GRASP, row=100, col=450, rotation=0, surface_height=0.03, spec=spec)
        assert action.position[0] > 1.2
        refusal = plan_action(sim, action, q_start=np.asarray(far.home_joints))
        assert "no top-down pose" in _reason(refusal)
        assert isinstance(refusal, Refusal) and refusal.kind is RefusalKind.UNREACHABLE


def test_each_refusal_has_its_kind_and_the_checks_come_before_any_planning(cell: SimCell) -> None:
    q = np.asarray(cell.config.rest_joints)
    good = _grasp(cell)
    cases = {
        RefusalKind.NOT_FINITE: replace(good, position=np.array([0.6, 0.0, math.nan])),
        RefusalKind.OUTSIDE_WORKSPACE: replace(good, position=np.array([0.2, 0.0, 0.03])),
        RefusalKind.BELOW_TABLE: replace(good, position=np.array([0.6, 0.0, 0.001])),
        RefusalKind.GRIPPER_STROKE: replace(good, width=0.2),
    }
    for kind, action in cases.items():
        refusal = plan_action(cell, action, q_start=q)
        assert isinstance(refusal, Refusal), kind
        assert (refusal.kind, refusal.stage) == (kind, Stage.CHECK)
        assert refusal.describe() == refusal.reason  # a check's reason is shown as it is


def test_a_planner_error_is_a_refusal_that_says_not_executable() -> None:
    for error, kind in (
        (UnreachablePoseError, RefusalKind.UNREACHABLE),
        (JointLimitError, RefusalKind.JOINT_LIMIT),
        (SafetyViolation, RefusalKind.SAFETY),
    ):
        refusal = Refusal.from_error(error("joint4 at 157.5 deg"), Stage.PLAN)
        assert refusal.kind is kind
        assert refusal.describe() == "not executable: joint4 at 157.5 deg"


def test_without_the_checks_the_arm_tries_what_the_planner_can_plan(
    cell: SimCell, rest: NDArray[np.float64]
) -> None:
    spec = HeightmapSpec.from_workspace(cell.config.workspace)
    push_out = make_action(Primitive.SHIFT, row=112, col=220, rotation=0, surface_height=0.0, spec=spec)
    assert isinstance(plan_action(cell, push_out, q_start=rest), Refusal)
    planned = plan_action(cell, push_out, q_start=rest, check=False)
    assert isinstance(planned, ActionPlan)
    names = [step.name for step in planned.motion.steps]
    assert names == ["close", "approach", "descend", "push", "retract"]
    low = replace(_grasp(cell), position=np.array([0.6, 0.0, -0.01]))
    refusal = plan_action(cell, low, q_start=rest, check=False)
    assert isinstance(refusal, Refusal) and (refusal.kind, refusal.stage) == (RefusalKind.SAFETY, Stage.PLAN)


def test_ik_of_an_action_is_solved_once(
    cell: SimCell, rest: NDArray[np.float64], monkeypatch: pytest.MonkeyPatch
) -> None:
    solved: list[bytes] = []
    ik = cell.model.ik

    def counting(T: NDArray[np.float64], q_seed: NDArray[np.float64], **kwargs: object) -> object:
        if kwargs.get("restarts") != 0:  # the planner's straight lines solve locally, sample by sample
            solved.append(np.asarray(T).tobytes() + np.asarray(q_seed).tobytes())
        return ik(T, q_seed, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(cell.model, "ik", counting)
    plan = plan_action(cell, _grasp(cell), q_start=rest)
    assert isinstance(plan, ActionPlan)
    run = execute_plan(cell, plan)
    assert run.refusal is None
    # Two approach poses (yaw and its opposite) and the grasp pose: each solved exactly once.
    assert len(solved) == len(set(solved)) == 3


def test_the_plan_runs_as_planned(cell: SimCell, rest: NDArray[np.float64]) -> None:
    plan = plan_action(cell, _grasp(cell, rotation=5), q_start=rest)
    assert isinstance(plan, ActionPlan)
    motions = [step for step in plan.motion.steps if isinstance(step, ArmStep)]
    assert [step.name for step in plan.motion.steps] == ["open", "approach", "descend", "close", "lift"]
    assert isinstance(plan.motion.steps[0], GripperStep) and plan.motion.steps[0].width == plan.action.width
    assert len(plan.joint_waypoints) == len(motions) + 1
    assert np.allclose(plan.joint_waypoints[0], rest)
    run = execute_plan(cell, plan)
    assert run.refusal is None
    assert [phase.name for phase in run.phases] == [step.name for step in plan.motion.steps]
    durations = {phase.name: phase.duration for phase in run.phases}
    for step in motions:  # nothing under the fingers: every segment ran as it was planned
        assert durations[step.name] == pytest.approx(step.trajectory.duration)
    assert np.allclose(cell.arm.joint_positions(), plan.joint_waypoints[-1], atol=2e-3)
    tcp = cell.model.fk_tcp(cell.arm.joint_positions())[:3, 3]
    lifted = plan.action.position + np.array([0.0, 0.0, cell.config.lift_height])
    assert np.allclose(tcp, lifted, atol=5e-3)


class RefusingArm(ArmWrapper):
    """An arm whose safety layer refuses its ``refuse_at``-th trajectory (1-based)."""

    def __init__(self, inner: Arm, *, refuse_at: int) -> None:
        super().__init__(inner)
        self.refuse_at = refuse_at
        self.executed = 0

    def execute(self, trajectory: JointTrajectory) -> None:
        self.executed += 1
        if self.executed == self.refuse_at:
            raise SafetyViolation("the TCP would leave the safety box (injected)")
        self.inner.execute(trajectory)


def test_a_motion_refused_on_the_way_ends_the_run_with_what_finished(
    cell: SimCell, rest: NDArray[np.float64]
) -> None:
    arm = RefusingArm(cell.arm, refuse_at=2)
    refusing = Cell(
        config=cell.config,
        arm=arm,
        gripper=cell.gripper,
        clock=cell.clock,
        model=cell.model,
        planner=cell.planner,
        cameras=dict(cell.cameras),
    )
    plan = plan_action(refusing, _grasp(cell), q_start=rest)
    assert isinstance(plan, ActionPlan)
    run = execute_plan(refusing, plan)
    assert run.refusal is not None
    assert (run.refusal.kind, run.refusal.stage) == (RefusalKind.SAFETY, Stage.EXECUTE)
    assert run.refusal.describe().startswith("not executable: the TCP would leave")
    assert [phase.name for phase in run.phases] == ["open", "approach"]  # the descent was refused
