"""A pick counts once the object has left the jaws over the bin: one that stays on a finger would ride to
the next grasp and be counted again there. A fast cell checks during the next approach."""

from __future__ import annotations

from typing import Any

import pybullet as p
import pytest

from adqn.agents import HeuristicAgent
from adqn.pickloop import LoopConfig, Outcome, PickLoop, StopReason
from adqn.pickloop.record import SimJudge
from adqn.pickloop.release import RELEASE_ATTEMPTS
from adqn.sim.env import SimEnv
from hardware.interfaces import GripperWrapper
from hardware.pybullet.gripper import SimGripper
from hardware.types import GripperState
from tests.pickloop import cell_view, sim_env

OVERHEAD = ("overhead",)


class StickyGripper(GripperWrapper):
    """The simulated gripper with a finger that the first object it closes on sticks to (wedged in its
    linkage, as a blended run left one): a fixed constraint from the right finger to that object."""

    def __init__(self, env: SimEnv, inner: SimGripper) -> None:
        super().__init__(inner)
        self.env, self.pybullet = env, inner
        self.glued: int | None = None

    def grasp(self, *, speed: float | None = None, force: float | None = None) -> float:
        duration = self.inner.grasp(speed=speed, force=force)
        if self.glued is None:
            touched = [body for body in self.env.objects if all(self.pybullet.touching(body))]
            if touched:
                self.glued = touched[0]
                self._glue(touched[0])
        return duration

    def _glue(self, body: int) -> None:
        self.constraint = self._fix(body)

    def _fix(self, body: int) -> int:
        cid, arm, finger = self.env.client, self.pybullet.arm.body, self.pybullet.finger_links[1]
        link = p.getLinkState(arm, finger, physicsClientId=cid)
        position, orientation = p.getBasePositionAndOrientation(body, physicsClientId=cid)
        inverse = p.invertTransform(link[0], link[1])  # constraint frames are about the centre of mass
        in_link = p.multiplyTransforms(inverse[0], inverse[1], position, orientation)
        return p.createConstraint(
            arm,
            finger,
            body,
            -1,
            p.JOINT_FIXED,
            [0.0, 0.0, 0.0],
            parentFramePosition=in_link[0],
            childFramePosition=[0.0, 0.0, 0.0],
            parentFrameOrientation=in_link[1],
            physicsClientId=cid,
        )


def test_an_object_that_stays_on_a_finger_is_not_counted_and_stops_the_run() -> None:
    with sim_env(objects=1, seed=2) as env:
        assert isinstance(env.cell.gripper, SimGripper)
        gripper = StickyGripper(env, env.cell.gripper)
        loop = PickLoop(cell_view(env.cell, gripper=gripper), HeuristicAgent(), LoopConfig(cameras=OVERHEAD))
        result = loop.run()
        assert gripper.glued is not None
        assert gripper.pybullet.touching(gripper.glued)[1]  # still on the finger after the last opening
    assert result.stop_reason is StopReason.STUCK_IN_JAWS
    assert result.timeline.count(Outcome.PICKED) == 0
    (cycle,) = result.timeline.cycles
    assert cycle.outcome is Outcome.FAULT
    names = [phase.name for phase in cycle.phases]
    # Each check closes the jaws on it and is followed by a full opening.
    assert names.count("confirm") == RELEASE_ATTEMPTS
    assert names[names.index("confirm") :] == ["confirm", "release"] * RELEASE_ATTEMPTS


def test_an_object_that_falls_into_the_bin_is_confirmed_and_counted() -> None:
    with sim_env(objects=1, seed=2) as env:
        result = PickLoop(env.cell, HeuristicAgent(), LoopConfig(cameras=OVERHEAD), judge=SimJudge(env)).run()
    assert result.stop_reason is StopReason.CLEAR
    assert result.timeline.count(Outcome.PICKED) == 1
    assert result.judge is not None and result.judge["in_bin"] == 1
    (picked,) = [cycle for cycle in result.timeline.cycles if cycle.outcome is Outcome.PICKED]
    confirms = [phase for phase in picked.phases if phase.name == "confirm"]
    assert len(confirms) == 1 and confirms[0].duration > 0.0
    assert confirms[0].bound == 0.0  # a verification: not part of the time-optimal cycle


class StickyFastGripper(StickyGripper):
    """The sticky gripper with the simulated jaws' moves during arm motions (a fast cell's)."""

    def start_move(self, width: float, *, speed: float | None = None) -> float:
        return self.pybullet.start_move(width, speed=speed)


