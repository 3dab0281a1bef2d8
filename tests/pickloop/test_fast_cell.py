"""The fast cell's jaws and refusals: pre-shaped during the approach, let go over the bin on the move,
stalled where their width stops, closed at the planned depth on a thin flat object, and a trajectory the
arm refuses never counted as a pick."""

from __future__ import annotations

import numpy as np
import pytest

from adqn.actions import Action, Primitive, make_action
from adqn.agents import Observation, RankedActions
from adqn.agents.scripted import HeuristicAgent
from adqn.pickloop import LoopConfig, LoopResult, Outcome, PickLoop, StopReason
from adqn.pickloop.report import build_report
from adqn.pickloop.timeline import PhaseRecord
from adqn.sim.objects import ObjectSpec
from adqn.sim.scene import Scene, SceneObject
from hardware.interfaces import ArmWrapper
from hardware.pybullet.arm import SimArm
from hardware.types import JointTrajectory
from tests.pickloop import HookedGripper, cell_view, sim_env
from tests.pickloop.test_loop_sim import SimJudge


class LaggingArm(ArmWrapper):
    """The simulated arm, left 2 deg off its posture (joint 1) before its ``lag_at``-th trajectory (1-based):
    its own start check (1.15 deg) refuses that trajectory, as a joint controller would."""

    def __init__(self, inner: SimArm, *, lag_at: int) -> None:
        super().__init__(inner)
        self.sim, self.lag_at, self.executed = inner, lag_at, 0

    def execute(self, trajectory: JointTrajectory) -> None:
        self.executed += 1
        if self.executed == self.lag_at:
            q = self.sim.joint_positions()
            q[0] += np.radians(2.0)
            self.sim.reset(q)
        self.inner.execute(trajectory)


def _phases(phases: list[PhaseRecord], name: str) -> list[PhaseRecord]:
    return [p for p in phases if p.name == name]


def test_blended_jaws_open_during_the_approach_and_let_go_over_the_bin_on_the_move() -> None:
    with sim_env(objects=3, seed=1) as env:
        config = LoopConfig(blend=True, max_actions=8)
        result = PickLoop(env.cell, HeuristicAgent(), config, judge=SimJudge(env)).run()
    picked = [c for c in result.timeline.cycles if c.outcome is Outcome.PICKED]
    assert len(picked) == 3 and result.judge is not None and result.judge["in_bin"] == 3
    assert result.judge["lost"] == 0
    speed = 0.15  # m/s, the 2F-85's stroke
    for k, cycle in enumerate(picked):
        names = [p.name for p in cycle.phases if p.kind.value in ("motion", "gripper")]
        # The opening runs beside the approach, which starts with it, not after it; after a pick the
        # check that its object left the jaws runs there first.
        jaws = ["open"] if k == 0 else ["confirm", "open"]
        assert names[: len(jaws) + 2] == [*jaws, "approach", "descend"], names
        (approach,) = _phases(cycle.phases, "approach")
        beside = [p for name in jaws for p in _phases(cycle.phases, name)]
        assert beside[0].start == pytest.approx(approach.start)
        assert approach.overlap == pytest.approx(sum(p.duration for p in beside))
        assert approach.overlap <= approach.duration
        assert _phases(cycle.phases, "release")[0].overlap > 0.0  # started during the carry
        assert all(p.bound == 0.0 for p in _phases(cycle.phases, "confirm"))  # a verification
    # The last pick's check, with no approach after it, ran at rest at the end of the run.
    last = result.timeline.cycles[-1]
    assert last.outcome is Outcome.CLEAR and [p.name for p in last.phases][-1] == "confirm"
    # Over the bin the arm waits only until the jaws are RELEASE_GAP past what they held: at rest that
    # takes well under what opening them fully from the held width would (opening fully, with the
    # servo's settling, took more than that).
    at_rest = sum(p.duration - p.overlap for c in picked for p in _phases(c.phases, "release"))
    full = sum((0.085 - float(c.gripper_width or 0.0)) / speed for c in picked)
    assert at_rest < 0.8 * full, (at_rest, full)
    assert build_report(result)["counts"]["picks"] == 3


def test_jaws_that_an_object_drags_sideways_stall_where_their_width_stops() -> None:
    # The first grasp of this scene closes on an object that slides between the jaws: both moved on at
    # 3.7 mm/s with the width fixed, and the close ran to its 1.07 s time-out.
    with sim_env(objects=10, seed=1) as env:
        config = LoopConfig(blend=True, pipeline=False, max_actions=1)
        result = PickLoop(env.cell, HeuristicAgent(), config).run()
    (cycle,) = [c for c in result.timeline.cycles if c.action is not None]
    assert cycle.outcome is Outcome.PICKED
    (close,) = _phases(cycle.phases, "close")
    # The time-out: the full stroke at 0.15 m/s and 0.5 s of settling (1.07 s).
    assert close.duration < 0.085 / 0.15 + 0.5 - 0.3, close.duration


