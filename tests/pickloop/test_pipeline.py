"""Executed pipelining: the same picks as the serial loop, captures that never see the arm, and a stale
decision checked against a fresh frame where it acts."""

from __future__ import annotations

import itertools

import numpy as np
import pybullet as p
import pytest

from adqn.actions import Action, Primitive
from adqn.agents import Observation, RankedActions
from adqn.agents.scripted import HeuristicAgent
from adqn.perception.grid import HeightmapSpec
from adqn.pickloop import LoopConfig, LoopResult, Outcome, PickLoop
from adqn.pickloop.pipeline import footprint, scene_changed
from adqn.pickloop.timeline import CycleRecord
from adqn.pickloop.timing import ViewGuard
from tests.pickloop import sim_env


class Heights:
    """Keeps the tallest height of every observation the loop decided on."""

    def __init__(self) -> None:
        self.tallest: list[float] = []

    def observation(self, index: int, observation: Observation) -> None:
        self.tallest.append(float(np.nanmax(observation.heightmaps.depth)))

    def cycle(self, cycle: CycleRecord, proposal: RankedActions | None) -> None:
        return None


def run(*, pipeline: bool, blend: bool = True, recorder: Heights | None = None) -> LoopResult:
    with sim_env(objects=3, seed=1) as env:
        config = LoopConfig(pipeline=pipeline, blend=blend, max_actions=8)
        return PickLoop(env.cell, HeuristicAgent(), config, recorder=recorder).run()


def picks(result: LoopResult) -> list[tuple[str, list[float]]]:
    return [
        (cycle.outcome.value, np.round(cycle.action.position[:2], 2).tolist())
        for cycle in result.timeline.cycles
        if cycle.action is not None
    ]


def closes(result: LoopResult) -> list[float]:
    return [p.duration for c in result.timeline.cycles for p in c.phases if p.name == "close"]


def test_pipelined_and_serial_loops_clear_the_same_scene_with_the_same_picks() -> None:
    heights = Heights()
    serial, pipelined = run(pipeline=False), run(pipeline=True, recorder=heights)
    assert serial.stop_reason.value == pipelined.stop_reason.value == "clear"
    assert picks(pipelined) == picks(serial)
    # The jaws close on each object as they do when they never moved during a carry (a velocity cap
    # left over from such an opening once hid every stall and ran each close to its time-out).
    rest = run(pipeline=False, blend=False)
    assert picks(rest) == picks(serial)
    for result in (serial, pipelined):
        assert closes(result) == pytest.approx(closes(rest), abs=0.02)
    assert serial.timeline.count(Outcome.PICKED) == pipelined.timeline.count(Outcome.PICKED) >= 2
    # The pipelined loop observed during the carries: phases overlapped, and it took less cell time.
    overlapped = [
        phase
        for cycle in pipelined.timeline.cycles
        for phase in cycle.phases
        if phase.name == "capture"
        and phase.start is not None
        and phase.start < pipelined.timeline.ends[cycle.index - 1]
    ]
    assert overlapped
    assert_captured_where_the_carry_left_the_view(pipelined)
    totals = pipelined.timeline.totals()
    assert totals.pipelined < totals.serial
    # In the serial loop only the jaws' opening during each carry's end overlaps.
    serial_totals = serial.timeline.totals()
    opened_moving = sum(p.overlap for c in serial.timeline.cycles for p in c.phases)
    assert serial_totals.pipelined == pytest.approx(serial_totals.serial - opened_moving)
    # No capture saw the arm or the held object: nothing reaches the top of the height range (the arm
    # over the workspace reads as 0.30 m), the tallest test object stands well below it.
    assert max(heights.tallest) < 0.2


def assert_captured_where_the_carry_left_the_view(result: LoopResult) -> None:
    """Each capture taken during a carry lies on the timeline where that carry left the cameras' view
    (it was once placed later by the time the jaws' pre-shaping had run beside the approach)."""
    cycles = result.timeline.cycles
    prefetched = 0
    for before, cycle in itertools.pairwise(cycles):
        capture, carry = cycle.phases[0], [p for p in before.phases if p.name == "carry"]
        if capture.name != "capture" or capture.start is None or not carry:
            continue
        assert carry[0].start is not None and carry[0].clear_from is not None
        assert capture.start == pytest.approx(carry[0].start + carry[0].clear_from, abs=1e-6)
        prefetched += 1
    assert prefetched >= 1
    # The pre-shaping did run beside the approaches of this run.
    assert any(p.name == "approach" and p.overlap > 0.0 for c in cycles for p in c.phases)


def test_the_view_check_sees_the_arm_over_the_tray_and_not_at_the_bin() -> None:
    with sim_env(objects=1, seed=1) as env:
        cell = env.cell
        guard = ViewGuard(cell, ("overhead", "oblique"))
        q_bin = cell.arm.joint_positions()  # sim_env parks the arm above the bin
        assert not guard.in_view(q_bin)
        centre = np.array([0.584, 0.0, 0.25])
        q_tray = cell.model.ik_top_down(centre, 0.0, q_bin)
        assert guard.in_view(q_tray)
        # Just beyond the tray's edge the jaws still overhang it: in view.
        edge = np.array([cell.config.workspace.x_min - 0.03, 0.0, 0.15])
        assert guard.in_view(cell.model.ik_top_down(edge, 0.0, q_bin))


def grasp_at(x: float, y: float) -> Action:
    return Action(
        primitive=Primitive.GRASP,
        score=1.0,
        row=0,
        col=0,
        rotation=0,
        yaw=0.0,
        position=np.array([x, y, 0.02]),
        quat_xyzw=np.array([1.0, 0.0, 0.0, 0.0]),
        width=0.085,
    )


def test_a_stale_decision_is_checked_again_only_where_the_scene_changed() -> None:
    with sim_env(objects=1, seed=1) as env:
        cell, spec = env.cell, HeightmapSpec.from_workspace(env.cell.config.workspace)
        body = env.objects[0]
        cid = env.cell.arm.world.client  # type: ignore[attr-defined]
        position, orientation = p.getBasePositionAndOrientation(body, physicsClientId=cid)
        cameras = ("overhead", "oblique")
        stale = [cell.camera(name).capture() for name in cameras]
        still = [cell.camera(name).capture() for name in cameras]
        on_it = grasp_at(position[0], position[1])
        far = grasp_at(position[0], position[1] + 0.15 if position[1] < 0 else position[1] - 0.15)
        # A still scene seen twice (with fresh depth noise) has not changed anywhere.
        assert not scene_changed(stale, still, spec, on_it)
        # The object pushed 5 cm aside: changed where it lay, not 15 cm away.
        moved = (position[0] + 0.05, position[1], position[2])
        p.resetBasePositionAndOrientation(body, moved, orientation, physicsClientId=cid)
        fresh = [cell.camera(name).capture() for name in cameras]
        assert scene_changed(stale, fresh, spec, on_it)
        assert not scene_changed(stale, fresh, spec, far)


def test_the_footprint_lies_on_the_heightmap_grid_and_inside_it() -> None:
    spec = HeightmapSpec()
    area = footprint(spec, grasp_at(spec.x_min + 0.01, 0.0331))
    assert area.x_min == pytest.approx(spec.x_min)
    for edge, origin in ((area.x_max, spec.x_min), (area.y_min, spec.y_min), (area.y_max, spec.y_min)):
        assert (edge - origin) / spec.resolution == pytest.approx(round((edge - origin) / spec.resolution))
    assert area.y_max - area.y_min == pytest.approx(0.12, abs=2 * spec.resolution)
