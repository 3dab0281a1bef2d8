"""Build a Cell from a type string ("sim" | "real"), and check a real cell before it runs (``doctor``).

Every cell's arm is wrapped in :class:`~hardware.safety.SafeArm` by one call, :func:`safe_cell`, so the
same limits hold for the simulated and the physical cell. Vendor SDKs are imported only when a real cell
is built.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
import os
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Literal, TypeVar

import numpy as np

from hardware.calibration_file import CalibrationRecord, read_calibration
from hardware.cell import Cell
from hardware.config import CellConfig
from hardware.errors import HardwareError, KinematicsMismatchError
from hardware.interfaces import Clock, Gripper, RGBDCamera, WallClock
from hardware.kinematics import DEFAULT_URDF, RobotModel
from hardware.motion import MotionPlanner
from hardware.real_config import RealCellConfig
from hardware.realsense.camera import RealSenseConfig
from hardware.safety import SafeArm, SafetyConfig
from hardware.types import CameraIntrinsics

CELL_TYPES = ("sim", "real")

AnyCell = TypeVar("AnyCell", bound=Cell)


def build_cell(
    kind: str,
    config: CellConfig,
    *,
    clock: Clock | None = None,
    require_calibration: bool | None = None,
    seed: int = 0,
) -> Cell:
    """A cell of type ``kind``, not yet connected, with its arm behind the safety layer.

    Args:
        kind: ``"sim"`` (PyBullet) or ``"real"`` (Flexiv + RealSense + Robotiq/Flexiv gripper).
        config: the cell; ``"real"`` needs a :class:`RealCellConfig` (a ``real:`` section). A real
            cell's config also builds its simulated twin.
        clock: the real cell's clock (wall time by default); the simulation keeps its own.
        require_calibration: override the real config's ``require_calibration`` (``adqn calibrate``
            passes False, since it makes the file).
        seed: base seed of the simulated cameras' noise.

    Raises:
        ValueError: for an unknown ``kind`` or a real cell without a ``real:`` section.
        MissingExtraError: for a real cell whose vendor SDKs are not installed.
    """
    if kind == "sim":
        from hardware.pybullet.cell import build_sim_cell

        return safe_cell(build_sim_cell(config, seed=seed))
    if kind == "real":
        if not isinstance(config, RealCellConfig):
            raise ValueError(
                "a real cell needs a `real:` section (robot serial, cameras, gripper); load the YAML with "
                "hardware.real_config.load_cell_config"
            )
        return build_real_cell(config, clock=clock, require_calibration=require_calibration)
    raise ValueError(f"unknown cell type {kind!r}; expected one of {CELL_TYPES}")


def build_real_cell(
    config: RealCellConfig, *, clock: Clock | None = None, require_calibration: bool | None = None
) -> Cell:
    """The physical cell of ``config`` (see :func:`build_cell`)."""
    from hardware.flexiv.arm import FlexivArm
    from hardware.flexiv.gripper import FlexivGripper, FlexivGripperConfig
    from hardware.realsense.camera import RealSenseCamera, fixed_mount, flange_mount
    from hardware.robotiq.gripper import RobotiqGripper

    real = config.real
    clock = clock or WallClock()
    model = RobotModel(DEFAULT_URDF, tcp_offset=config.tcp_offset)
    flexiv = FlexivArm(real.robot, clock=clock, fk=model.fk)
    gripper: Gripper
    if isinstance(real.gripper, FlexivGripperConfig):
        gripper = FlexivGripper(flexiv, real.gripper, clock=clock)
    else:
        gripper = RobotiqGripper(real.gripper, clock=clock)
    calibration = _try_read_calibration(real.calibration_file)
    cameras: dict[str, RGBDCamera] = {}
    for cam in real.cameras:
        mount = config.camera(cam.name)
        T_mount_cam = mount.T_mount_cam
        if calibration is not None and cam.name == real.calibration_camera:
            T_mount_cam = calibration.T
        pose = fixed_mount(T_mount_cam) if mount.mount == "fixed" else flange_mount(flexiv, T_mount_cam)
        cameras[cam.name] = RealSenseCamera(cam, T_base_cam=pose, clock=clock)
    cell = Cell(
        config=config,
        arm=flexiv,
        gripper=gripper,
        clock=clock,
        model=model,
        planner=MotionPlanner(model, config.motion),
        cameras=cameras,
    )
    required = real.require_calibration if require_calibration is None else require_calibration
    return safe_cell(cell, calibration_file=real.calibration_file, require_calibration=required)


def safe_cell(
    cell: AnyCell,
    limits: SafetyConfig | None = None,
    *,
    calibration_file: Path | None = None,
    require_calibration: bool = False,
) -> AnyCell:
    """A copy of ``cell`` (of the same type) whose arm is behind the safety layer; devices are shared.

    Args:
        cell: any cell, simulated or real, not yet behind the safety layer.
        limits: the limits to hold the arm to; default: the config's ``real.safety`` section where it has
            one, else :class:`~hardware.safety.SafetyConfig` defaults.
        calibration_file: the hand-eye calibration the cell's perception depends on.
        require_calibration: refuse to move unless ``calibration_file`` holds a valid transform.
    """
    if limits is None:
        limits = cell.config.real.safety if isinstance(cell.config, RealCellConfig) else SafetyConfig()
    arm = SafeArm(
        cell.arm,
        limits,
        model=cell.model,
        table_height=cell.config.table_height,
        calibration_file=calibration_file,
        require_calibration=require_calibration,
    )
    return dataclasses.replace(cell, arm=arm)


def _try_read_calibration(path: Path | None) -> CalibrationRecord | None:
    # An unusable file leaves the nominal mount in place; SafeArm refuses motion where one is required.
    if path is None:
        return None
    try:
        return read_calibration(path)
    except (OSError, ValueError):
        return None


@dataclass(frozen=True)
class Check:
    """One finding of :func:`doctor`: what was checked, how it went, and what to do about it."""

    name: str
    status: Literal["ok", "warn", "fail"]
    detail: str
    fix: str = ""

    @property
    def ok(self) -> bool:
        """Whether the check did not fail (warnings pass)."""
        return self.status != "fail"


def doctor(config: CellConfig, *, clock: Clock | None = None, now: datetime | None = None) -> list[Check]:
    """Check a real cell: SDK versions, connections, FK agreement, camera intrinsics and the calibration.

    Connecting enables the robot (it holds its posture); nothing moves and the gripper is not activated.

    Args:
        config: the cell to check (a plain CellConfig only reports that there is nothing to check).
        clock: the clock the devices wait on (wall time by default).
        now: the time calibration ages are measured at (default: the current UTC time).

    Returns:
        One :class:`Check` per finding; each failed or warned check says what to fix.
    """
    if not isinstance(config, RealCellConfig):
        return [Check("config", "ok", "a simulated cell: no devices to check")]
    clock = clock or WallClock()
    checks = [*_sdk_checks(config), _calibration_check(config, now or datetime.now(timezone.utc))]
    passed = {c.name for c in checks if c.ok}
    if "flexivrdk" in passed:
        checks += _robot_checks(config, clock)
    if "pyrealsense2" in passed:
        checks += [_camera_check(config, cam, clock) for cam in config.real.cameras]
    if config.real.gripper.type == "robotiq" and "pymodbus" in passed:
        checks.append(_robotiq_check(config, clock))
    return checks


def calibration_age_days(path: Path, record: CalibrationRecord, now: datetime) -> float:
    """Days since the calibration was made: its ``date`` field, else the file's modification time."""
    made = record.date or datetime.fromtimestamp(os.path.getmtime(path), tz=timezone.utc)
    return max((now - made).total_seconds() / 86400.0, 0.0)