def test_in_a_fast_cell_the_next_approach_meets_an_object_that_stayed_and_takes_it_back() -> None:
    with sim_env(objects=2, seed=2) as env:
        assert isinstance(env.cell.gripper, SimGripper)
        gripper = StickyFastGripper(env, env.cell.gripper)
        config = LoopConfig(cameras=OVERHEAD, blend=True)
        loop = PickLoop(cell_view(env.cell, gripper=gripper), HeuristicAgent(), config, judge=SimJudge(env))
        result = loop.run()
        assert gripper.glued is not None and gripper.pybullet.touching(gripper.glued)[1]
    assert result.stop_reason is StopReason.STUCK_IN_JAWS
    assert result.timeline.count(Outcome.PICKED) == 0  # the first pick was taken back
    picked, met = result.timeline.cycles
    assert picked.outcome is Outcome.FAULT and "stayed in the jaws" in (picked.detail or "")
    assert "confirm" not in [phase.name for phase in picked.phases]  # left to the next approach
    # The next approach closed the jaws on it, went back to the bin and tried the openings there; the
    # object waiting in the tray was not grasped.
    assert met.action is None and result.judge is not None and result.judge["in_workspace"] == 1
    names = [phase.name for phase in met.phases if phase.kind.value in ("motion", "gripper")]
    assert names == ["confirm", "aborted_motion", "retreat", *["confirm", "release"] * RELEASE_ATTEMPTS]


class SlippingFastGripper(StickyFastGripper):
    """The sticky fast gripper whose stuck object slips off when the next approach's check closes the jaws on
    it, and lands back in the tray (where it came from): it fell on the way back to the bin."""

    def __init__(self, env: SimEnv, inner: SimGripper) -> None:
        super().__init__(env, inner)
        self.released = self.slipped = False
        self.start: dict[int, tuple[Any, Any]] = {}

    def grasp(self, *, speed: float | None = None, force: float | None = None) -> float:
        if self.glued is None:  # where the first object lay, to put it back there when it slips
            cid = self.env.client
            self.start = {
                b: p.getBasePositionAndOrientation(b, physicsClientId=cid) for b in self.env.objects
            }
        return super().grasp(speed=speed, force=force)

    def open(self, *, speed: float | None = None) -> float:
        self.released = self.glued is not None
        return super().open(speed=speed)

    def start_move(self, width: float, *, speed: float | None = None) -> float:
        self.released = self.released or (self.glued is not None and width > self.pybullet.state().width)
        return super().start_move(width, speed=speed)

    def state(self) -> GripperState:
        state = self.inner.state()
        if self.released and state.object_detected and not self.slipped and self.glued is not None:
            self.slipped = True
            p.removeConstraint(self.constraint, physicsClientId=self.env.client)
            position, orientation = self.start[self.glued]
            p.resetBasePositionAndOrientation(
                self.glued, position, orientation, physicsClientId=self.env.client
            )
        return state


def test_an_object_that_slips_off_on_the_way_back_to_the_bin_is_not_counted_twice() -> None:
    with sim_env(objects=2, seed=2) as env:
        assert isinstance(env.cell.gripper, SimGripper)
        gripper = SlippingFastGripper(env, env.cell.gripper)
        config = LoopConfig(cameras=OVERHEAD, blend=True, max_actions=8)
        loop = PickLoop(cell_view(env.cell, gripper=gripper), HeuristicAgent(), config, judge=SimJudge(env))
        result = loop.run()
    assert gripper.slipped
    first, met = result.timeline.cycles[:2]
    assert first.outcome is Outcome.FAULT and "fell from the jaws on the way back" in (first.detail or "")
    assert met.action is None and "retreat" in [phase.name for phase in met.phases]
    # Back in the tray, the object is picked again, and each object is counted once.
    assert result.judge is not None and result.judge["in_bin"] == 2
    assert result.timeline.count(Outcome.PICKED) == 2


def test_in_a_fast_cell_a_limit_that_ends_the_run_checks_the_last_release_first() -> None:
    with sim_env(objects=3, seed=1) as env:
        config = LoopConfig(cameras=OVERHEAD, blend=True, max_actions=1)
        result = PickLoop(env.cell, HeuristicAgent(), config, judge=SimJudge(env)).run()
    assert result.stop_reason is StopReason.MAX_ACTIONS
    (cycle,) = result.timeline.cycles
    assert cycle.outcome is Outcome.PICKED and cycle.phases[-1].name == "confirm"
    assert result.timeline.executed_time == pytest.approx(cycle.phases[-1].start + cycle.phases[-1].duration)
