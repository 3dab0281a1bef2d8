"""Cell configuration: one typed object built from YAML (plus CLI overrides) and passed down.

Components never read argv or the environment. Defaults describe the simulated cell of the paper on a
Rizon 4: table top at z = 0, VPG's 0.448 m square workspace in front of the robot, two fixed D435s
(overhead and at 45 deg) and one on the flange.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import numpy as np
import yaml
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from hardware.transforms import Matrix4, pose_to_matrix

DEG = math.pi / 180.0

# Rizon 4 joint-velocity limits (rad/s): 120, 120, 140, 140, 280, 280, 280 deg/s.
RIZON4_MAX_VELOCITY = (2.0944, 2.0944, 2.4435, 2.4435, 4.8869, 4.8869, 4.8869)


class StrictModel(BaseModel):
    """Base for config objects: unknown keys are errors, so a typo never passes silently."""

    model_config = ConfigDict(extra="forbid", frozen=True)


class Workspace(StrictModel):
    """Box in the base frame where objects are picked (metres), turned by ``yaw`` about its centre.

    ``yaw`` (rad, about base +z) lays the heightmap's grid square over a bin or table that is not aligned
    with the base axes: the bounds are the footprint before the turn. The grasp server turns its grid by
    it; the simulator's scenes use the unturned box.
    """

    x_min: float = 0.36
    x_max: float = 0.808
    y_min: float = -0.224
    y_max: float = 0.224
    z_min: float = 0.0
    z_max: float = 0.30
    yaw: float = Field(
        0.0, ge=-math.pi, le=math.pi, description="turn of the footprint about its centre, rad"
    )

    @model_validator(mode="after")
    def _ordered(self) -> Workspace:
        for axis in "xyz":
            lo, hi = getattr(self, f"{axis}_min"), getattr(self, f"{axis}_max")
            if not lo < hi:
                raise ValueError(f"workspace {axis}_min ({lo}) must be below {axis}_max ({hi})")
        return self

    @property
    def center(self) -> NDArray[np.float64]:
        """Centre of the box's footprint at table height."""
        return np.array([(self.x_min + self.x_max) / 2, (self.y_min + self.y_max) / 2, self.z_min])

    def contains(self, point: NDArray[np.float64], margin: float = 0.0) -> bool:
        """Whether an (x, y) or (x, y, z) point lies inside the footprint shrunk by ``margin``."""
        x, y = float(point[0]), float(point[1])
        if self.yaw:  # into the unturned footprint, about its centre
            centre_x, centre_y = float(self.center[0]), float(self.center[1])
            c, s = math.cos(self.yaw), math.sin(self.yaw)
            dx, dy = x - centre_x, y - centre_y
            x, y = centre_x + c * dx + s * dy, centre_y - s * dx + c * dy
        return (
            self.x_min + margin <= x <= self.x_max - margin
            and self.y_min + margin <= y <= self.y_max - margin
        )


class CameraMount(StrictModel):
    """A camera's intrinsics, where it is mounted and its depth-noise parameters.

    ``position``/``quat_xyzw`` give T_base_cam for a fixed camera and T_flange_cam for a flange camera
    (optical frame: x right, y down, z forward).
    """

    name: str
    mount: Literal["fixed", "flange"] = "fixed"
    position: tuple[float, float, float]
    quat_xyzw: tuple[float, float, float, float]
    width: int = 640
    height: int = 480
    fx: float = 610.0
    fy: float = 609.0
    cx: float = 318.0
    cy: float = 243.0
    depth_focal_px: float = 427.3
    baseline: float = 0.05
    subpixel: float = 0.08
    depth_quantum: float = 0.001
    min_depth: float = 0.18
    max_depth: float = 3.0
    noise: bool = True

    @property
    def T_mount_cam(self) -> Matrix4:
        """T_base_cam (fixed mount) or T_flange_cam (flange mount)."""
        return pose_to_matrix(self.position, self.quat_xyzw)