_INSTALL = "pip install -e '.[real]' on Python 3.10 or 3.12 (flexivrdk has no other wheels)"


def _sdk_checks(config: RealCellConfig) -> list[Check]:
    from hardware.flexiv import flexivrdk_version, flexivrdk_version_problem, load_flexivrdk

    checks = []
    try:
        version = flexivrdk_version(load_flexivrdk())
        problem = flexivrdk_version_problem(version, config.real.robot.rdk_series)
        if problem is None:
            checks.append(Check("flexivrdk", "ok", f"flexivrdk {version}"))
        elif version is None:
            checks.append(Check("flexivrdk", "warn", problem, fix="check `pip show flexivrdk`"))
        else:
            checks.append(
                Check(
                    "flexivrdk",
                    "fail",
                    problem,
                    fix=f"pip install 'flexivrdk=={config.real.robot.rdk_series}.*'",
                )
            )
    except ImportError as err:
        checks.append(Check("flexivrdk", "fail", str(err), fix=_INSTALL))
    modules = ["pyrealsense2"] + (["pymodbus"] if config.real.gripper.type == "robotiq" else [])
    for module in modules:
        try:
            imported = importlib.import_module(module)
            checks.append(
                Check(module, "ok", f"{module} {getattr(imported, '__version__', '(version unknown)')}")
            )
        except ImportError as err:
            checks.append(Check(module, "fail", f"{module} is not importable: {err}", fix=_INSTALL))
    return checks


