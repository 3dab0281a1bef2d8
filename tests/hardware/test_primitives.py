"""Motion primitives on a simulated cell: phases and timing, refusal before motion, shift, wrist choice."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pybullet as p
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hardware.blending import from_measured
from hardware.config import CellConfig
from hardware.errors import SafetyViolation, UnreachablePoseError
from hardware.motion import check_limits
from hardware.primitives import (
    ArmStep,
    PrimitivePlan,
    execute_grasp,
    execute_shift,
    move_home,
    move_to_observation,
    place_in_bin,
    plan_grasp,
    run_step,
)
from hardware.pybullet.cell import SimCell, build_sim_cell
from hardware.pybullet.world import TIME_STEP
from hardware.safety import SafeArm, SafetyConfig

HALF = 0.025


@pytest.fixture
def cell() -> Iterator[SimCell]:
    with build_sim_cell(CellConfig()) as sim:
        yield sim


@pytest.fixture(scope="module")
def bin_cell() -> Iterator[SimCell]:
    """A cell whose arm waits above the bin, where the loop's picks start."""
    with build_sim_cell(CellConfig()) as sim:
        place_in_bin(sim)
        yield sim


def add_block(cell: SimCell, xy: tuple[float, float], yaw: float = 0.0) -> int:
    cid = cell.world.client
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[HALF] * 3, physicsClientId=cid)
    orientation = p.getQuaternionFromEuler([0.0, 0.0, yaw])
    body = p.createMultiBody(0.1, shape, -1, [xy[0], xy[1], HALF], orientation, physicsClientId=cid)
    cell.world.step(24)
    return int(body)


def position_of(cell: SimCell, body: int) -> np.ndarray:
    return np.array(p.getBasePositionAndOrientation(body, physicsClientId=cell.world.client)[0])


def test_grasp_phases_are_timed_by_trajectories_and_the_gripper(cell: SimCell) -> None:
    add_block(cell, (0.60, -0.05))
    cell.gripper.grasp()  # start closed so the opening phase is a full stroke
    start = cell.clock.now()
    result = execute_grasp(cell, position=[0.60, -0.05, 0.02], yaw=0.0, width=0.085)
    elapsed = cell.clock.now() - start
    assert [phase.name for phase in result.phases] == ["open", "approach", "descend", "close", "lift"]
    assert result.phase("open").duration == pytest.approx(0.085 / cell.config.gripper.speed, abs=0.05)
    assert all(phase.duration > 0.1 for phase in result.phases)
    # Each arm phase runs a whole number of physics steps, at most one step longer than its trajectory.
    assert elapsed == pytest.approx(result.duration, abs=len(result.phases) * TIME_STEP)
    assert result.holding
    np.testing.assert_allclose(result.end_joints, cell.arm.joint_positions())
    T_tcp = cell.model.fk_tcp(result.end_joints)
    np.testing.assert_allclose(T_tcp[:3, 3], [0.60, -0.05, 0.02 + cell.config.lift_height], atol=1e-3)


def test_unreachable_grasp_is_refused_before_anything_moves(cell: SimCell) -> None:
    cell.gripper.grasp()
    q0 = cell.arm.joint_positions()
    width0 = cell.gripper.state().width
    start = cell.clock.now()
    with pytest.raises(UnreachablePoseError):
        execute_grasp(cell, position=[1.3, 0.0, 0.02], yaw=0.0, width=0.085)
    with pytest.raises(UnreachablePoseError):
        execute_shift(cell, position=[0.60, 0.0, 0.01], yaw=0.0, push_length=0.8)
    np.testing.assert_array_equal(cell.arm.joint_positions(), q0)
    assert cell.gripper.state().width == pytest.approx(width0, abs=1e-6)
    assert cell.clock.now() == start


def test_bad_grasp_inputs_are_refused(cell: SimCell) -> None:
    with pytest.raises(SafetyViolation, match="below the table"):
        execute_grasp(cell, position=[0.6, 0.0, -0.01], yaw=0.0, width=0.05)
    with pytest.raises(ValueError, match="width"):
        execute_grasp(cell, position=[0.6, 0.0, 0.02], yaw=0.0, width=0.2)
    with pytest.raises(ValueError, match="position"):
        execute_grasp(cell, position=[0.6, 0.0], yaw=0.0, width=0.05)
    with pytest.raises(ValueError, match="q_start"):
        execute_grasp(cell, position=[0.6, 0.0, 0.02], yaw=0.0, width=0.05, q_start=[0.0] * 6)
    with pytest.raises(ValueError, match="push length"):
        execute_shift(cell, position=[0.6, 0.0, 0.01], yaw=0.0, push_length=-0.1)


def test_shift_pushes_a_block_along_the_yaw_direction(cell: SimCell) -> None:
    yaw = math.radians(30.0)
    direction = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    block = add_block(cell, (0.60, 0.0), yaw=yaw)
    before = position_of(cell, block)
    touch_down = before - 0.06 * direction
    touch_down[2] = 0.01
    result = execute_shift(cell, position=touch_down, yaw=yaw)
    assert [phase.name for phase in result.phases] == ["close", "approach", "descend", "push", "retract"]
    moved = position_of(cell, block) - before
    # The fingers meet the block after ~3 cm of the 10 cm push and carry it the rest of the way.
    assert float(moved @ direction) > 0.04
    assert abs(float(np.cross(direction, moved)[2])) < 0.02
    assert cell.gripper.state().width < cell.config.gripper.min_held_width
    T_tcp = cell.model.fk_tcp(result.end_joints)
    expected_end = touch_down + cell.config.push_length * direction + [0.0, 0.0, cell.config.approach_height]
    np.testing.assert_allclose(T_tcp[:3, 3], expected_end, atol=1e-3)


