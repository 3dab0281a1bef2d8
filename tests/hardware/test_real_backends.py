"""The real backends against the vendor-SDK doubles: connection, faults, versions, missing extras,
register encoding, camera recovery, the real cell config, the factory and ``doctor``."""

from __future__ import annotations

import json
import logging
import math
import subprocess
import sys
from datetime import datetime, timedelta, timezone
from pathlib import Path
from typing import Any

import numpy as np
import pydantic
import pytest
import yaml

from calibration.lens import LensDistortion, camera_distortion
from hardware.config import CellConfig
from hardware.errors import (
    ConnectionLostError,
    DeviceNotConnectedError,
    EmergencyStopError,
    HardwareError,
    KinematicsMismatchError,
    MissingExtraError,
    RobotFaultError,
    SafetyViolation,
)
from hardware.flexiv import (
    euler_zyx_degrees,
    flexiv_pose_to_matrix,
    flexivrdk_version_problem,
    matrix_to_flexiv_pose,
    resample_trajectory,
)
from hardware.kinematics import RobotModel
from hardware.realsense.camera import (
    RealSenseCamera,
    RealSenseConfig,
    distortion_model_name,
    fixed_mount,
)
from hardware.robotiq.gripper import RobotiqConfig, RobotiqGripper
from hardware.robotiq.registers import Command, Scaling, Status
from hardware.safety import SafeArm
from hardware.transforms import make_transform, pose_to_matrix, top_down_rotation
from hardware.types import JointTrajectory
from tests.doubles import FakeClock, fake_flexivrdk, fake_modbus, fake_pyrealsense2
from tests.hardware.test_contract import CAMERA_SERIAL, HOME, SERIAL, flexiv_arm, small_move


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel()


# ----- Flexiv arm ---------------------------------------------------------------------------------------
def test_connect_clears_a_fault_enables_and_waits_until_operational(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel
) -> None:
    rig = flexiv_arm(monkeypatch, model)
    rdk, clock = rig.fake, rig.clock
    rdk.fault = True
    start = clock.now()
    rig.device.connect()
    names = rdk.log.names()
    assert names[:3] == ["Robot", "fault", "ClearFault"]
    assert names.index("ClearFault") < names.index("Enable") < names.index("states")
    assert rdk.log.named("Robot")[0].args == (SERIAL,)
    assert clock.now() - start == pytest.approx(rdk.operational_delay, abs=0.06)
    assert rig.device.is_connected


@pytest.mark.parametrize(
    ("setup", "error", "words"),
    [
        ({"clear_fault_succeeds": False, "fault": True}, RobotFaultError, "could not be cleared"),
        ({"estop_released": False}, EmergencyStopError, "E-stop"),
        ({"operational_delay": 100.0}, RobotFaultError, "did not become operational"),
        ({"serial": "Rizon4-OTHER"}, ConnectionLostError, "Rizon4-TEST01"),
    ],
)
def test_connect_failures_raise_project_errors_and_never_enable_motion(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel, setup: dict, error: type, words: str
) -> None:
    rig = flexiv_arm(monkeypatch, model, connect_timeout=1.0)
    for key, value in setup.items():
        setattr(rig.fake, key, value)
    with pytest.raises(error, match=words):
        rig.device.connect()
    assert not rig.device.is_connected
    assert rig.fake.motion_commands() == []


@pytest.mark.parametrize(
    ("offset_mm", "tolerance_mm", "refused"), [(2.0, 1.0, True), (0.4, 1.0, False), (2.0, 3.0, False)]
)
def test_connect_refuses_a_robot_whose_flange_pose_disagrees_with_the_urdf(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel, offset_mm: float, tolerance_mm: float, refused: bool
) -> None:
    rig = flexiv_arm(monkeypatch, model, fk_position_tolerance=tolerance_mm / 1000)
    rig.fake.flange_offset = np.array([0.0, offset_mm / 1000, 0.0])
    if refused:
        with pytest.raises(KinematicsMismatchError, match=f"{offset_mm:.2f} mm"):
            rig.device.connect()
        assert "Stop" in rig.fake.log.names() and not rig.device.is_connected
        with pytest.raises(DeviceNotConnectedError):
            rig.device.execute(small_move(model, HOME))
    else:
        rig.device.connect()
        agreement = rig.device.fk_agreement()
        assert agreement.position_error == pytest.approx(offset_mm / 1000, abs=1e-9)
    assert rig.fake.motion_commands() == []