def _calibration_check(config: RealCellConfig, now: datetime) -> Check:
    real = config.real
    path = real.calibration_file
    camera = real.calibration_camera
    run = f"run `adqn calibrate --backend real` and set real.calibration_file (camera {camera!r})"
    if path is None:
        status: Literal["warn", "fail"] = "fail" if real.require_calibration else "warn"
        return Check("calibration", status, "no calibration file is configured", fix=run)
    try:
        record = read_calibration(path)
    except (OSError, ValueError) as err:
        return Check("calibration", "fail", str(err), fix=run)
    mount = config.camera(real.calibration_camera).mount
    expected = "eye_in_hand" if mount == "flange" else "eye_to_hand"
    if record.mode is not None and record.mode != expected:
        return Check(
            "calibration",
            "fail",
            f"{path} is an {record.mode} calibration but camera {camera!r} is on a {mount} mount",
            fix=run,
        )
    age = calibration_age_days(path, record, now)
    if age > real.max_calibration_age_days:
        return Check(
            "calibration",
            "warn",
            f"{path} is {age:.0f} days old (limit {real.max_calibration_age_days:.0f})",
            fix="recalibrate: " + run,
        )
    return Check("calibration", "ok", f"{path}: a rigid transform, {age:.1f} days old")


def _robot_checks(config: RealCellConfig, clock: Clock) -> list[Check]:
    from hardware.flexiv.arm import FlexivArm
    from hardware.flexiv.gripper import FlexivGripper, FlexivGripperConfig

    robot = config.real.robot
    model = RobotModel(DEFAULT_URDF, tcp_offset=config.tcp_offset)
    arm = FlexivArm(robot, clock=clock, fk=model.fk)
    connected = Check("robot", "ok", f"{robot.serial} connected, enabled and operational")
    fk_fix = (
        "calibrate the arm's kinematics or fix the URDF; check that no tool offset is applied to the flange"
    )
    try:
        arm.connect()
    except KinematicsMismatchError as err:
        return [connected, Check("fk", "fail", str(err), fix=fk_fix)]
    except HardwareError as err:
        fix = "check power, network, serial number and E-stop, and that no other RDK program is connected"
        return [Check("robot", "fail", str(err), fix=fix)]
    checks = [connected]
    try:
        agreement = arm.fk_agreement()
        checks.append(
            Check(
                "fk",
                "ok",
                f"reported flange pose within {agreement.position_error * 1000:.3f} mm and "
                f"{math.degrees(agreement.rotation_error):.3f} deg of the URDF's FK",
            )
        )
        try:
            model.check_joint_limits(agreement.joints)
        except ValueError as err:
            checks.append(Check("joints", "warn", str(err), fix="jog the arm back inside its soft limits"))
        if isinstance(config.real.gripper, FlexivGripperConfig):
            gripper = FlexivGripper(arm, config.real.gripper.model_copy(update={"init_on_connect": False}))
            try:
                gripper.connect()
                checks.append(
                    Check("gripper", "ok", f"controller gripper {config.real.gripper.name!r} enabled")
                )
            except HardwareError as err:
                checks.append(
                    Check("gripper", "fail", str(err), fix="check the gripper name on the controller")
                )
            finally:
                gripper.disconnect()
    finally:
        arm.disconnect()
    return checks


