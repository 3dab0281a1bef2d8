"""The safety layer: an Arm decorator that refuses unsafe trajectories before they reach any backend.

:class:`SafeArm` wraps any :class:`~hardware.interfaces.Arm` (simulated or real) and checks every
trajectory in full before forwarding it: a valid calibration file where one is required, the start at
the measured joints, the joint speeds against a speed scale, the soft joint limits, and the flange and
TCP inside a box in the base frame and never below the table plus a margin. A refusal raises
:class:`~hardware.errors.SafetyViolation` and nothing is sent to the device.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import Field, field_validator, model_validator

from hardware.calibration_file import read_calibration
from hardware.config import RIZON4_MAX_VELOCITY, StrictModel
from hardware.errors import SafetyViolation
from hardware.interfaces import Arm, ArmWrapper
from hardware.transforms import Matrix4
from hardware.types import JointTrajectory

_TOLERANCE = 0.01  # relative slack on the speed check, the same the motion planner allows


class KinematicModel(Protocol):
    """What the safety layer needs of the robot model (``hardware.kinematics.RobotModel`` fits)."""

    @property
    def lower(self) -> NDArray[np.float64]: ...

    @property
    def upper(self) -> NDArray[np.float64]: ...

    def fk(self, q: ArrayLike) -> Matrix4: ...

    def fk_tcp(self, q: ArrayLike) -> Matrix4: ...


class SafetyBox(StrictModel):
    """Axis-aligned box in the base frame that the flange and TCP must stay inside (metres).

    The default holds the workspace, the bin, the home, observation and rest postures and the arcs
    between them, and keeps the wrist clear of the robot's own base.
    """

    x_min: float = 0.10
    x_max: float = 0.95
    y_min: float = -0.75
    y_max: float = 0.70
    z_min: float = -0.05
    z_max: float = 1.00

    @model_validator(mode="after")
    def _ordered(self) -> SafetyBox:
        for axis in "xyz":
            lo, hi = getattr(self, f"{axis}_min"), getattr(self, f"{axis}_max")
            if not lo < hi:
                raise ValueError(f"safety box {axis}_min ({lo}) must be below {axis}_max ({hi})")
        return self

    def outside(self, point: NDArray[np.float64]) -> str | None:
        """Which bound ``point`` violates, or None if it is inside."""
        for i, axis in enumerate("xyz"):
            lo, hi = getattr(self, f"{axis}_min"), getattr(self, f"{axis}_max")
            if not lo <= point[i] <= hi:
                return f"{axis} = {point[i]:.3f} m is outside [{lo}, {hi}] m"
        return None


class SafetyConfig(StrictModel):
    """Limits every backend's arm is held to."""

    box: SafetyBox = SafetyBox()
    table_margin: float = Field(default=0.005, ge=0.0, description="m kept above the table top")
    velocity_scale: float = Field(default=1.0, gt=0.0, le=1.0, description="fraction of max_velocity allowed")
    max_velocity: tuple[float, ...] = RIZON4_MAX_VELOCITY
    joint_margin: float = Field(default=0.0, ge=0.0, description="rad kept inside the soft joint limits")
    start_tolerance: float = Field(default=0.05, gt=0.0, description="rad a trajectory may start off the arm")
    check_step: float = Field(default=0.02, gt=0.0, description="largest joint step (rad) between checks")

    @field_validator("max_velocity")
    @classmethod
    def _seven(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if len(v) != 7 or any(not (math.isfinite(x) and x > 0) for x in v):
            raise ValueError(f"expected 7 positive joint-velocity limits (rad/s), got {v}")
        return v


class SafeArm(ArmWrapper):
    """An Arm that checks each trajectory against the safety limits before the wrapped arm sees it.

    Args:
        arm: the arm to protect (any backend).
        config: the limits.
        model: kinematics for the soft limits and the flange/TCP poses (``RobotModel`` of the cell).
        table_height: z of the table top in the base frame, m.
        calibration_file: the hand-eye calibration the cell's perception depends on.
        require_calibration: refuse to move unless ``calibration_file`` holds a valid transform.
    """

    def __init__(
        self,
        arm: Arm,
        config: SafetyConfig,
        *,
        model: KinematicModel,
        table_height: float = 0.0,
        calibration_file: Path | None = None,
        require_calibration: bool = False,
    ) -> None:
        super().__init__(arm)
        self.config = config
        self.model = model
        self.table_height = table_height
        self.calibration_file = calibration_file
        self.require_calibration = require_calibration

    def stop(self) -> None:
        """Stop the wrapped arm (never refused)."""
        self.inner.stop()

    def execute(self, trajectory: JointTrajectory) -> None:
        """Check ``trajectory`` in full, then run it on the wrapped arm.

        Raises:
            SafetyViolation: naming the first violated limit; nothing was sent to the arm.
            ValueError: if the trajectory has the wrong number of joints.
        """
        self.check_calibration()
        if trajectory.dof != self.dof:
            raise ValueError(f"trajectory has {trajectory.dof} joints, the arm has {self.dof}")
        gap = float(np.max(np.abs(trajectory.start - self.inner.joint_positions())))
        if gap > self.config.start_tolerance:
            raise SafetyViolation(
                f"the trajectory starts {gap:.3f} rad from the measured joints (limit "
                f"{self.config.start_tolerance} rad); plan it from the arm's current joints"
            )
        self.check_trajectory(trajectory)
        self.inner.execute(trajectory)

    def check_calibration(self) -> None:
        """Refuse motion without a valid calibration file where one is required.

        Raises:
            SafetyViolation: saying what is wrong with the file and how to fix it.
        """
        if not self.require_calibration:
            return
        if self.calibration_file is None:
            raise SafetyViolation(
                "refusing to move: this cell requires a calibration file and none is configured; run "
                "`adqn calibrate` and set its path, or set require_calibration: false"
            )
        try:
            read_calibration(self.calibration_file)
        except (OSError, ValueError) as err:
            raise SafetyViolation(f"refusing to move without a valid calibration: {err}") from err

    def check_trajectory(self, trajectory: JointTrajectory) -> None:
        """Check speeds, joint limits and the Cartesian envelope of every sample (and between samples).

        Raises:
            SafetyViolation: naming the sample time and the violated limit.
        """
        self._check_speed(trajectory)
        for t, q in self._dense_samples(trajectory):
            self.check_joints(q, when=f"at t = {t:.3f} s")

    def check_joints(self, q: ArrayLike, *, when: str = "") -> None:
        """Check one joint configuration against the soft limits and the Cartesian envelope.

        Raises:
            SafetyViolation: naming the joint or frame and the violated limit.
        """
        qv = np.asarray(q, dtype=np.float64)
        lower = self.model.lower + self.config.joint_margin
        upper = self.model.upper - self.config.joint_margin
        prefix = f"{when}: " if when else ""
        if not np.isfinite(qv).all():
            raise SafetyViolation(f"{prefix}joint angles are not finite: {qv.tolist()}")
        for j in range(len(qv)):
            if not lower[j] <= qv[j] <= upper[j]:
                raise SafetyViolation(
                    f"{prefix}joint{j + 1} = {math.degrees(qv[j]):.2f} deg leaves its soft range "
                    f"[{math.degrees(lower[j]):.2f}, {math.degrees(upper[j]):.2f}] deg"
                )
        floor = self.table_height + self.config.table_margin
        for frame, T in (("TCP", self.model.fk_tcp(qv)), ("flange", self.model.fk(qv))):
            point = np.asarray(T, dtype=np.float64)[:3, 3]
            if point[2] < floor:
                raise SafetyViolation(
                    f"{prefix}the {frame} would be at z = {point[2]:.4f} m, below the table plus its margin "
                    f"({floor:.4f} m)"
                )
            problem = self.config.box.outside(point)
            if problem is not None:
                raise SafetyViolation(f"{prefix}the {frame} would leave the safety box: {problem}")

    def _check_speed(self, trajectory: JointTrajectory) -> None:
        limit = np.asarray(self.config.max_velocity) * self.config.velocity_scale * (1 + _TOLERANCE)
        speeds = np.abs(trajectory.velocities)
        if len(trajectory.times) > 1:  # the positions must agree with the declared velocities
            steps = np.abs(np.diff(trajectory.positions, axis=0)) / np.diff(trajectory.times)[:, None]
            speeds = np.vstack([speeds, steps])
        ratio = speeds / limit
        if ratio.max(initial=0.0) > 1.0:
            _, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
            raise SafetyViolation(
                f"joint{j + 1} would move at {speeds.max(axis=0)[j]:.3f} rad/s, above the allowed "
                f"{limit[j] / (1 + _TOLERANCE):.3f} rad/s (speed scale {self.config.velocity_scale})"
            )

    def _dense_samples(self, trajectory: JointTrajectory) -> list[tuple[float, NDArray[np.float64]]]:
        """Every sample, plus interpolated ones so no two checked configurations are a step apart."""
        samples = [(float(trajectory.times[0]), trajectory.positions[0])]
        for i in range(1, len(trajectory.times)):
            q0, q1 = trajectory.positions[i - 1], trajectory.positions[i]
            t0, t1 = float(trajectory.times[i - 1]), float(trajectory.times[i])
            n = max(1, math.ceil(float(np.max(np.abs(q1 - q0))) / self.config.check_step))
            for k in range(1, n + 1):
                s = k / n
                samples.append((t0 + s * (t1 - t0), q0 + s * (q1 - q0)))
        return samples
