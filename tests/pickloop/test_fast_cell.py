"""The fast cell's jaws and refusals: pre-shaped during the approach, let go over the bin on the move,
stalled where their width stops, and a trajectory the arm refuses never counted as a pick."""

from __future__ import annotations

import numpy as np
import pytest

from adqn.agents.scripted import HeuristicAgent
from adqn.pickloop import LoopConfig, LoopResult, Outcome, PickLoop, StopReason
from adqn.pickloop.report import build_report
from adqn.pickloop.timeline import PhaseRecord
from hardware.interfaces import ArmWrapper
from hardware.pybullet.arm import SimArm
from hardware.types import JointTrajectory
from tests.pickloop import cell_view, sim_env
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
    for cycle in picked:
        names = [p.name for p in cycle.phases if p.kind.value in ("motion", "gripper")]
        # The opening runs beside the approach, which starts with it, not after it.
        assert names[:3] == ["open", "approach", "descend"], names
        (approach,) = _phases(cycle.phases, "approach")
        (opening,) = _phases(cycle.phases, "open")
        assert opening.start == pytest.approx(approach.start) and approach.overlap == opening.duration
        assert opening.duration <= approach.duration
        assert _phases(cycle.phases, "release")[0].overlap > 0.0  # started during the carry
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