def test_reconnecting_after_a_fault_clears_it_and_motion_resumes(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel
) -> None:
    rig = flexiv_arm(monkeypatch, model)
    arm, rdk = rig.device, rig.fake
    arm.connect()
    rdk.fault_after = 3
    with pytest.raises(RobotFaultError):
        arm.execute(small_move(model, HOME))
    rdk.fault_after = None
    arm.connect()
    assert rdk.log.names().count("Robot") == 1  # the same RDK connection, brought up again
    assert "ClearFault" in rdk.log.names()
    arm.execute(small_move(model, arm.joint_positions()))
    assert arm.is_connected


def test_an_rdk_exception_is_explained_by_the_controller_flags(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel
) -> None:
    rig = flexiv_arm(monkeypatch, model)
    arm, rdk = rig.device, rig.fake
    arm.connect()
    original = rdk.module.Robot.SendJointPosition

    def faulting(self: object, *args: object) -> None:
        rdk.fault = True
        raise RuntimeError("[flexivrdk] command rejected")

    monkeypatch.setattr(rdk.module.Robot, "SendJointPosition", faulting)
    with pytest.raises(RobotFaultError, match="command rejected"):
        arm.execute(small_move(model, HOME))
    monkeypatch.setattr(rdk.module.Robot, "SendJointPosition", original)
    rdk.link_up = False
    with pytest.raises(ConnectionLostError):
        arm.connect()


def test_the_default_fk_is_the_projects_urdf(monkeypatch: pytest.MonkeyPatch, model: RobotModel) -> None:
    from hardware.flexiv.arm import FlexivArm
    from hardware.flexiv.config import FlexivArmConfig

    clock = FakeClock()
    fake_flexivrdk.install(monkeypatch, fk=model.fk, q0=HOME, clock=clock, serial=SERIAL)
    arm = FlexivArm(FlexivArmConfig(serial=SERIAL), clock=clock)
    arm.connect()
    assert arm.fk_agreement().position_error < 1e-9


@pytest.mark.parametrize(("version", "words"), [("2.0.1", "Enlight"), ("1.8.3", "v3.10"), ("0.9", "1.9.x")])
def test_an_rdk_that_cannot_drive_a_rizon_is_refused(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel, version: str, words: str
) -> None:
    from hardware.flexiv.arm import FlexivArm
    from hardware.flexiv.config import FlexivArmConfig

    fake_flexivrdk.install(monkeypatch, fk=model.fk, q0=HOME, clock=FakeClock(), version=version)
    with pytest.raises(ImportError, match=words):
        FlexivArm(FlexivArmConfig(serial=SERIAL))
    assert flexivrdk_version_problem("1.9.4.1") is None
    assert flexivrdk_version_problem("1.10.0") is not None
    assert "could not be read" in str(flexivrdk_version_problem(None))


def test_primitive_mode_runs_movej_to_the_trajectory_end(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel
) -> None:
    rig = flexiv_arm(monkeypatch, model, command_mode="primitive", primitive_speed=0.3)
    rig.device.connect()
    trajectory = small_move(model, HOME)
    rig.device.execute(trajectory)
    (call,) = rig.fake.log.named("ExecutePrimitive")
    assert call.args[0] == "MoveJ" and call.args[1]["jntVelScale"] == 30
    np.testing.assert_allclose(call.args[1]["target"].q, np.degrees(trajectory.end))
    assert rig.fake.log.named("SendJointPosition") == []


