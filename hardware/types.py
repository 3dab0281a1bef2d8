"""Typed data that crosses module boundaries: camera intrinsics, RGB-D frames, joint trajectories."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hardware.transforms import rigidity_error


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of an undistorted image (OpenCV convention, pixels)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width} x {self.height}")
        values = (self.fx, self.fy, self.cx, self.cy)
        if not all(np.isfinite(values)) or self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"focal lengths must be finite and positive, got fx={self.fx}, fy={self.fy}")

    @property
    def matrix(self) -> NDArray[np.float64]:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass
class RGBDFrame:
    """One aligned colour + depth capture.

    Attributes:
        color: H x W x 3 uint8 RGB.
        depth: H x W float32 metres along the optical axis; 0 or NaN marks an invalid pixel.
        intrinsics: intrinsics of both images (depth is aligned to colour).
        T_base_cam: 4x4 pose of the camera optical frame in the robot base frame at capture time.
        stamp: capture time in seconds on the cell's clock (simulated or wall).
        camera: name of the camera that took it.
    """

    color: NDArray[np.uint8]
    depth: NDArray[np.float32]
    intrinsics: CameraIntrinsics
    T_base_cam: NDArray[np.float64]
    stamp: float = 0.0
    camera: str = "camera"

    def __post_init__(self) -> None:
        h, w = self.intrinsics.height, self.intrinsics.width
        if self.color.shape != (h, w, 3) or self.color.dtype != np.uint8:
            raise ValueError(
                f"colour must be {h} x {w} x 3 uint8 to match the intrinsics, "
                f"got {self.color.shape} {self.color.dtype}"
            )
        if self.depth.shape != (h, w):
            raise ValueError(f"depth must be {h} x {w} to match the intrinsics, got {self.depth.shape}")
        self.depth = np.asarray(self.depth, dtype=np.float32)
        self.T_base_cam = np.asarray(self.T_base_cam, dtype=np.float64)
        problem = rigidity_error(self.T_base_cam)
        if problem is not None:
            raise ValueError(f"T_base_cam is not a rigid transform: {problem}")


@dataclass
class JointTrajectory:
    """A time-parametrised joint path sampled densely (positions in rad, velocities in rad/s).

    Attributes:
        times: N sample times in seconds, starting at 0, strictly increasing.
        positions: N x dof joint positions.
        velocities: N x dof joint velocities.
        accelerations: N x dof joint accelerations (may be empty for recorded paths).
    """

    times: NDArray[np.float64]
    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    accelerations: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))

    def __post_init__(self) -> None:
        self.times = np.asarray(self.times, dtype=np.float64)
        self.positions = np.asarray(self.positions, dtype=np.float64)
        self.velocities = np.asarray(self.velocities, dtype=np.float64)
        self.accelerations = np.asarray(self.accelerations, dtype=np.float64)
        n = len(self.times)
        if n == 0:
            raise ValueError("a trajectory needs at least one sample")
        if self.positions.shape[0] != n or self.velocities.shape != self.positions.shape:
            raise ValueError(
                f"times ({n}), positions {self.positions.shape} and velocities "
                f"{self.velocities.shape} disagree"
            )
        if n > 1 and not np.all(np.diff(self.times) > 0):
            raise ValueError("trajectory times must be strictly increasing")

    @property
    def duration(self) -> float:
        """Length of the trajectory in seconds."""
        return float(self.times[-1] - self.times[0])

    @property
    def dof(self) -> int:
        """Number of joints."""
        return int(self.positions.shape[1])

    @property
    def start(self) -> NDArray[np.float64]:
        """First joint position."""
        return self.positions[0]

    @property
    def end(self) -> NDArray[np.float64]:
        """Last joint position."""
        return self.positions[-1]

    def then(self, other: JointTrajectory) -> JointTrajectory:
        """This trajectory followed by ``other`` (which must start where this one ends)."""
        if not np.allclose(self.end, other.start, atol=1e-6):
            raise ValueError("the second trajectory does not start where the first ends")
        offset = self.times[-1] - other.times[0]
        acc = (
            np.vstack([self.accelerations, other.accelerations[1:]])
            if self.accelerations.size and other.accelerations.size
            else np.zeros((0, 0))
        )
        return JointTrajectory(
            times=np.concatenate([self.times, other.times[1:] + offset]),
            positions=np.vstack([self.positions, other.positions[1:]]),
            velocities=np.vstack([self.velocities, other.velocities[1:]]),
            accelerations=acc,
        )


@dataclass(frozen=True)
class GripperState:
    """What a gripper reports: opening width (m) and whether it stalled on an object."""

    width: float
    object_detected: bool
    is_moving: bool = False
