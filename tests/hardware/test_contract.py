"""One contract for every Arm, Gripper and RGBDCamera backend: PyBullet, and the real backends driven
against recording doubles of flexivrdk, pyrealsense2 and the Modbus client.

The first part asserts what every backend must do through the interfaces alone; the second reads the
doubles' call logs for what only a real device shows: units on the wire, the quaternion order, mode
switches, the command rate and the stop on a fault.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from hardware.config import CellConfig
from hardware.errors import (
    ConnectionLostError,
    DeviceNotConnectedError,
    EmergencyStopError,
    HardwareError,
    RobotFaultError,
)
from hardware.interfaces import Arm, ArmWrapper, CameraWrapper, Gripper, GripperWrapper, RGBDCamera
from hardware.kinematics import RobotModel
from hardware.motion import MotionPlanner
from hardware.transforms import matrix_to_quat, pose_to_matrix, rigidity_error
from hardware.types import CameraIntrinsics, GripperState, JointTrajectory, RGBDFrame
from tests.doubles import FakeClock, fake_flexivrdk, fake_modbus, fake_pyrealsense2

HOME = np.array(CellConfig().home_joints)
SERIAL = "Rizon4-TEST01"
CAMERA_SERIAL = "012345678901"
# "wrapped": the PyBullet device behind its role's forwarding wrapper (hardware.interfaces.ArmWrapper...),
# the base every decorator (safety, recording, a test's fault) builds on.
ARM_BACKENDS = ["flexiv", "pybullet", "wrapped"]
GRIPPER_BACKENDS = ["robotiq", "flexiv", "pybullet", "wrapped"]
CAMERA_BACKENDS = ["realsense", "pybullet", "wrapped"]


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel()


@dataclass
class Rig:
    """A device under test and what its backend lets a test observe."""

    device: Any
    motion_commands: Callable[[], int]
    clock: Any = None
    fake: Any = None
    cleanup: list[Callable[[], None]] = field(default_factory=list)


def flexiv_arm(monkeypatch: pytest.MonkeyPatch, model: RobotModel, **config: object) -> Rig:
    """A FlexivArm on the fake RDK (flange pose reported as the URDF's FK)."""
    from hardware.flexiv.arm import FlexivArm
    from hardware.flexiv.config import FlexivArmConfig

    clock = FakeClock()
    rdk = fake_flexivrdk.install(monkeypatch, fk=model.fk, q0=HOME, clock=clock, serial=SERIAL)
    arm = FlexivArm(FlexivArmConfig(serial=SERIAL, **config), clock=clock, fk=model.fk)
    return Rig(arm, lambda: len(rdk.motion_commands()), clock, rdk)


def sim_cell_rig() -> tuple[Any, Callable[[], None]]:
    from hardware.pybullet.cell import build_sim_cell

    cell = build_sim_cell(CellConfig())
    return cell, cell.close


def sim_arm(monkeypatch: pytest.MonkeyPatch) -> Rig:
    """The PyBullet arm; every trajectory that reaches it is counted."""
    cell, close = sim_cell_rig()
    arm = cell.arm
    reached: list[JointTrajectory] = []
    execute = arm.execute

    def counting(trajectory: JointTrajectory) -> None:
        reached.append(trajectory)
        execute(trajectory)

    monkeypatch.setattr(arm, "execute", counting)
    return Rig(arm, lambda: len(reached), cell.clock, cell, [close])


@pytest.fixture(params=ARM_BACKENDS)
def arm_rig(
    request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch, model: RobotModel
) -> Iterator[Rig]:
    rig = flexiv_arm(monkeypatch, model) if request.param == "flexiv" else sim_arm(monkeypatch)
    if request.param == "wrapped":
        rig.device = ArmWrapper(rig.device)
    yield rig
    rig.device.disconnect()
    for step in rig.cleanup:
        step()


@pytest.fixture(params=GRIPPER_BACKENDS)
def gripper_rig(
    request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch, model: RobotModel
) -> Iterator[Rig]:
    cleanup: list[Callable[[], None]] = []
    if request.param == "robotiq":
        from hardware.robotiq.gripper import RobotiqConfig, RobotiqGripper

        clock = FakeClock()
        device = fake_modbus.install(monkeypatch, clock=clock)
        gripper: Gripper = RobotiqGripper(RobotiqConfig(port="rs485"), clock=clock)
        rig = Rig(gripper, lambda: len(device.log.named("write_registers")), clock, device)
    elif request.param == "flexiv":
        from hardware.flexiv.gripper import FlexivGripper, FlexivGripperConfig

        arm_rig = flexiv_arm(monkeypatch, model)
        arm_rig.device.connect()
        gripper = FlexivGripper(arm_rig.device, FlexivGripperConfig(name="Flexiv-GN01"))
        rdk = arm_rig.fake
        rig = Rig(gripper, lambda: len(rdk.log.named("Gripper.Move", "Gripper.Grasp")), arm_rig.clock, rdk)
    else:
        cell, close = sim_cell_rig()
        cell.arm.connect()
        gripper = GripperWrapper(cell.gripper) if request.param == "wrapped" else cell.gripper
        rig = Rig(gripper, lambda: 0, cell.clock, cell)
        cleanup.append(close)
    yield rig
    rig.device.disconnect()
    for step in cleanup:
        step()


T_FIXED = pose_to_matrix([0.584, 0.0, 0.75], [1.0, 0.0, 0.0, 0.0])  # looking straight down


@pytest.fixture(params=CAMERA_BACKENDS)
def camera_rig(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> Iterator[Rig]:
    cleanup: list[Callable[[], None]] = []
    if request.param == "realsense":
        from hardware.realsense.camera import RealSenseCamera, RealSenseConfig, fixed_mount

        clock = FakeClock()
        fake = fake_pyrealsense2.install(monkeypatch, clock=clock, serials=(CAMERA_SERIAL,))
        config = RealSenseConfig(name="overhead", serial=CAMERA_SERIAL, warmup_frames=2)
        camera: RGBDCamera = RealSenseCamera(config, T_base_cam=fixed_mount(T_FIXED), clock=clock)
        rig = Rig(camera, lambda: 0, clock, fake)
        expected_pose = T_FIXED
    else:
        cell, close = sim_cell_rig()
        camera = cell.camera("overhead")
        camera = CameraWrapper(camera) if request.param == "wrapped" else camera
        rig = Rig(camera, lambda: 0, cell.clock, cell)
        expected_pose = CellConfig().camera("overhead").T_mount_cam
        cleanup.append(close)
    rig.fake = (rig.fake, expected_pose)
    yield rig
    camera.disconnect()
    for step in cleanup:
        step()


def small_move(model: RobotModel, q0: np.ndarray, dq: float = 0.1) -> JointTrajectory:
    """A planned joint move of ``dq`` rad on every joint (from home it stays well above the table)."""
    planner = MotionPlanner(model, CellConfig().motion)
    return planner.move_joints(q0, q0 + dq)


# ---------------------------------------------------------------------------------------------------------
# The contract every backend meets
# ---------------------------------------------------------------------------------------------------------
def test_arm_lifecycle_and_context_manager(arm_rig: Rig) -> None:
    arm: Arm = arm_rig.device
    assert not arm.is_connected
    with arm:
        assert arm.is_connected
    assert not arm.is_connected
    arm.disconnect()  # idempotent
    assert not arm.is_connected


def test_arm_refuses_motion_before_connect(arm_rig: Rig, model: RobotModel) -> None:
    arm: Arm = arm_rig.device
    with pytest.raises(DeviceNotConnectedError):
        arm.execute(small_move(model, HOME))
    assert arm_rig.motion_commands() <= 1  # the sim's counter sees the call; the fake RDK saw nothing
    if isinstance(arm_rig.fake, fake_flexivrdk.FakeFlexivRDK):
        assert arm_rig.fake.motion_commands() == []


def test_arm_reports_joints_in_radians_and_the_flange_pose_in_metres_xyzw(
    arm_rig: Rig, model: RobotModel
) -> None:
    arm: Arm = arm_rig.device
    arm.connect()
    q = arm.joint_positions()
    assert q.shape == (7,) and q.dtype == np.float64
    np.testing.assert_allclose(q, HOME, atol=2e-3)
    T = arm.flange_pose()
    assert rigidity_error(T) is None
    # Rizon 4 home (reference FK): flange at (0.687, -0.113, 0.327) m pointing down, xyzw (0, 1, 0, 0).
    np.testing.assert_allclose(T[:3, 3], [0.687, -0.113, 0.327], atol=2e-3)
    quat = matrix_to_quat(T)
    assert abs(abs(quat[1]) - 1.0) < 2e-3, quat
    np.testing.assert_allclose(T, model.fk(q), atol=1e-3)


def test_arm_executes_a_planned_trajectory_to_its_end(arm_rig: Rig, model: RobotModel) -> None:
    arm: Arm = arm_rig.device
    arm.connect()
    trajectory = small_move(model, arm.joint_positions())
    arm.execute(trajectory)
    np.testing.assert_allclose(arm.joint_positions(), trajectory.end, atol=3e-3)
    np.testing.assert_allclose(arm.flange_pose()[:3, 3], model.fk(trajectory.end)[:3, 3], atol=1e-3)
    assert arm_rig.motion_commands() > 0
    arm.stop()


@pytest.mark.parametrize("problem", ["wrong dof", "far start"])
def test_arm_refuses_a_bad_trajectory_before_moving(arm_rig: Rig, model: RobotModel, problem: str) -> None:
    arm: Arm = arm_rig.device
    arm.connect()
    q0 = arm.joint_positions()
    if problem == "wrong dof":
        trajectory = JointTrajectory(
            times=np.array([0.0, 1.0]), positions=np.zeros((2, 6)), velocities=np.zeros((2, 6))
        )
    else:
        trajectory = small_move(model, q0 + 0.3)
    before = arm_rig.motion_commands()
    with pytest.raises(ValueError):
        arm.execute(trajectory)
    if isinstance(arm_rig.fake, fake_flexivrdk.FakeFlexivRDK):
        assert arm_rig.fake.motion_commands() == []
    else:
        assert arm_rig.motion_commands() == before + 1  # it reached the sim, which refused it
    np.testing.assert_allclose(arm.joint_positions(), q0, atol=1e-3)


def test_gripper_lifecycle(gripper_rig: Rig) -> None:
    gripper: Gripper = gripper_rig.device
    assert not gripper.is_connected
    with pytest.raises(DeviceNotConnectedError):
        gripper.move(0.04)
    gripper.connect()
    assert gripper.is_connected
    gripper.disconnect()
    gripper.disconnect()
    assert not gripper.is_connected


def test_gripper_moves_in_metres_and_reports_its_width(gripper_rig: Rig) -> None:
    gripper: Gripper = gripper_rig.device
    gripper.connect()
    assert gripper.max_width == pytest.approx(0.085)
    took = gripper.open()
    assert isinstance(took, float) and took >= 0.0
    state = gripper.state()
    assert isinstance(state, GripperState)
    assert state.width == pytest.approx(0.085, abs=2e-3) and not state.object_detected
    took = gripper.move(0.04)
    assert gripper.state().width == pytest.approx(0.04, abs=2e-3)
    assert took > 0.0  # 45 mm of travel takes time on every backend's clock


def test_gripper_closing_on_nothing_detects_no_object(gripper_rig: Rig) -> None:
    gripper: Gripper = gripper_rig.device
    gripper.connect()
    gripper.open()
    gripper.grasp()
    state = gripper.state()
    assert state.width < 0.004 and not state.object_detected


@pytest.mark.parametrize("width", [-0.001, 0.2])
def test_gripper_refuses_a_width_outside_its_stroke(gripper_rig: Rig, width: float) -> None:
    gripper: Gripper = gripper_rig.device
    gripper.connect()
    before = gripper_rig.motion_commands()
    with pytest.raises(ValueError):
        gripper.move(width)
    assert gripper_rig.motion_commands() == before


def test_camera_lifecycle(camera_rig: Rig) -> None:
    camera: RGBDCamera = camera_rig.device
    assert not camera.is_connected
    with pytest.raises(DeviceNotConnectedError):
        camera.capture()
    with camera:
        assert camera.is_connected
    assert not camera.is_connected


def test_camera_frame_is_aligned_in_metres_with_its_pose(camera_rig: Rig) -> None:
    camera: RGBDCamera = camera_rig.device
    camera.connect()
    _, expected_pose = camera_rig.fake
    frame = camera.capture()
    assert isinstance(frame, RGBDFrame) and frame.camera == camera.name == "overhead"
    intr = camera.intrinsics
    assert isinstance(intr, CameraIntrinsics) and frame.intrinsics == intr
    assert frame.color.shape == (intr.height, intr.width, 3) and frame.color.dtype == np.uint8
    assert frame.depth.shape == (intr.height, intr.width) and frame.depth.dtype == np.float32
    valid = frame.depth[np.isfinite(frame.depth) & (frame.depth > 0)]
    assert valid.size > 0.5 * frame.depth.size
    assert 0.3 < float(np.median(valid)) < 1.0  # metres, not millimetres or device units
    assert 500 < intr.fx < 700  # D435-like colour intrinsics at 640 x 480
    np.testing.assert_allclose(frame.T_base_cam, expected_pose, atol=1e-9)
    second = camera.capture()
    assert second.stamp >= frame.stamp


# ---------------------------------------------------------------------------------------------------------
# What the real backends put on the wire (read from the doubles' call logs)
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("rate", [10.0, 50.0, 100.0])
def test_flexiv_streams_resampled_joint_positions_at_the_configured_rate(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel, rate: float
) -> None:
    rig = flexiv_arm(monkeypatch, model, stream_rate=rate)
    arm, rdk = rig.device, rig.fake
    arm.connect()
    trajectory = small_move(model, HOME)
    arm.execute(trajectory)
    sends = rdk.log.named("SendJointPosition")
    times = np.array([c.time for c in sends])
    whole_periods = math.floor(trajectory.duration * rate + 1e-9)
    ends_between_ticks = trajectory.duration - whole_periods / rate > 1e-9
    assert len(sends) == whole_periods + 1 + int(ends_between_ticks)
    intervals = np.diff(times)[:-1]  # the last interval may be shorter (it ends on the trajectory's end)
    np.testing.assert_allclose(intervals, 1.0 / rate, atol=1e-9)
    assert np.diff(times)[-1] <= 1.0 / rate + 1e-9
    t = times - times[0]
    for call, ti in zip(sends, t, strict=True):
        positions, velocities, max_vel, max_acc = call.args
        assert len(positions) == len(velocities) == len(max_vel) == len(max_acc) == 7
        expected = [np.interp(ti, trajectory.times, trajectory.positions[:, j]) for j in range(7)]
        np.testing.assert_allclose(positions, expected, atol=1e-9)  # radians, resampled from our samples
    np.testing.assert_allclose(sends[0].args[0], trajectory.start, atol=1e-12)
    np.testing.assert_allclose(sends[-1].args[0], trajectory.end, atol=1e-12)
    np.testing.assert_allclose(sends[-1].args[1], np.zeros(7), atol=1e-9)
    assert sends[0].args[2] == list(CellConfig().motion.max_velocity)


def test_flexiv_switches_mode_once_before_streaming_and_before_primitives(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel
) -> None:
    rig = flexiv_arm(monkeypatch, model)
    arm, rdk = rig.device, rig.fake
    arm.connect()
    first = small_move(model, HOME)
    arm.execute(first)
    arm.execute(small_move(model, first.end, dq=-0.1))
    names = rdk.log.names()
    switches = rdk.log.named("SwitchMode")
    assert [c.args[0].name for c in switches] == ["NRT_JOINT_POSITION"]
    assert names.index("SwitchMode") < names.index("SendJointPosition")
    target = HOME + 0.1
    arm.move_joints(target)
    switches = rdk.log.named("SwitchMode")
    assert [c.args[0].name for c in switches] == ["NRT_JOINT_POSITION", "NRT_PRIMITIVE_EXECUTION"]
    (move,) = rdk.log.named("ExecutePrimitive")
    name, params = move.args
    assert name == "MoveJ"
    np.testing.assert_allclose(params["target"].q, np.degrees(target), atol=1e-9)  # MoveJ takes degrees
    np.testing.assert_allclose(arm.joint_positions(), target, atol=1e-9)


def test_flexiv_pose_is_read_w_first_and_returned_xyzw(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel
) -> None:
    rig = flexiv_arm(monkeypatch, model)
    arm, rdk = rig.device, rig.fake
    arm.connect()
    half = math.sqrt(0.5)
    # 90 deg about base z: [x, y, z, qw, qx, qy, qz] with qw = qz = sqrt(1/2).
    rdk.reported_flange_pose = [0.5, -0.1, 0.3, half, 0.0, 0.0, half]
    T = arm.flange_pose()
    np.testing.assert_allclose(T[:3, 3], [0.5, -0.1, 0.3])
    np.testing.assert_allclose(T[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(matrix_to_quat(T), [0.0, 0.0, half, half], atol=1e-12)


@pytest.mark.parametrize(
    ("failure", "error"),
    [
        ("fault_after", RobotFaultError),
        ("estop_after", EmergencyStopError),
        ("drop_after", ConnectionLostError),
    ],
)
def test_flexiv_stops_on_a_fault_during_a_trajectory(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel, failure: str, error: type[HardwareError]
) -> None:
    rig = flexiv_arm(monkeypatch, model)
    arm, rdk = rig.device, rig.fake
    arm.connect()
    setattr(rdk, failure, 5)
    with pytest.raises(error):
        arm.execute(small_move(model, HOME))
    names = rdk.log.names()
    assert names.count("SendJointPosition") == 5  # nothing was sent once the failure showed
    last_send = len(names) - 1 - names[::-1].index("SendJointPosition")
    assert "Stop" in names[last_send:]
    assert not arm.is_connected
    with pytest.raises(DeviceNotConnectedError):
        arm.execute(small_move(model, HOME))


def test_realsense_depth_is_scaled_by_the_device_depth_unit_and_aligned_after_filtering(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from hardware.realsense.camera import PostProcessing, RealSenseCamera, RealSenseConfig, fixed_mount

    clock = FakeClock()
    fake = fake_pyrealsense2.install(monkeypatch, clock=clock, serials=("A1", CAMERA_SERIAL))
    pp = PostProcessing(decimation=2, temporal=True)
    config = RealSenseConfig(name="wrist", serial=CAMERA_SERIAL, post_processing=pp, warmup_frames=0)
    camera = RealSenseCamera(config, T_base_cam=fixed_mount(T_FIXED), clock=clock)
    camera.connect()
    frame = camera.capture()
    assert fake.log.named("enable_device")[0].args == (CAMERA_SERIAL,)
    streams = {c.args[0].name: c.args[1:] for c in fake.log.named("enable_stream")}
    assert streams["color"][:3] == (640, 480, fake.module.format.rgb8)
    assert streams["depth"][:3] == (848, 480, fake.module.format.z16)
    assert [c.args[0].name for c in fake.log.named("align")] == ["color"]
    assert fake.processed[-1] == [
        "decimation",
        "depth_to_disparity",
        "spatial",
        "temporal",
        "disparity_to_depth",
        "hole_filling",
    ]
    valid = frame.depth[frame.depth > 0]
    np.testing.assert_allclose(valid, fake.scene_depth, atol=1e-6)  # 4800 units x 0.125 mm
    assert (frame.depth[:, :5] == 0).all()  # the invalid band stays invalid (0), not a distance
    assert frame.intrinsics.fx == fake.COLOR.fx and frame.intrinsics.cx == fake.COLOR.ppx
    camera.disconnect()


def test_robotiq_writes_counts_for_metres_speeds_and_newtons(monkeypatch: pytest.MonkeyPatch) -> None:
    from hardware.robotiq.gripper import RobotiqConfig, RobotiqGripper

    clock = FakeClock()
    device = fake_modbus.install(monkeypatch, clock=clock)
    gripper = RobotiqGripper(RobotiqConfig(port="rs485"), clock=clock)
    gripper.connect()
    gripper.move(0.085, speed=0.15, force=235.0)
    gripper.move(0.0425, speed=0.02, force=20.0)
    writes = [c for c in device.log.named("write_registers")]
    activation = [w.args for w in writes[:2]]
    assert activation == [(0x03E8, [0x0000, 0, 0]), (0x03E8, [0x0100, 0, 0])]  # reset, then rACT
    assert writes[2].args == (0x03E8, [0x0900, 3, 0xFFFF])  # rACT | rGTO, open count 3, full speed/force
    assert writes[3].args == (0x03E8, [0x0900, round(230 - 0.5 * 227), 0x0000])
    assert all(
        c.kwargs["device_id"] == 9 for c in device.log.named("write_registers", "read_input_registers")
    )
    assert {c.args[0] for c in device.log.named("read_input_registers")} == {0x07D0}
    assert gripper.state().width == pytest.approx(0.0425, abs=5e-4)