def test_movel_sends_metres_and_euler_zyx_degrees(monkeypatch: pytest.MonkeyPatch, model: RobotModel) -> None:
    rig = flexiv_arm(monkeypatch, model)
    rig.device.connect()
    target = make_transform(top_down_rotation(math.radians(30)), [0.6, 0.05, 0.2])
    rig.device.move_linear(target, speed=0.2)
    (call,) = rig.fake.log.named("ExecutePrimitive")
    coord = call.args[1]["target"]
    assert call.args[0] == "MoveL" and call.args[1]["vel"] == 0.2
    assert coord.position == pytest.approx([0.6, 0.05, 0.2]) and coord.ref_frame == ["WORLD", "WORLD_ORIGIN"]
    rx, ry, rz = np.radians(coord.orientation)
    Rz = np.array([[np.cos(rz), -np.sin(rz), 0], [np.sin(rz), np.cos(rz), 0], [0, 0, 1]])
    Ry = np.array([[np.cos(ry), 0, np.sin(ry)], [0, 1, 0], [-np.sin(ry), 0, np.cos(ry)]])
    Rx = np.array([[1, 0, 0], [0, np.cos(rx), -np.sin(rx)], [0, np.sin(rx), np.cos(rx)]])
    np.testing.assert_allclose(Rz @ Ry @ Rx, target[:3, :3], atol=1e-12)
    np.testing.assert_allclose(euler_zyx_degrees(np.eye(3)), [0, 0, 0], atol=1e-12)


def test_pose_conversion_round_trips_w_first() -> None:
    T = pose_to_matrix([0.1, 0.2, 0.3], [0.0, 1.0, 0.0, 0.0])
    pose = matrix_to_flexiv_pose(T)
    np.testing.assert_allclose(pose[3:], [0.0, 0.0, 1.0, 0.0], atol=1e-12)  # qw, qx, qy, qz
    np.testing.assert_allclose(flexiv_pose_to_matrix(pose), T, atol=1e-12)
    with pytest.raises(HardwareError, match="7-element"):
        flexiv_pose_to_matrix([0.0] * 6)


def test_resampling_keeps_the_exact_end_and_refuses_bad_rates() -> None:
    times = np.linspace(0.0, 0.995, 200)
    positions = np.outer(times, np.ones(7))
    trajectory = JointTrajectory(times=times, positions=positions, velocities=np.ones((200, 7)))
    samples = resample_trajectory(trajectory, 100.0)
    assert len(samples.times) == 101 and samples.times[-1] == pytest.approx(0.995)
    np.testing.assert_allclose(np.diff(samples.times)[:-1], 0.01)
    np.testing.assert_allclose(samples.positions[:, 0], samples.times)
    with pytest.raises(ValueError, match="positive"):
        resample_trajectory(trajectory, 0.0)
    from hardware.flexiv.config import FlexivArmConfig

    for rate in (0.5, 250.0):
        with pytest.raises(pydantic.ValidationError, match="stream_rate"):
            FlexivArmConfig(serial=SERIAL, stream_rate=rate)


# ----- Missing vendor SDKs ------------------------------------------------------------------------------
def test_importing_the_backends_loads_no_vendor_sdk() -> None:
    code = (
        "import sys, hardware.flexiv.arm, hardware.flexiv.gripper, hardware.realsense.camera, "
        "hardware.robotiq.gripper, hardware.safety, hardware.real_config, hardware.factory\n"
        "loaded = [m for m in ('flexivrdk', 'pyrealsense2', 'pymodbus') if m in sys.modules]\n"
        "assert not loaded, loaded\n"
    )
    root = Path(__file__).resolve().parents[2]
    subprocess.run([sys.executable, "-c", code], cwd=root, check=True, timeout=120)


def test_constructing_a_backend_without_its_sdk_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    from hardware.flexiv.arm import FlexivArm
    from hardware.flexiv.config import FlexivArmConfig

    for module in ("flexivrdk", "pyrealsense2", "pymodbus", "pymodbus.client"):
        monkeypatch.setitem(sys.modules, module, None)  # makes `import module` raise ImportError
    constructors = [
        lambda: FlexivArm(FlexivArmConfig(serial=SERIAL)),
        lambda: RealSenseCamera(RealSenseConfig(name="wrist", serial="1"), T_base_cam=fixed_mount(np.eye(4))),
        lambda: RobotiqGripper(RobotiqConfig(port="rs485")),
    ]
    for package, construct in zip(("flexivrdk", "pyrealsense2", "pymodbus"), constructors, strict=True):
        with pytest.raises(MissingExtraError, match=r"\.\[real\]") as info:
            construct()
        assert (
            isinstance(info.value, ImportError)
            and info.value.package == package
            and info.value.extra == "real"
        )


