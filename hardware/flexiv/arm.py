"""The Flexiv Rizon 4 over flexivrdk 1.9.x: connect, stream joint positions, read states, stop on faults.

The SDK is imported when an arm is constructed, never at module import, so the project installs and
tests without it. Trajectories are streamed in the non-real-time joint-position mode at a configurable
rate of at most 100 Hz (the RDK's limit for non-real-time commands); MoveJ is the fallback.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hardware.errors import (
    ConnectionLostError,
    DeviceNotConnectedError,
    EmergencyStopError,
    HardwareError,
    KinematicsMismatchError,
    RobotFaultError,
    SafetyViolation,
)
from hardware.flexiv import (
    euler_zyx_degrees,
    flexiv_pose_to_matrix,
    flexivrdk_version,
    flexivrdk_version_problem,
    load_flexivrdk,
    resample_trajectory,
)
from hardware.flexiv.config import FlexivArmConfig
from hardware.interfaces import Arm, Clock, WallClock
from hardware.transforms import Matrix4, rotation_angle
from hardware.types import JointTrajectory

logger = logging.getLogger(__name__)

FkFunction = Callable[[NDArray[np.float64]], Matrix4]
_POLL_PERIOD = 0.05  # s between state polls while waiting for the controller


@dataclass(frozen=True)
class FkAgreement:
    """How far the robot's reported flange pose is from the model's FK at the reported joints."""

    joints: NDArray[np.float64]
    position_error: float
    rotation_error: float

    def within(self, position_tolerance: float, rotation_tolerance: float) -> bool:
        """Whether both errors are within their tolerances."""
        return self.position_error <= position_tolerance and self.rotation_error <= rotation_tolerance


def _default_fk() -> FkFunction:
    from hardware.kinematics import RobotModel  # pinocchio is heavy: build the model only when needed

    return RobotModel().fk


class FlexivArm(Arm):
    """A Rizon 4 driven through flexivrdk 1.9.x.

    Args:
        config: serial number, command mode, rate and tolerances.
        clock: paces the command stream and the waits (wall time by default).
        fk: T_base_flange of our URDF at joint angles q, for the connect-time agreement check
            (default: ``hardware.kinematics.RobotModel().fk``).

    Raises:
        MissingExtraError: if flexivrdk is not installed.
        ImportError: if the installed flexivrdk cannot drive a Rizon (the message says which to install).
    """

    def __init__(
        self, config: FlexivArmConfig, *, clock: Clock | None = None, fk: FkFunction | None = None
    ) -> None:
        self.config = config
        self.sdk = load_flexivrdk()
        version = flexivrdk_version(self.sdk)
        # An unreadable version is left to `adqn doctor`; a known wrong one can never drive the arm.
        if version is not None and (problem := flexivrdk_version_problem(version, config.rdk_series)):
            raise ImportError(problem)
        self.clock = clock or WallClock()
        self._fk = fk
        self._robot: Any = None
        self._mode: Any = None
        self._ready = False

    # ----- lifecycle -------------------------------------------------------------------------------
    @property
    def dof(self) -> int:
        """Seven joints."""
        return 7

    @property
    def is_connected(self) -> bool:
        """Connected, enabled, operational and not stopped by a fault since."""
        return self._robot is not None and self._ready

    @property
    def robot(self) -> Any:
        """The connected ``flexivrdk.Robot`` (for the RDK gripper and tool APIs that share it)."""
        if self._robot is None:
            raise DeviceNotConnectedError("the Flexiv arm is not connected; call connect() first")
        return self._robot

    def connect(self) -> None:
        """Connect by serial, clear faults, enable, wait until operational and check FK agreement.

        Raises:
            ConnectionLostError: if the robot cannot be reached.
            EmergencyStopError: if the E-stop is engaged.
            RobotFaultError: if a fault cannot be cleared or the robot does not become operational in time.
            KinematicsMismatchError: if the reported flange pose disagrees with our FK beyond tolerance.
        """
        if self.is_connected:
            return
        if self._robot is None:  # after a fault, the same connection is brought up again
            try:
                self._robot = self.sdk.Robot(self.config.serial)
            except Exception as err:
                raise ConnectionLostError(
                    f"cannot connect to the robot {self.config.serial!r}: {err}. Check the serial number, "
                    "the network, and that no other RDK program holds the connection (only one is allowed)"
                ) from err
        self._mode = None
        try:
            self._bring_up()
            agreement = self.fk_agreement()
        except Exception:
            self._safe_stop()
            self._robot = None
            raise
        if not agreement.within(self.config.fk_position_tolerance, self.config.fk_rotation_tolerance):
            self._safe_stop()
            self._robot = None
            raise KinematicsMismatchError(
                f"the robot's flange pose is {agreement.position_error * 1000:.2f} mm and "
                f"{math.degrees(agreement.rotation_error):.3f} deg from our URDF's FK at the reported joints "
                f"(limits {self.config.fk_position_tolerance * 1000:.2f} mm, "
                f"{math.degrees(self.config.fk_rotation_tolerance):.3f} deg): the URDF does not describe "
                "this arm; use its measured kinematics or check the mounted tool settings"
            )
        self._ready = True

    def _bring_up(self) -> None:
        robot = self._robot
        if self._call(robot.fault):
            logger.warning("robot %s reports a fault; clearing it", self.config.serial)
            if not self._call(robot.ClearFault):
                raise RobotFaultError(
                    f"the fault on {self.config.serial} could not be cleared; a critical fault needs the "
                    "controller power-cycled"
                )
        if not self._call(robot.estop_released):
            raise EmergencyStopError(
                f"the E-stop of {self.config.serial} is engaged; release it and reconnect"
            )
        try:
            robot.Enable()
        except Exception as err:
            if not self._call(robot.estop_released):
                raise EmergencyStopError(f"the E-stop of {self.config.serial} is engaged: {err}") from err
            raise RobotFaultError(f"{self.config.serial} refused Enable(): {err}") from err
        deadline = self.clock.now() + self.config.connect_timeout
        while not self._call(robot.operational):
            self._check_health()
            if self.clock.now() >= deadline:
                raise RobotFaultError(
                    f"{self.config.serial} did not become operational within {self.config.connect_timeout} s "
                    "after Enable(); check the E-stop, enabling button and controller state"
                )
            self.clock.sleep(_POLL_PERIOD)

    def disconnect(self) -> None:
        """Stop the arm and drop the connection (idempotent)."""
        if self._robot is not None:
            self._safe_stop()
        self._robot = None
        self._ready = False

    # ----- states ----------------------------------------------------------------------------------
    def joint_positions(self) -> NDArray[np.float64]:
        """Measured joint positions (rad)."""
        return np.asarray(self._states().q, dtype=np.float64)

    def flange_pose(self) -> Matrix4:
        """T_base_flange from the robot's w-first flange pose."""
        return flexiv_pose_to_matrix(self._states().flange_pose)

    def fk_agreement(self) -> FkAgreement:
        """Compare the reported flange pose with our FK at the reported joints."""
        if self._fk is None:
            self._fk = _default_fk()
        states = self._states()
        q = np.asarray(states.q, dtype=np.float64)
        reported = flexiv_pose_to_matrix(states.flange_pose)
        model = np.asarray(self._fk(q), dtype=np.float64)
        return FkAgreement(
            joints=q,
            position_error=float(np.linalg.norm(reported[:3, 3] - model[:3, 3])),
            rotation_error=rotation_angle(reported, model),
        )

    def _states(self) -> Any:
        return self._call(self.robot.states)

    # ----- motion ----------------------------------------------------------------------------------
    def execute(self, trajectory: JointTrajectory) -> None:
        """Stream ``trajectory`` (or MoveJ to its end in primitive mode); blocks until the arm arrives.

        Raises:
            DeviceNotConnectedError: before connect() or after a fault.
            ValueError: if the trajectory has the wrong number of joints.
            SafetyViolation: if it does not start at the measured joints.
            EmergencyStopError, RobotFaultError, ConnectionLostError: the arm is stopped first.
        """
        if not self.is_connected:
            raise DeviceNotConnectedError(
                "the Flexiv arm is not connected (or stopped by a fault); connect() first"
            )
        if trajectory.dof != self.dof:
            raise ValueError(f"trajectory has {trajectory.dof} joints, the Rizon 4 has {self.dof}")
        gap = float(np.max(np.abs(trajectory.start - self.joint_positions())))
        if gap > self.config.start_tolerance:
            raise SafetyViolation(
                f"the trajectory starts {gap:.4f} rad from the measured joints (limit "
                f"{self.config.start_tolerance} rad); plan it from arm.joint_positions()"
            )
        try:
            if self.config.command_mode == "stream":
                self._stream(trajectory)
            else:
                self.move_joints(trajectory.end, timeout=trajectory.duration * 3 + self.config.settle_timeout)
        except HardwareError as err:
            self._safe_stop()
            self._ready = False
            if isinstance(err, ConnectionLostError):
                self._robot = None  # a dead link is not reused; connect() opens a new one
            raise

    def _stream(self, trajectory: JointTrajectory) -> None:
        robot = self.robot
        self._switch_mode(self.sdk.Mode.NRT_JOINT_POSITION)
        samples = resample_trajectory(trajectory, self.config.stream_rate)
        max_vel = list(self.config.max_velocity)
        max_acc = list(self.config.max_acceleration)
        start = self.clock.now()
        for t, q, dq in zip(samples.times, samples.positions, samples.velocities, strict=True):
            self._sleep_until(start + float(t))
            self._check_health()
            self._call(robot.SendJointPosition, q.tolist(), dq.tolist(), max_vel, max_acc)
        self._wait_settled(samples.end)

    def move_joints(self, q: ArrayLike, *, timeout: float = 30.0) -> None:
        """MoveJ primitive to joint angles ``q`` (rad) at ``primitive_speed``; blocks until reached."""
        target = [math.degrees(v) for v in np.asarray(q, dtype=np.float64)]
        speed = round(self.config.primitive_speed * 100)
        self._primitive("MoveJ", {"target": self.sdk.JPos(target), "jntVelScale": speed}, timeout)
        self._wait_settled(np.asarray(q, dtype=np.float64))

    def move_linear(self, T_base_tcp: ArrayLike, *, speed: float = 0.1, timeout: float = 30.0) -> None:
        """MoveL primitive of the controller's configured TCP to ``T_base_tcp`` at ``speed`` m/s.

        This bypasses the joint-trajectory path and its safety checks; check the target first.
        """
        T = np.asarray(T_base_tcp, dtype=np.float64)
        coord = self.sdk.Coord(T[:3, 3].tolist(), euler_zyx_degrees(T), ["WORLD", "WORLD_ORIGIN"])
        self._primitive("MoveL", {"target": coord, "vel": float(speed)}, timeout)

    def _primitive(self, name: str, params: dict[str, Any], timeout: float) -> None:
        if not self.is_connected:
            raise DeviceNotConnectedError("the Flexiv arm is not connected; call connect() first")
        robot = self.robot
        self._switch_mode(self.sdk.Mode.NRT_PRIMITIVE_EXECUTION)
        self._call(robot.ExecutePrimitive, name, params)
        deadline = self.clock.now() + timeout
        while not _truthy(self._call(robot.primitive_states).get("reachedTarget", False)):
            self._check_health()
            if self.clock.now() >= deadline:
                raise HardwareError(f"{name} did not reach its target within {timeout:.1f} s")
            self.clock.sleep(_POLL_PERIOD)

    def stop(self) -> None:
        """Stop motion (the controller decelerates within its limits and goes idle)."""
        self._call(self.robot.Stop)
        self._mode = None

    # ----- helpers ---------------------------------------------------------------------------------
    def _switch_mode(self, mode: Any) -> None:
        if self._mode != mode:
            self._call(self.robot.SwitchMode, mode)
            self._mode = mode

    def _sleep_until(self, deadline: float) -> None:
        wait = deadline - self.clock.now()
        if wait > 0:
            self.clock.sleep(wait)

    def _wait_settled(self, q_end: NDArray[np.float64]) -> None:
        deadline = self.clock.now() + self.config.settle_timeout
        while True:
            self._check_health()
            error = float(np.max(np.abs(self.joint_positions() - q_end)))
            if error <= self.config.settle_tolerance:
                return
            if self.clock.now() >= deadline:
                raise HardwareError(
                    f"the arm stopped {error:.4f} rad from the trajectory end "
                    f"(tolerance {self.config.settle_tolerance} rad after {self.config.settle_timeout} s)"
                )
            self.clock.sleep(1.0 / self.config.stream_rate)

    def _check_health(self) -> None:
        robot = self.robot
        connected = getattr(robot, "connected", None)
        if connected is not None and not self._call(connected):
            raise ConnectionLostError(f"the connection to {self.config.serial} was lost")
        if not self._call(robot.estop_released):
            raise EmergencyStopError(f"the E-stop of {self.config.serial} was pressed")
        if self._call(robot.fault):
            raise RobotFaultError(
                f"{self.config.serial} reported a fault; clear it on the controller and reconnect"
            )

    def _call(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Call the SDK; an exception it raises becomes the project error that explains it."""
        try:
            return fn(*args)
        except HardwareError:
            raise
        except Exception as err:
            raise self._explain(getattr(fn, "__name__", "an RDK call"), err) from err

    def _explain(self, name: str, err: Exception) -> HardwareError:
        what = f"{name} on {self.config.serial} failed: {err}"
        try:  # the controller's own flags say whether it was the E-stop or a fault
            if not self._robot.estop_released():
                return EmergencyStopError(f"{what} (the E-stop is engaged)")
            if self._robot.fault():
                return RobotFaultError(f"{what} (the robot reports a fault)")
        except Exception:  # the flags cannot be read either: the link is gone
            pass
        return ConnectionLostError(what)

    def _safe_stop(self) -> None:
        try:
            if self._robot is not None:
                self._robot.Stop()
        except Exception as err:  # the link may be gone; the controller stops on its own watchdog
            logger.error("Stop() on %s failed: %s", self.config.serial, err)
        self._mode = None


def _truthy(value: Any) -> bool:
    # Older RDK releases report primitive states as one-element lists.
    if isinstance(value, list | tuple):
        return bool(value) and bool(value[0])
    return bool(value)
