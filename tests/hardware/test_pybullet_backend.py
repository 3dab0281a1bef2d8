"""The PyBullet backend: pick and place of a block, grasp failure, tracking, limits, gripper, clock."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pybullet as p
import pytest

from hardware.config import CellConfig
from hardware.errors import ConnectionLostError, DeviceNotConnectedError, JointLimitError, SafetyViolation
from hardware.interfaces import CameraWrapper, Device
from hardware.primitives import execute_grasp, move_home, place_in_bin
from hardware.pybullet.cell import SimCell, build_sim_cell
from hardware.pybullet.gripper import JawCommand
from hardware.pybullet.world import TIME_STEP
from hardware.types import JointTrajectory

BLOCK_HALF = 0.025  # a 50 mm cube
BLOCK_XY = (0.58, 0.05)


@pytest.fixture
def cell() -> Iterator[SimCell]:
    """A connected simulated cell at home with the jaws open."""
    with build_sim_cell(CellConfig()) as sim:
        yield sim


def add_block(cell: SimCell, xy: tuple[float, float] = BLOCK_XY, yaw: float = 0.0) -> int:
    """A 0.1 kg, 50 mm cube resting on the table, given time to settle."""
    cid = cell.world.client
    half = [BLOCK_HALF] * 3
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
    visual = p.createVisualShape(
        p.GEOM_BOX, halfExtents=half, rgbaColor=[0.8, 0.1, 0.1, 1], physicsClientId=cid
    )
    orientation = p.getQuaternionFromEuler([0.0, 0.0, yaw])
    body = p.createMultiBody(0.1, shape, visual, [xy[0], xy[1], BLOCK_HALF], orientation, physicsClientId=cid)
    p.changeDynamics(body, -1, lateralFriction=0.6, physicsClientId=cid)
    cell.world.step(24)
    return int(body)


def block_position(cell: SimCell, body: int) -> np.ndarray:
    return np.array(p.getBasePositionAndOrientation(body, physicsClientId=cell.world.client)[0])


def test_picks_a_block_lifts_it_and_drops_it_in_the_bin(cell: SimCell) -> None:
    block = add_block(cell, yaw=0.3)
    start = block_position(cell, block)
    grasp = execute_grasp(cell, position=[*BLOCK_XY, 0.02], yaw=0.3, width=0.085)
    assert grasp.holding
    assert grasp.width == pytest.approx(2 * BLOCK_HALF, abs=2e-3)
    assert cell.sim_gripper.touching(block) == (True, True)
    lifted = block_position(cell, block)
    assert lifted[2] - start[2] == pytest.approx(cell.config.lift_height, abs=0.01)
    assert cell.sim_arm.last_tracking is not None
    assert cell.sim_arm.last_tracking.max_tcp_error < 1e-3

    place = place_in_bin(cell)
    assert [phase.name for phase in place.phases] == ["carry", "release"]
    cell.clock.sleep(1.0)
    final = block_position(cell, block)
    assert cell.world.bin.contains_xy(final, margin=BLOCK_HALF * 0.9)
    assert final[2] == pytest.approx(cell.world.bin.floor_top + BLOCK_HALF, abs=0.005)
    assert not cell.gripper.state().object_detected


def test_a_grasp_beside_the_block_reports_failure(cell: SimCell) -> None:
    block = add_block(cell)
    # 6 cm off across the jaws' closing axis: the pads pass beside the block and close on nothing.
    grasp = execute_grasp(cell, position=[BLOCK_XY[0], BLOCK_XY[1] + 0.06, 0.02], yaw=0.0, width=0.085)
    assert not grasp.holding
    assert grasp.width < cell.config.gripper.min_held_width
    assert block_position(cell, block)[2] == pytest.approx(BLOCK_HALF, abs=2e-3)


def test_arm_tracks_a_joint_move_within_a_millimetre(cell: SimCell) -> None:
    q_goal = np.asarray(cell.config.home_joints) + np.array([0.6, 0.3, -0.3, -0.4, 0.5, 0.4, 0.8])
    trajectory = cell.planner.move_joints(cell.arm.joint_positions(), q_goal)
    start = cell.clock.now()
    cell.arm.execute(trajectory)
    report = cell.sim_arm.last_tracking
    assert report is not None and report.max_tcp_error < 1e-3
    assert cell.clock.now() - start == pytest.approx(trajectory.duration, abs=TIME_STEP)
    np.testing.assert_allclose(cell.arm.joint_positions(), q_goal, atol=1e-3)
    np.testing.assert_allclose(cell.arm.flange_pose(), cell.model.fk(cell.arm.joint_positions()), atol=1e-6)


def test_trajectory_outside_the_soft_limits_is_refused_before_moving(cell: SimCell) -> None:
    q0 = cell.arm.joint_positions()
    beyond = q0.copy()
    beyond[0] = cell.model.upper[0] + 0.05
    times = np.linspace(0.0, 1.0, 241)
    positions = q0 + np.outer(times, beyond - q0)
    trajectory = JointTrajectory(times, positions, np.tile(beyond - q0, (times.size, 1)))
    start = cell.clock.now()
    with pytest.raises(JointLimitError, match="joint1"):
        cell.arm.execute(trajectory)
    np.testing.assert_array_equal(cell.arm.joint_positions(), q0)
    assert cell.clock.now() == start


def test_trajectory_must_start_at_the_current_posture(cell: SimCell) -> None:
    q0 = cell.arm.joint_positions()
    elsewhere = q0 + 0.2
    trajectory = cell.planner.move_joints(elsewhere, q0)
    with pytest.raises(SafetyViolation, match="current posture"):  # a refusal, not a usage error
        cell.arm.execute(trajectory)


def test_gripper_moves_at_its_speed_and_closes_on_nothing(cell: SimCell) -> None:
    gripper = cell.gripper
    full = gripper.max_width
    speed = cell.config.gripper.speed
    closing = gripper.grasp()
    assert closing == pytest.approx(full / speed, abs=0.05)
    state = gripper.state()
    assert state.width < cell.config.gripper.min_held_width and not state.object_detected
    half_open = gripper.move(0.04, speed=speed / 2)
    assert half_open == pytest.approx(0.04 / (speed / 2), abs=0.05)
    assert gripper.state().width == pytest.approx(0.04, abs=1e-3)
    with pytest.raises(ValueError, match="width"):
        gripper.move(0.1)
    with pytest.raises(ValueError, match="speed"):
        gripper.move(0.02, speed=0.5)


def test_opening_from_uneven_jaws_moves_neither_inward(
    cell: SimCell, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Jaws stalled on an off-centre object sit at different positions. Opening must move each jaw
    # outward from where it is: a jaw driven inward first pushes the released object sideways.
    gripper = cell.sim_gripper
    cid = cell.world.client
    for joint, position in zip(gripper.finger_joints, (0.032, 0.012), strict=True):
        p.resetJointState(cell.arm_body, joint, position, 0.0, physicsClientId=cid)
    gripper.restore_command(JawCommand(width=0.044, force=gripper.command.force))
    jaws: list[list[float]] = []
    step = cell.world.step

    def recording_step(n: int = 1) -> None:
        step(n)
        states = p.getJointStates(cell.arm_body, gripper.finger_joints, physicsClientId=cid)
        jaws.append([s[0] for s in states])

    monkeypatch.setattr(cell.world, "step", recording_step)
    gripper.move(gripper.max_width)
    track = np.array([[0.032, 0.012], *jaws])
    assert np.all(np.diff(track, axis=0) > -5e-4), "a jaw moved inward while opening"
    np.testing.assert_allclose(track[-1], gripper.max_width / 2, atol=1e-3)


def test_a_move_from_uneven_jaws_takes_the_farther_jaws_time(cell: SimCell) -> None:
    # Left apart by an off-centre object, the jaws are 44 mm apart but one is 20 mm farther out than the
    # other: to close to 20 mm it travels 22 mm where the width alone says 12 mm each.
    gripper = cell.sim_gripper
    for joint, position in zip(gripper.finger_joints, (0.032, 0.012), strict=True):
        p.resetJointState(cell.arm_body, joint, position, 0.0, physicsClientId=cell.world.client)
    speed = cell.config.gripper.speed
    expected = 2 * (0.032 - 0.010) / speed
    assert gripper.move_time(0.02) == pytest.approx(expected)
    assert gripper.start_move(0.02) == pytest.approx(expected)
    assert gripper.move_time(0.02, speed=speed / 2) == pytest.approx(2 * expected)


def test_devices_refuse_commands_when_disconnected(cell: SimCell) -> None:
    cell.disconnect()
    assert not cell.is_connected
    with pytest.raises(DeviceNotConnectedError):
        cell.gripper.open()
    with pytest.raises(DeviceNotConnectedError):
        move_home(cell)


class UnpluggedCamera(CameraWrapper):
    """A camera whose connection fails."""

    def connect(self) -> None:
        raise ConnectionLostError(f"camera {self.name} is unplugged")


def test_a_cell_connects_and_disconnects_as_one_device() -> None:
    sim = build_sim_cell(CellConfig())
    assert isinstance(sim, Device) and not sim.is_connected
    with sim as entered:
        assert entered is sim and sim.is_connected
    assert not any(device.is_connected for device in sim.devices)


def test_a_cell_whose_camera_fails_to_connect_disconnects_the_rest() -> None:
    sim = build_sim_cell(CellConfig())
    try:
        name, camera = next(iter(sim.cameras.items()))
        sim.cameras[name] = UnpluggedCamera(camera)
        with pytest.raises(ConnectionLostError, match="unplugged"):
            sim.connect()
        assert not sim.arm.is_connected and not sim.gripper.is_connected
    finally:
        sim.close()


def test_clock_sleep_steps_physics_and_state_restores(cell: SimCell) -> None:
    block = add_block(cell)
    start = cell.clock.now()
    snapshot = cell.world.save_state()
    p.resetBasePositionAndOrientation(block, [0.6, 0.0, 0.3], [0, 0, 0, 1], physicsClientId=cell.world.client)
    cell.clock.sleep(0.5)
    assert cell.clock.now() - start == pytest.approx(0.5)
    assert block_position(cell, block)[2] == pytest.approx(BLOCK_HALF, abs=2e-3)  # it fell and landed
    cell.world.restore_state(snapshot)
    np.testing.assert_allclose(block_position(cell, block), [*BLOCK_XY, BLOCK_HALF], atol=2e-3)
    cell.world.remove_state(snapshot)
    with pytest.raises(ValueError, match="non-negative"):
        cell.clock.sleep(-1.0)


def test_snapshot_restores_posture_grip_and_objects(cell: SimCell) -> None:
    block = add_block(cell)
    grasp = execute_grasp(cell, position=[*BLOCK_XY, 0.02], yaw=0.0, width=0.085)
    assert grasp.holding
    q_held = cell.arm.joint_positions()
    held_at = block_position(cell, block)
    snapshot = cell.save_state()
    place_in_bin(cell)
    move_home(cell)
    cell.restore_state(snapshot)
    cell.clock.sleep(0.5)
    # The servos hold the restored posture (not the last commanded one) and the jaws keep squeezing.
    np.testing.assert_allclose(cell.arm.joint_positions(), q_held, atol=1e-3)
    np.testing.assert_allclose(block_position(cell, block), held_at, atol=3e-3)
    assert cell.gripper.state().object_detected
    assert cell.sim_gripper.touching(block) == (True, True)
    cell.remove_state(snapshot)