# ----- Flexiv gripper -----------------------------------------------------------------------------------
def test_flexiv_gripper_sends_metres_and_newtons_and_detects_a_held_object(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel
) -> None:
    from hardware.flexiv.gripper import FlexivGripper, FlexivGripperConfig

    rig = flexiv_arm(monkeypatch, model)
    gripper = FlexivGripper(rig.device, FlexivGripperConfig(name="Flexiv-GN01"))
    with pytest.raises(DeviceNotConnectedError):
        gripper.connect()  # the arm's connection comes first
    rig.device.connect()
    gripper.connect()
    assert rig.fake.log.named("Gripper.Enable")[0].args == ("Flexiv-GN01",)
    gripper.move(0.05, speed=0.1, force=40.0)
    assert rig.fake.log.named("Gripper.Move")[-1].args == (0.05, 0.1, 40.0)
    rig.fake.object_width = 0.03
    gripper.grasp(force=80.0)
    assert rig.fake.log.named("Gripper.Grasp")[-1].args == (80.0,)
    state = gripper.state()
    assert state.object_detected and state.width == pytest.approx(0.03)
    with pytest.raises(ValueError, match="force"):
        gripper.grasp(force=500.0)


def test_flexiv_gripper_with_an_unknown_name_is_refused(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel
) -> None:
    from hardware.flexiv.gripper import FlexivGripper, FlexivGripperConfig

    rig = flexiv_arm(monkeypatch, model)
    rig.device.connect()
    with pytest.raises(ConnectionLostError, match="Robotiq-2F-85"):
        FlexivGripper(rig.device, FlexivGripperConfig(name="Robotiq-2F-85")).connect()


# ----- RealSense ----------------------------------------------------------------------------------------
def realsense(
    monkeypatch: pytest.MonkeyPatch, **config: Any
) -> tuple[RealSenseCamera, fake_pyrealsense2.FakeRealSense]:
    clock = FakeClock()
    fake = fake_pyrealsense2.install(monkeypatch, clock=clock, serials=(CAMERA_SERIAL,))
    settings = {"name": "wrist", "serial": CAMERA_SERIAL, "warmup_frames": 0, **config}
    camera = RealSenseCamera(RealSenseConfig(**settings), T_base_cam=fixed_mount(np.eye(4)), clock=clock)
    return camera, fake


def test_realsense_finds_the_device_by_serial(monkeypatch: pytest.MonkeyPatch) -> None:
    camera, _ = realsense(monkeypatch, serial="999")
    with pytest.raises(ConnectionLostError, match=CAMERA_SERIAL):
        camera.connect()
    assert not camera.is_connected


