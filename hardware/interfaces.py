"""Hardware roles as abstract bases: every backend (PyBullet, real devices) implements these.

Lifecycle is the same for every device: ``connect()``, ``is_connected``, ``disconnect()``, and use as a
context manager. Motion commands block until done and return; timing is read from trajectories and
from the cell clock, never guessed.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from types import TracebackType
from typing import Self

import numpy as np
from numpy.typing import NDArray

from hardware.types import CameraIntrinsics, GripperState, JointTrajectory, RGBDFrame


class Device(ABC):
    """Connect/disconnect lifecycle shared by all hardware roles."""

    @abstractmethod
    def connect(self) -> None:
        """Open the connection and bring the device to a ready state."""

    @abstractmethod
    def disconnect(self) -> None:
        """Stop the device safely and close the connection (idempotent)."""

    @property
    @abstractmethod
    def is_connected(self) -> bool:
        """Whether the device is connected and ready."""

    def __enter__(self) -> Self:
        self.connect()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.disconnect()


class Arm(Device):
    """A joint-position-controlled arm (7 DoF for the Rizon 4)."""

    @property
    @abstractmethod
    def dof(self) -> int:
        """Number of joints."""

    @abstractmethod
    def joint_positions(self) -> NDArray[np.float64]:
        """Measured joint positions (rad)."""

    @abstractmethod
    def flange_pose(self) -> NDArray[np.float64]:
        """Measured pose of the flange in the base frame, T_base_flange (4x4)."""

    @abstractmethod
    def execute(self, trajectory: JointTrajectory) -> None:
        """Run a trajectory to its end; blocks. Raises HardwareError on a fault."""

    @abstractmethod
    def stop(self) -> None:
        """Stop motion as fast as the limits allow."""


class Gripper(Device):
    """A parallel-jaw gripper. Widths in metres, speeds in m/s, forces in N."""

    @property
    @abstractmethod
    def max_width(self) -> float:
        """Full opening (0.085 m for the 2F-85)."""

    @abstractmethod
    def move(self, width: float, *, speed: float | None = None, force: float | None = None) -> float:
        """Move the jaws to ``width``; blocks. Returns the time the motion took (s)."""

    @abstractmethod
    def grasp(self, *, speed: float | None = None, force: float | None = None) -> float:
        """Close until the jaws stall on an object or close fully; blocks. Returns the time taken (s)."""

    @abstractmethod
    def state(self) -> GripperState:
        """Current width and object-detected flag."""

    def open(self, *, speed: float | None = None) -> float:
        """Open fully. Returns the time taken (s)."""
        return self.move(self.max_width, speed=speed)


class RGBDCamera(Device):
    """An RGB-D camera whose depth is aligned to its colour image."""

    @property
    @abstractmethod
    def name(self) -> str:
        """Camera name in the cell configuration."""

    @property
    @abstractmethod
    def intrinsics(self) -> CameraIntrinsics:
        """Intrinsics of the aligned images."""

    @abstractmethod
    def capture(self) -> RGBDFrame:
        """Take one aligned frame; ``T_base_cam`` is filled from the mount (fixed or on the flange)."""


class Clock(ABC):
    """Time source of a cell: simulated seconds in simulation, monotonic wall time on a real cell."""

    @abstractmethod
    def now(self) -> float:
        """Current time in seconds."""

    @abstractmethod
    def sleep(self, seconds: float) -> None:
        """Let ``seconds`` pass (steps physics in simulation)."""


class WallClock(Clock):
    """Monotonic wall time: the clock of a real cell."""

    def now(self) -> float:
        """Seconds on the monotonic clock."""
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        """Block for ``seconds`` (non-positive values return at once)."""
        if seconds > 0:
            time.sleep(seconds)


class DeviceWrapper(Device):
    """A device that forwards its lifecycle to ``inner``: the base of the role wrappers below."""

    def __init__(self, inner: Device) -> None:
        self.inner = inner

    @property
    def is_connected(self) -> bool:
        """Whether the wrapped device is connected."""
        return self.inner.is_connected

    def connect(self) -> None:
        """Connect the wrapped device."""
        self.inner.connect()

    def disconnect(self) -> None:
        """Disconnect the wrapped device."""
        self.inner.disconnect()


class ArmWrapper(DeviceWrapper, Arm):
    """An Arm that forwards every call to ``inner``: the base of arm decorators (safety, recording).

    Subclasses override what they add to (usually ``execute``); everything else reaches the device as is.
    """

    def __init__(self, arm: Arm) -> None:
        super().__init__(arm)
        self.inner: Arm = arm

    @property
    def dof(self) -> int:
        """Joints of the wrapped arm."""
        return self.inner.dof

    def joint_positions(self) -> NDArray[np.float64]:
        """Measured joint positions of the wrapped arm (rad)."""
        return self.inner.joint_positions()

    def flange_pose(self) -> NDArray[np.float64]:
        """Measured T_base_flange of the wrapped arm."""
        return self.inner.flange_pose()

    def execute(self, trajectory: JointTrajectory) -> None:
        """Run the trajectory on the wrapped arm."""
        self.inner.execute(trajectory)

    def stop(self) -> None:
        """Stop the wrapped arm."""
        self.inner.stop()


class GripperWrapper(DeviceWrapper, Gripper):
    """A Gripper that forwards every call to ``inner``: the base of gripper decorators."""

    def __init__(self, gripper: Gripper) -> None:
        super().__init__(gripper)
        self.inner: Gripper = gripper

    @property
    def max_width(self) -> float:
        """Full opening of the wrapped gripper."""
        return self.inner.max_width

    def move(self, width: float, *, speed: float | None = None, force: float | None = None) -> float:
        """Move the wrapped gripper's jaws."""
        return self.inner.move(width, speed=speed, force=force)

    def grasp(self, *, speed: float | None = None, force: float | None = None) -> float:
        """Close the wrapped gripper."""
        return self.inner.grasp(speed=speed, force=force)

    def state(self) -> GripperState:
        """State of the wrapped gripper."""
        return self.inner.state()

    def open(self, *, speed: float | None = None) -> float:
        """Open the wrapped gripper."""
        return self.inner.open(speed=speed)


class CameraWrapper(DeviceWrapper, RGBDCamera):
    """An RGBDCamera that forwards every call to ``inner``: the base of camera decorators (a fault
    injected in a test, a recording tap)."""

    def __init__(self, camera: RGBDCamera) -> None:
        super().__init__(camera)
        self.inner: RGBDCamera = camera

    @property
    def name(self) -> str:
        """Name of the wrapped camera."""
        return self.inner.name

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Intrinsics of the wrapped camera."""
        return self.inner.intrinsics

    def capture(self) -> RGBDFrame:
        """A frame of the wrapped camera."""
        return self.inner.capture()