def look_at_quat(eye: tuple[float, float, float], target: tuple[float, float, float]) -> tuple[float, ...]:
    """Quaternion xyzw of an optical frame at ``eye`` whose z axis looks at ``target``."""
    from hardware.transforms import matrix_to_quat

    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    down = np.array([0.0, 0.0, -1.0])
    x = np.cross(z, down) if abs(z @ down) < 0.999 else np.array([0.0, -1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return tuple(float(v) for v in matrix_to_quat(np.column_stack([x, y, z])))


def _default_cameras() -> list[CameraMount]:
    target = (0.584, 0.0, 0.0)
    overhead_eye = (0.584, 0.0, 0.75)
    oblique_eye = (0.584 + 0.0, -0.55, 0.55)  # 45 deg elevation, looking along +y
    return [
        CameraMount(
            name="overhead",
            position=overhead_eye,
            quat_xyzw=look_at_quat(overhead_eye, (0.584, 0.0001, 0.0)),  # type: ignore[arg-type]
        ),
        CameraMount(
            name="oblique",
            position=oblique_eye,
            quat_xyzw=look_at_quat(oblique_eye, target),  # type: ignore[arg-type]
        ),
        CameraMount(
            name="wrist",
            mount="flange",
            # On the flange, 6 cm off its axis and 4 cm up, looking along the flange z (down at home).
            position=(0.06, 0.0, 0.04),
            quat_xyzw=(0.0, 0.0, 0.7071067811865476, 0.7071067811865476),
        ),
    ]


class MotionLimits(StrictModel):
    """Joint limits used by the trajectory generator.

    The Rizon 4's acceleration and jerk limits are not published; these defaults are conservative
    choices, scaled per joint from the velocity limits.
    """

    max_velocity: tuple[float, ...] = RIZON4_MAX_VELOCITY
    velocity_scale: float = Field(1.0, gt=0.0, le=1.0)
    max_acceleration: tuple[float, ...] = (6.0, 6.0, 7.0, 7.0, 14.0, 14.0, 14.0)
    max_jerk: tuple[float, ...] = (60.0, 60.0, 70.0, 70.0, 140.0, 140.0, 140.0)
    cartesian_speed: float = Field(0.5, gt=0.0, description="TCP speed cap on straight-line moves, m/s")
    sample_period: float = Field(1.0 / 240.0, gt=0.0, description="trajectory sample period, s")

    @field_validator("max_velocity", "max_acceleration", "max_jerk")
    @classmethod
    def _positive(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if len(v) != 7 or any(x <= 0 or not math.isfinite(x) for x in v):
            raise ValueError(f"expected 7 positive finite limits, got {v}")
        return v


class GripperConfig(StrictModel):
    """2F-85-class gripper parameters."""

    max_width: float = 0.085
    speed: float = Field(0.15, gt=0.0, le=0.15, description="closing/opening speed, m/s")
    force: float = Field(60.0, ge=20.0, le=235.0, description="grip force, N")
    min_held_width: float = Field(0.004, description="below this the jaws closed on nothing")
    finger_thickness: float = Field(0.010, gt=0.0, description="a finger pad along the closing axis, m")
    finger_width: float = Field(0.022, gt=0.0, description="a finger pad across the closing axis, m")


class CellConfig(StrictModel):
    """Everything that describes one cell (simulated or real)."""

    workspace: Workspace = Workspace()
    table_height: float = 0.0
    tcp_offset: float = Field(0.20, gt=0.0, description="flange to TCP along the flange z axis, m")
    home_joints: tuple[float, ...] = tuple(v * DEG for v in (0, -40, 0, 90, 0, 40, 0))
    # The wrist camera 0.62 m above the workspace centre, looking straight down: the whole 0.448 m square
    # fits its 69 x 42 deg colour field of view.
    observation_joints: tuple[float, ...] = tuple(v * DEG for v in (7.7, -18.0, 3.1, 71.9, -1.0, -0.1, 10.7))
    # Parked beside the workspace (joint1 turned -60 deg: flange near (0.25, -0.65, 0.33)), out of the fixed
    # cameras' view of it, inside the safety layer's default box.
    rest_joints: tuple[float, ...] = tuple(v * DEG for v in (-60, -40, 0, 90, 0, 40, 0))
    bin_position: tuple[float, float, float] = (0.30, 0.45, 0.0)
    bin_size: tuple[float, float, float] = (0.24, 0.24, 0.08)
    approach_height: float = Field(0.15, gt=0.0, description="pre-grasp height above the grasp point, m")
    lift_height: float = Field(0.20, gt=0.0)
    push_length: float = Field(0.10, gt=0.0)
    cameras: list[CameraMount] = Field(default_factory=_default_cameras)
    motion: MotionLimits = MotionLimits()
    gripper: GripperConfig = GripperConfig()

    @field_validator("home_joints", "observation_joints", "rest_joints")
    @classmethod
    def _seven(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if len(v) != 7:
            raise ValueError(f"expected 7 joint angles (rad), got {len(v)}")
        return v

    def camera(self, name: str) -> CameraMount:
        """The camera mount called ``name``."""
        for cam in self.cameras:
            if cam.name == name:
                return cam
        raise KeyError(f"no camera named {name!r}; configured: {[c.name for c in self.cameras]}")

    @classmethod
    def from_yaml(cls, path: str | Path) -> CellConfig:
        """Load a cell config from YAML.

        Raises:
            FileNotFoundError: if the file does not exist.
            ValueError: if it is not valid YAML or a field is wrong (the message names the field).
        """
        text = Path(path).read_text()
        try:
            data = yaml.safe_load(text) or {}
        except yaml.YAMLError as err:
            raise ValueError(f"{path}: not valid YAML: {err}") from err
        if not isinstance(data, dict):
            raise ValueError(f"{path}: expected a mapping at the top level")
        return cls.model_validate(data)