def test_grasp_uses_the_wrist_turn_nearer_the_current_posture(cell: SimCell) -> None:
    # 175 deg and -5 deg are the same grasp; the wrist should turn 5 deg, not 175.
    add_block(cell, (0.55, 0.05), yaw=math.radians(175.0))
    q7_home = cell.config.home_joints[6]
    result = execute_grasp(cell, position=[0.55, 0.05, 0.02], yaw=math.radians(175.0), width=0.085)
    assert result.holding
    assert abs(result.end_joints[6] - q7_home) < math.radians(45.0)


def test_home_observation_and_bin_moves(cell: SimCell) -> None:
    observe = move_to_observation(cell)
    np.testing.assert_allclose(observe.end_joints, cell.config.observation_joints, atol=1e-3)
    place = place_in_bin(cell)
    tcp = cell.model.fk_tcp(place.end_joints)[:3, 3]
    assert cell.world.bin.contains_xy(tcp)
    home = move_home(cell)
    np.testing.assert_allclose(home.end_joints, cell.config.home_joints, atol=1e-3)
    assert home.phase("home").duration > 0
    with pytest.raises(KeyError, match="phases"):
        home.phase("lift")


def blended_motions(plan: PrimitivePlan) -> list[ArmStep]:
    return [step for step in plan.steps if isinstance(step, ArmStep)]


def test_a_blended_grasp_passes_its_via_points_moving_and_lifts_into_the_carry(cell: SimCell) -> None:
    add_block(cell, (0.60, -0.05))
    place_in_bin(cell)  # where every pick of the loop starts
    rest = plan_grasp(cell, position=[0.60, -0.05, 0.02], yaw=0.0, width=0.085)
    plan = plan_grasp(cell, position=[0.60, -0.05, 0.02], yaw=0.0, width=0.085, blend=True)
    assert [step.name for step in plan.steps] == ["open", "approach", "descend", "close", "lift", "carry"]
    approach, descend, lift, carry = (step.trajectory for step in blended_motions(plan))
    # The pre-grasp pose and the lift's end are passed moving, each in the state the next motion starts in.
    for before, after in ((approach, descend), (lift, carry)):
        np.testing.assert_allclose(before.end, after.start, atol=1e-9)
        np.testing.assert_allclose(before.velocities[-1], after.velocities[0], atol=1e-9)
        assert float(np.abs(after.velocities[0]).max()) > 0.1
    assert np.abs(descend.velocities[-1]).max() < 1e-12 and np.abs(carry.velocities[-1]).max() < 1e-12
    rest_arm = sum(step.trajectory.duration for step in blended_motions(rest))
    assert approach.duration + descend.duration + lift.duration < rest_arm
    # It picks: the jaws hold the block after the lift, and the carry ends above the bin.
    for step in plan.steps[:-1]:
        run_step(cell, step)
    assert cell.gripper.state().object_detected
    run_step(cell, plan.steps[-1])
    assert cell.world.bin.contains_xy(cell.model.fk_tcp(cell.arm.joint_positions())[:3, 3])


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    x=st.floats(0.36, 0.808),
    y=st.floats(-0.224, 0.224),
    z=st.floats(0.005, 0.10),
    yaw=st.floats(-math.pi, math.pi),
    width=st.floats(0.0, 0.085),
)
def test_no_sample_of_a_blended_grasp_leaves_the_safety_limits(
    bin_cell: SimCell, x: float, y: float, z: float, yaw: float, width: float
) -> None:
    cell = bin_cell
    try:
        plan = plan_grasp(cell, position=[x, y, z], yaw=yaw, width=width, blend=True)
    except UnreachablePoseError:
        return  # refused before anything moves: nothing to check
    # The layer the factory puts in front of every backend's arm, with its default limits.
    safety = SafeArm(cell.arm, SafetyConfig(), model=cell.model, table_height=cell.config.table_height)
    motions = [step.trajectory for step in blended_motions(plan)]
    whole = motions[0]
    for motion in motions:
        safety.check_trajectory(motion)  # raises SafetyViolation naming the sample
        whole = whole.then(motion) if motion is not motions[0] else whole
    # Joint velocity, acceleration and jerk stay within the limits across the blends as well.
    assert check_limits(whole, cell.config.motion, rel_tol=0.05) == []


def test_a_motion_started_moving_begins_where_the_arm_lags_and_ends_as_planned(cell: SimCell) -> None:
    planned = cell.planner.move_joints(cell.config.home_joints, cell.config.rest_joints)
    lag = np.full(7, -0.02)  # the servo a little behind the plan at speed
    started = from_measured(planned, planned.start + lag)
    np.testing.assert_allclose(started.start, planned.start + lag)
    np.testing.assert_allclose(started.end, planned.end)
    # Its velocities still describe its positions (the fade adds a constant rate).
    steps = np.diff(started.positions, axis=0) / np.diff(started.times)[:, None]
    middle = (started.velocities[1:] + started.velocities[:-1]) / 2
    assert float(np.abs(steps - middle).max()) < 0.05
    assert from_measured(planned, planned.start) is planned