def _lagging_run(lag_at: int, *, blend: bool) -> tuple[LoopResult, LaggingArm]:
    with sim_env(objects=1, seed=2) as env:
        assert isinstance(env.cell.arm, SimArm)
        arm = LaggingArm(env.cell.arm, lag_at=lag_at)
        config = LoopConfig(blend=blend, pipeline=False, max_actions=3)
        return PickLoop(cell_view(env.cell, arm=arm), HeuristicAgent(), config).run(), arm


def test_an_approach_the_arm_refuses_is_a_rejection_not_a_grasp() -> None:
    result, _ = _lagging_run(1, blend=False)  # the first trajectory is the first grasp's approach
    first = result.timeline.cycles[0]
    assert first.rejections and first.rejections[0].reason.startswith("not executable: ")
    assert "current posture" in first.rejections[0].reason
    # The object is picked on a later try; the refused one is no attempt.
    report = build_report(result)
    assert report["counts"]["picks"] == 1
    assert report["counts"]["grasps"] == sum(
        c.outcome in (Outcome.PICKED, Outcome.MISSED, Outcome.DROPPED) for c in result.timeline.cycles
    )
    assert report["counts"]["rejected_actions"] >= 1


def test_a_carry_the_arm_refuses_ends_the_run_as_a_refusal_not_a_pick() -> None:
    # Rest to rest a pick runs approach, descend, lift, carry: the fourth is the carry, object held.
    result, _ = _lagging_run(4, blend=False)
    assert result.stop_reason is StopReason.MOTION_REFUSED
    assert "refused the carry" in result.stop_detail and "current posture" in result.stop_detail
    (cycle,) = result.timeline.cycles
    assert cycle.outcome is Outcome.FAULT
    report = build_report(result)
    assert report["counts"]["picks"] == 0 and report["counts"]["grasps"] == 0
    assert report["stop_reason"] == "motion_refused"


class FixedGrasp:
    """An agent that proposes the same grasp every time."""

    name = "fixed-grasp"
    spec = None

    def __init__(self, action: Action) -> None:
        self.action = action

    def act(self, observation: Observation, *, top_k: int = 10) -> RankedActions:
        return RankedActions([self.action], 0.0, {})


# A thin, flat box (15 mm tall) lying on the table, its long side along base x.
FLAT = SceneObject(
    spec=ObjectSpec(kind="box", dimensions=(0.07, 0.04, 0.015)),
    position=(0.58, 0.0, 0.0075),
    quat_xyzw=(0, 0, 0, 1),
)


@pytest.mark.parametrize("blend", [False, True])
def test_a_thin_flat_object_is_grasped_at_its_planned_depth_with_either_motion(blend: bool) -> None:
    # Blended, the descent enters at 0.5 m/s and decelerates into the grasp: the jaws must still close
    # with the fingertips where the plan put them (1 cm above the table), not short of it or still moving.
    with sim_env(scene=Scene(split="test", objects=(FLAT,))) as env:
        row, col = env.spec.base_to_pixel(0.58, 0.0)
        # Across the 40 mm side (yaw 90 deg); 15 mm tall, the fingertips go to the 10 mm floor.
        grasp = make_action(
            Primitive.GRASP, row=row, col=col, rotation=4, surface_height=0.015, spec=env.spec
        )
        assert grasp.position[2] == pytest.approx(0.01)
        at_close: list[np.ndarray] = []
        arm = env.cell.sim_arm
        gripper = HookedGripper(env.cell.gripper, lambda: at_close.append(arm.tcp_pose()[:3, 3].copy()))
        config = LoopConfig(blend=blend, pipeline=False, max_actions=1)
        cell = cell_view(env.cell, gripper=gripper)
        result = PickLoop(cell, FixedGrasp(grasp), config, judge=SimJudge(env)).run()
    (tcp,) = at_close
    assert np.abs(tcp - grasp.position).max() < 0.001, (tcp - grasp.position) * 1000
    (cycle,) = [c for c in result.timeline.cycles if c.action is not None]
    assert cycle.outcome is Outcome.PICKED, cycle.outcome
    assert result.judge is not None and result.judge["in_bin"] == 1