def _camera_check(config: RealCellConfig, cam: RealSenseConfig, clock: Clock) -> Check:
    from hardware.realsense.camera import RealSenseCamera, fixed_mount

    name = f"camera {cam.name}"
    camera = RealSenseCamera(cam, T_base_cam=fixed_mount(np.eye(4)), clock=clock)
    try:
        camera.connect()
        frame = camera.capture()
    except HardwareError as err:
        return Check(name, "fail", str(err), fix="check the USB 3 connection and the serial number")
    finally:
        camera.disconnect()
    intr = frame.intrinsics
    problems = _d435_intrinsics_problems(intr)
    if problems:
        return Check(name, "fail", "; ".join(problems), fix="check the stream mode; recalibrate the camera")
    mount = config.camera(cam.name)
    configured = np.array([mount.fx, mount.fy, mount.cx, mount.cy])
    measured = np.array([intr.fx, intr.fy, intr.cx, intr.cy])
    valid = float(np.mean(np.isfinite(frame.depth) & (frame.depth > 0)))
    detail = f"fx={intr.fx:.1f} fy={intr.fy:.1f} cx={intr.cx:.1f} cy={intr.cy:.1f}, {valid:.0%} valid depth"
    if np.max(np.abs(configured - measured)) > 0.02 * intr.fx:
        fix = f"set fx: {intr.fx:.1f}, fy: {intr.fy:.1f}, cx: {intr.cx:.1f}, cy: {intr.cy:.1f} in the mount"
        return Check(name, "warn", detail + "; the cell config's intrinsics differ from the device", fix=fix)
    if valid < 0.5:
        return Check(name, "warn", detail, fix="clean the lenses; check the working distance (>= 0.28 m)")
    return Check(name, "ok", detail)


def _d435_intrinsics_problems(intr: CameraIntrinsics) -> list[str]:
    """Why colour intrinsics do not look like a D435's (vertical FOV about 42.5 deg, square pixels)."""
    fy_nominal = intr.height / 2 / math.tan(math.radians(42.5 / 2))
    problems = []
    if abs(intr.fy / fy_nominal - 1) > 0.05:
        problems.append(f"fy = {intr.fy:.1f} px is not within 5 % of the D435's {fy_nominal:.1f} px")
    if abs(intr.fx / intr.fy - 1) > 0.02:
        problems.append(f"fx / fy = {intr.fx / intr.fy:.3f}, expected square pixels")
    if (
        abs(intr.cx - intr.width / 2) > 0.05 * intr.width
        or abs(intr.cy - intr.height / 2) > 0.05 * intr.height
    ):
        problems.append(f"principal point ({intr.cx:.1f}, {intr.cy:.1f}) is far from the image centre")
    return problems


def _robotiq_check(config: RealCellConfig, clock: Clock) -> Check:
    from hardware.robotiq.gripper import RobotiqConfig, RobotiqGripper

    assert isinstance(config.real.gripper, RobotiqConfig)
    gripper = RobotiqGripper(config.real.gripper, clock=clock)
    fix = "check the RS-485 adapter, the port name, 115200 8N1 and slave id"
    try:
        status = gripper.probe()
    except HardwareError as err:
        return Check("gripper", "fail", str(err), fix=fix)
    finally:
        gripper.disconnect()
    if status.ready:
        return Check("gripper", "ok", f"2F-85 activated, at position count {status.position}")
    return Check("gripper", "ok", "2F-85 answers; it activates (a full stroke) when the cell connects")
