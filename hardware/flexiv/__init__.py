"""Real Rizon 4 backend over flexivrdk 1.9.x, and the helpers at the SDK boundary.

flexivrdk is an optional extra (``pip install -e '.[real]'``; wheels only for CPython 3.10 and 3.12)
imported when a backend is constructed, never when this package is imported. Import the backends from
their modules: ``hardware.flexiv.arm.FlexivArm``, ``hardware.flexiv.gripper.FlexivGripper``.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import math
from types import ModuleType

import numpy as np
from numpy.typing import ArrayLike

from hardware.errors import HardwareError, MissingExtraError
from hardware.transforms import Matrix4, matrix_to_quat, pose_to_matrix
from hardware.types import JointTrajectory


def load_flexivrdk() -> ModuleType:
    """Import flexivrdk, or raise MissingExtraError naming the ``real`` extra."""
    try:
        return importlib.import_module("flexivrdk")
    except ImportError as err:
        raise MissingExtraError("flexivrdk") from err


def flexivrdk_version(sdk: ModuleType) -> str | None:
    """The installed flexivrdk version, from the module or the package metadata (None if unknown)."""
    version = getattr(sdk, "__version__", None)
    if isinstance(version, str):
        return version
    try:
        return importlib.metadata.version("flexivrdk")
    except importlib.metadata.PackageNotFoundError:
        return None


def flexivrdk_version_problem(version: str | None, series: str = "1.9") -> str | None:
    """Why ``version`` cannot drive a Rizon on the configured RDK ``series``, or None if it can."""
    if version is None:
        return f"the flexivrdk version could not be read; install flexivrdk {series}.x (the `real` extra)"
    if version.split(".")[0] not in ("0", "1"):
        return (
            f"flexivrdk {version} is the 2.x line, which drives only Flexiv's Enlight series with another "
            f"API and cannot drive a Rizon; install flexivrdk>={series},<{_next_minor(series)}"
        )
    if version != series and not version.startswith(series + "."):
        return (
            f"flexivrdk {version} does not match the configured RDK series {series}.x; the RDK must match "
            "the robot software (v3.10 -> 1.8.x, v3.11 -> 1.9.x): install the matching release"
        )
    return None


def _next_minor(series: str) -> str:
    major, _, minor = series.partition(".")
    return f"{major}.{int(minor or 0) + 1}"


def flexiv_pose_to_matrix(pose: ArrayLike) -> Matrix4:
    """T from Flexiv's [x, y, z, qw, qx, qy, qz] (w first) pose list."""
    values = np.asarray(pose, dtype=np.float64).reshape(-1)
    if values.shape != (7,):
        raise HardwareError(f"expected a 7-element Flexiv pose [x, y, z, qw, qx, qy, qz], got {values.shape}")
    qw, qx, qy, qz = values[3:]
    return pose_to_matrix(values[:3], [qx, qy, qz, qw])


def matrix_to_flexiv_pose(T: ArrayLike) -> list[float]:
    """Flexiv's [x, y, z, qw, qx, qy, qz] (w first) pose list of a 4x4 transform."""
    M = np.asarray(T, dtype=np.float64)
    qx, qy, qz, qw = matrix_to_quat(M[:3, :3])
    return [float(v) for v in (*M[:3, 3], qw, qx, qy, qz)]


def euler_zyx_degrees(rotation: ArrayLike) -> list[float]:
    """[rx, ry, rz] in degrees with R = Rz(rz) Ry(ry) Rx(rx): the orientation of a Flexiv ``Coord``."""
    R = np.asarray(rotation, dtype=np.float64)[:3, :3]
    ry = math.asin(float(np.clip(-R[2, 0], -1.0, 1.0)))
    if abs(R[2, 0]) < 1.0 - 1e-9:
        rx, rz = math.atan2(R[2, 1], R[2, 2]), math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: rx and rz share one axis, put it all on rz
        rx, rz = 0.0, math.atan2(-R[0, 1], R[1, 1])
    return [math.degrees(rx), math.degrees(ry), math.degrees(rz)]


def resample_trajectory(trajectory: JointTrajectory, rate: float) -> JointTrajectory:
    """The trajectory sampled every 1/rate s from its start (its exact end is always the last sample).

    Positions and velocities are interpolated linearly between the planner's (denser) samples.
    """
    if not rate > 0:
        raise ValueError(f"the command rate must be positive, got {rate} Hz")
    t = trajectory.times - trajectory.times[0]
    duration = float(t[-1])
    count = math.floor(duration * rate + 1e-9)
    times = np.arange(count + 1) / rate
    if duration - times[-1] > 1e-9:
        times = np.append(times, duration)
    positions = np.column_stack(
        [np.interp(times, t, trajectory.positions[:, j]) for j in range(trajectory.dof)]
    )
    velocities = np.column_stack(
        [np.interp(times, t, trajectory.velocities[:, j]) for j in range(trajectory.dof)]
    )
    return JointTrajectory(times=times, positions=positions, velocities=velocities)