def test_realsense_restarts_after_frame_timeouts_and_gives_up_after_its_attempts(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    camera, fake = realsense(monkeypatch, reconnect_attempts=2, frame_timeout=0.5)
    camera.connect()
    fake.timeouts_left = 2
    frame = camera.capture()
    assert frame.depth.shape == (480, 640)
    assert fake.log.names().count("start") == 3 and fake.log.names().count("stop") == 2
    assert {c.args[0] for c in fake.log.named("wait_for_frames")} == {500}
    fake.timeouts_left = 3
    with pytest.raises(ConnectionLostError, match="USB"):
        camera.capture()
    assert not camera.is_connected


def test_realsense_without_filters_only_aligns(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    from hardware.realsense.camera import PostProcessing

    camera, fake = realsense(monkeypatch, post_processing=PostProcessing(spatial=False, hole_filling=False))
    fake.COLOR = fake_pyrealsense2.intrinsics(640, 480, 610.0, 610.0, 320.0, 240.0, [0.1, 0, 0, 0, 0])
    with caplog.at_level(logging.WARNING):
        camera.connect()
    assert "inverse_brown_conrady distortion" in caplog.text and camera.distortion[0] == 0.1
    # What the calibration reads from it: the coefficients and the direction librealsense names.
    assert camera_distortion(camera) == LensDistortion(
        model="inverse_brown_conrady", coefficients=(0.1, 0.0, 0.0, 0.0, 0.0)
    )
    camera.capture()
    assert fake.processed == [[]] and fake.log.named("process") == []


@pytest.mark.parametrize(
    ("model", "name"),
    [
        ("inverse_brown_conrady", "inverse_brown_conrady"),
        ("brown_conrady", "opencv"),  # the ideal-to-image direction, OpenCV's
        ("none", None),
        ("kannala_brandt4", "kannala_brandt4"),
    ],
)
def test_realsense_names_its_lens_model_as_the_calibration_does(
    monkeypatch: pytest.MonkeyPatch, model: str, name: str | None
) -> None:
    camera, fake = realsense(monkeypatch)
    coeffs = [0.1, -0.2, 0.0, 0.0, 0.05]
    lens = fake_pyrealsense2.distortion[model]
    fake.COLOR = fake_pyrealsense2.intrinsics(640, 480, 610.0, 610.0, 320.0, 240.0, coeffs, lens)
    camera.connect()
    assert camera.distortion_model == name == distortion_model_name(fake.COLOR)
    if name is None:
        assert camera.distortion == [0.0] * 5 and camera_distortion(camera) is None
    elif name == "kannala_brandt4":
        with pytest.raises(ValueError, match="'kannala_brandt4' lens model"):
            camera_distortion(camera)
    else:
        assert camera_distortion(camera) == LensDistortion(model=name, coefficients=tuple(coeffs))  # type: ignore[arg-type]


def test_a_flange_camera_pose_follows_the_arm_at_capture(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel
) -> None:
    from hardware.realsense.camera import flange_mount

    rig = flexiv_arm(monkeypatch, model)
    arm = rig.device
    arm.connect()
    fake_pyrealsense2.install(monkeypatch, clock=rig.clock, serials=(CAMERA_SERIAL,))
    T_flange_cam = make_transform(np.eye(3), [0.06, 0.0, 0.04])
    config = RealSenseConfig(name="wrist", serial=CAMERA_SERIAL, warmup_frames=0)
    camera = RealSenseCamera(config, T_base_cam=flange_mount(arm, T_flange_cam), clock=rig.clock)
    camera.connect()
    first = camera.capture()
    arm.execute(small_move(model, HOME))
    second = camera.capture()
    np.testing.assert_allclose(first.T_base_cam, model.fk(HOME) @ T_flange_cam, atol=1e-9)
    np.testing.assert_allclose(second.T_base_cam, model.fk(HOME + 0.1) @ T_flange_cam, atol=1e-9)
    assert second.stamp > first.stamp
    with pytest.raises(ValueError, match="rigid"):
        fixed_mount(2 * np.eye(4))


# ----- Robotiq 2F-85 ------------------------------------------------------------------------------------
def test_register_encoding_and_scaling() -> None:
    assert Command(activate=True, go_to=True, position=0x12, speed=0x34, force=0x56).registers() == [
        0x0900,
        0x0012,
        0x3456,
    ]
    status = Status.from_registers([0xB900, 0x0E80, 0x7F10])  # gOBJ 2, gSTA 3, gGTO, gACT; fault 0x0E
    assert status.ready and status.going and status.object_detected and status.object_status == 2
    assert status.fault == 0x0E and "overcurrent" in str(status.fault_message)
    assert (status.position_request, status.position, status.current) == (0x80, 0x7F, 0x10)
    scaling = Scaling()
    assert scaling.position_count(0.085) == 3 and scaling.position_count(0.0) == 230
    assert scaling.width(3) == pytest.approx(0.085) and scaling.width(255) == 0.0
    assert (scaling.speed_count(0.02), scaling.speed_count(0.15)) == (0, 255)
    assert (scaling.force_count(20.0), scaling.force_count(235.0)) == (0, 255)
    for bad in (
        lambda: scaling.position_count(0.09),
        lambda: scaling.speed_count(0.2),
        lambda: scaling.force_count(5),
    ):
        with pytest.raises(ValueError):
            bad()
    with pytest.raises(ValueError, match="byte"):
        Command(activate=True, position=300).registers()
    with pytest.raises(ValueError):
        Status.from_registers([0, 0])


def robotiq(
    monkeypatch: pytest.MonkeyPatch, **kwargs: Any
) -> tuple[RobotiqGripper, fake_modbus.FakeRobotiq2F85]:
    clock = FakeClock()
    device = fake_modbus.install(monkeypatch, clock=clock, **kwargs)
    return RobotiqGripper(RobotiqConfig(port="rs485", activation_timeout=2.0), clock=clock), device


def test_robotiq_grasp_stalls_on_an_object_and_reports_it(monkeypatch: pytest.MonkeyPatch) -> None:
    gripper, device = robotiq(monkeypatch)
    gripper.connect()
    gripper.open()
    device.object_count = 150
    took = gripper.grasp(force=100.0)
    state = gripper.state()
    assert state.object_detected and state.width == pytest.approx(Scaling().width(150))
    assert took == pytest.approx((150 - 3) / (227 / 85) / 100.0, abs=0.05)  # 100 mm/s default speed
    assert device.log.named("write_registers")[-1].args[1][1] == 255  # squeeze past the closed count


def test_robotiq_probe_reads_without_moving_and_faults_are_reported(monkeypatch: pytest.MonkeyPatch) -> None:
    gripper, device = robotiq(monkeypatch)
    status = gripper.probe()
    assert not status.ready and device.log.named("write_registers") == []
    device.fault = 0x0E
    with pytest.raises(HardwareError, match="overcurrent"):
        gripper.connect()


def test_robotiq_activation_timeout_and_offline_bus(monkeypatch: pytest.MonkeyPatch) -> None:
    gripper, device = robotiq(monkeypatch)
    device.activation_time = 100.0
    with pytest.raises(HardwareError, match="activating"):
        gripper.connect()
    gripper, device = robotiq(monkeypatch)
    device.online = False
    with pytest.raises(ConnectionLostError, match="rs485"):
        gripper.connect()


def test_pymodbus_adapter_uses_the_installed_releases_unit_keyword(monkeypatch: pytest.MonkeyPatch) -> None:

    clock = FakeClock()
    device = fake_modbus.install(monkeypatch, clock=clock, unit_keyword="slave", slave_id=5)
    gripper = RobotiqGripper(RobotiqConfig(port="rs485", slave_id=5), clock=clock)
    gripper.connect()
    assert all(c.kwargs["slave"] == 5 for c in device.log.named("read_input_registers", "write_registers"))
    (created,) = device.log.named("ModbusSerialClient")
    assert created.args == ("rs485",)
    assert created.kwargs == {"baudrate": 115200, "bytesize": 8, "parity": "N", "stopbits": 1, "timeout": 0.2}


# ----- Real cell config, factory, doctor ----------------------------------------------------------------
def real_yaml(tmp_path: Path, *, calibration: str | None = "calib.json", **real: object) -> Path:
    data = {
        "cameras": [
            {
                "name": "wrist",
                "mount": "flange",
                "position": [0.06, 0.0, 0.04],
                "quat_xyzw": [0.0, 0.0, 0.7071067811865476, 0.7071067811865476],
                "fx": 609.5,
                "fy": 608.8,
                "cx": 318.2,
                "cy": 243.1,
            }
        ],
        "real": {
            "robot": {"serial": SERIAL},
            "cameras": [{"name": "wrist", "serial": CAMERA_SERIAL, "warmup_frames": 1}],
            "gripper": {"type": "robotiq", "port": "rs485"},
            **({"calibration_file": calibration} if calibration else {}),
            **real,
        },
    }
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


T_CALIBRATED = make_transform(np.eye(3), [0.05, 0.01, 0.03])


def write_calibration(tmp_path: Path, *, mode: str = "eye_in_hand", age_days: float = 1.0) -> Path:
    date = (datetime.now(timezone.utc) - timedelta(days=age_days)).isoformat()
    path = tmp_path / "calib.json"
    path.write_text(json.dumps({"mode": mode, "date": date, "transform": {"matrix": T_CALIBRATED.tolist()}}))
    return path


def install_all(monkeypatch: pytest.MonkeyPatch, model: RobotModel, clock: FakeClock, **rdk: object) -> tuple:
    fake_rdk = fake_flexivrdk.install(monkeypatch, fk=model.fk, q0=HOME, clock=clock, serial=SERIAL, **rdk)
    fake_rs = fake_pyrealsense2.install(monkeypatch, clock=clock, serials=(CAMERA_SERIAL,))
    gripper = fake_modbus.install(monkeypatch, clock=clock)
    return fake_rdk, fake_rs, gripper


def test_real_cell_yaml_loads_with_its_calibration_path_relative_to_the_file(tmp_path: Path) -> None:
    from hardware.real_config import RealCellConfig, load_cell_config

    config = load_cell_config(real_yaml(tmp_path))
    assert isinstance(config, RealCellConfig)
    assert config.real.calibration_file == tmp_path / "calib.json"
    assert config.real.require_calibration and config.real.calibration_camera == "wrist"
    plain = tmp_path / "sim.yaml"
    plain.write_text(yaml.safe_dump({"table_height": 0.01}))
    assert type(load_cell_config(plain)) is CellConfig


@pytest.mark.parametrize(
    ("real", "words"),
    [
        ({"cameras": [{"name": "side", "serial": "1"}]}, "no mount"),
        ({"safety": {"velocity_scale": 0.5}}, "velocity_scale"),
        ({"gripper": {"type": "schunk", "port": "x"}}, "type"),
        (
            {"cameras": [{"name": "wrist", "serial": "1"}, {"name": "wrist", "serial": "2"}]},
            "duplicate names",
        ),
        ({"calibrated_camera": "overhead"}, "calibrated_camera"),
    ],
)
def test_real_cell_config_refuses_inconsistent_devices(tmp_path: Path, real: dict, words: str) -> None:
    from hardware.real_config import RealCellConfig

    with pytest.raises(pydantic.ValidationError, match=words):
        RealCellConfig.from_yaml(real_yaml(tmp_path, **real))


def test_factory_builds_a_real_cell_that_moves_sees_and_grips(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel, tmp_path: Path
) -> None:
    from hardware.factory import build_cell
    from hardware.flexiv.arm import FlexivArm
    from hardware.real_config import load_cell_config
    from hardware.realsense.camera import RealSenseCamera
    from hardware.robotiq.gripper import RobotiqGripper

    clock = FakeClock()
    fake_rdk, _, _ = install_all(monkeypatch, model, clock)
    write_calibration(tmp_path)
    cell = build_cell("real", load_cell_config(real_yaml(tmp_path)), clock=clock)
    assert isinstance(cell.arm, SafeArm) and isinstance(cell.arm.inner, FlexivArm)
    assert isinstance(cell.gripper, RobotiqGripper) and isinstance(cell.camera("wrist"), RealSenseCamera)
    with cell:
        trajectory = cell.planner.move_joints(cell.arm.joint_positions(), HOME + 0.1)
        cell.arm.execute(trajectory)
        assert len(fake_rdk.motion_commands()) > 0
        frame = cell.camera("wrist").capture()
        # The calibrated T_flange_cam replaces the nominal mount.
        np.testing.assert_allclose(frame.T_base_cam, model.fk(HOME + 0.1) @ T_CALIBRATED, atol=1e-9)
        cell.gripper.move(0.04)
        assert cell.gripper.state().width == pytest.approx(0.04, abs=1e-3)
    assert not cell.arm.is_connected


def test_a_real_cell_without_its_calibration_refuses_to_move_unless_told(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel, tmp_path: Path
) -> None:
    from hardware.factory import build_cell
    from hardware.real_config import load_cell_config

    clock = FakeClock()
    fake_rdk, _, _ = install_all(monkeypatch, model, clock)
    config = load_cell_config(real_yaml(tmp_path))  # calib.json was never written
    cell = build_cell("real", config, clock=clock)
    cell.arm.connect()
    with pytest.raises(SafetyViolation, match="does not exist"):
        cell.arm.execute(small_move(model, HOME))
    assert fake_rdk.motion_commands() == []
    cell.arm.disconnect()
    calibrating = build_cell("real", config, clock=clock, require_calibration=False)
    calibrating.arm.connect()
    calibrating.arm.execute(small_move(model, HOME))
    assert len(fake_rdk.motion_commands()) > 0
    calibrating.arm.disconnect()


def test_factory_type_strings(tmp_path: Path) -> None:
    from hardware.factory import build_cell
    from hardware.pybullet.arm import SimArm
    from hardware.pybullet.cell import SimCell
    from hardware.real_config import load_cell_config

    with pytest.raises(ValueError, match="unknown cell type 'robot'"):
        build_cell("robot", CellConfig())
    with pytest.raises(ValueError, match="real:"):
        build_cell("real", CellConfig())
    twin = build_cell("sim", load_cell_config(real_yaml(tmp_path, safety={"velocity_scale": 1.0})))
    assert isinstance(twin, SimCell)
    try:
        assert isinstance(twin.arm, SafeArm) and isinstance(twin.arm.inner, SimArm)
        assert list(twin.cameras) == ["wrist"]
    finally:
        twin.close()


def test_doctor_passes_a_healthy_cell(
    monkeypatch: pytest.MonkeyPatch, model: RobotModel, tmp_path: Path
) -> None:
    from hardware.factory import doctor
    from hardware.real_config import load_cell_config

    clock = FakeClock()
    install_all(monkeypatch, model, clock)
    write_calibration(tmp_path)
    checks = doctor(load_cell_config(real_yaml(tmp_path)), clock=clock)
    by_name = {c.name: c for c in checks}
    assert set(by_name) == {
        "flexivrdk",
        "pyrealsense2",
        "pymodbus",
        "calibration",
        "robot",
        "fk",
        "camera wrist",
        "gripper",
    }
    assert all(c.status == "ok" for c in checks), [c for c in checks if c.status != "ok"]
    assert "1.9.2" in by_name["flexivrdk"].detail and "fx=609.5" in by_name["camera wrist"].detail
    assert doctor(CellConfig())[0].ok


@pytest.mark.parametrize(
    ("problem", "name", "status", "words"),
    [
        ("rdk 2.x", "flexivrdk", "fail", "Enlight"),
        ("no rdk", "flexivrdk", "fail", "real"),
        ("fk mismatch", "fk", "fail", "mm"),
        ("old calibration", "calibration", "warn", "days old"),
        ("eye-to-hand file", "calibration", "fail", "eye_to_hand"),
        ("no calibration", "calibration", "fail", "no calibration file"),
        ("intrinsics differ", "camera wrist", "warn", "differ"),
        ("gripper offline", "gripper", "fail", "rs485"),
        ("robot unreachable", "robot", "fail", "serial"),
    ],
)
def test_doctor_says_what_to_fix(
    monkeypatch: pytest.MonkeyPatch,
    model: RobotModel,
    tmp_path: Path,
    problem: str,
    name: str,
    status: str,
    words: str,
) -> None:
    from hardware.factory import doctor
    from hardware.real_config import load_cell_config

    clock = FakeClock()
    fake_rdk, fake_rs, gripper = install_all(
        monkeypatch, model, clock, version="2.0.0" if problem == "rdk 2.x" else "1.9.2"
    )
    write_calibration(
        tmp_path,
        age_days=90 if problem == "old calibration" else 1,
        mode="eye_to_hand" if "eye-to" in problem else "eye_in_hand",
    )
    if problem == "no rdk":
        monkeypatch.setitem(sys.modules, "flexivrdk", None)
    fake_rdk.flange_offset = np.array([0.0, 0.0, 0.005 if problem == "fk mismatch" else 0.0])
    fake_rs.COLOR = (
        fake_rs.COLOR
        if problem != "intrinsics differ"
        else fake_pyrealsense2.intrinsics(640, 480, 590, 590, 322, 241)
    )
    gripper.online = problem != "gripper offline"
    fake_rdk.link_up = problem != "robot unreachable"
    config = load_cell_config(
        real_yaml(tmp_path, calibration=None if problem == "no calibration" else "calib.json")
    )
    checks = {c.name: c for c in doctor(config, clock=clock)}
    check = checks[name]
    assert check.status == status and words in check.detail + check.fix, check
    assert check.fix  # every problem comes with what to do about it
    others = [c for c in checks.values() if c.name != name and c.status != "ok"]
    assert others == [], others
