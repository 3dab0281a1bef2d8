"""Configuration of a physical cell: the shared CellConfig plus a ``real:`` section naming the devices.

A real cell's YAML is an ordinary cell YAML with one more key::

    real:
      robot: {serial: Rizon4-123456}
      cameras: [{name: wrist, serial: "012345678901"}]
      gripper: {type: robotiq, port: <RS-485 serial port>}
      calibration_file: wrist_calibration.json   # relative to this YAML
      safety: {velocity_scale: 0.5}

The same file also builds a simulated twin of the cell (``hardware.factory.build_cell("sim", ...)``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from pydantic import Field, model_validator

from hardware.config import CellConfig, StrictModel
from hardware.flexiv.config import FlexivArmConfig
from hardware.flexiv.gripper import FlexivGripperConfig
from hardware.realsense.camera import RealSenseConfig
from hardware.robotiq.gripper import RobotiqConfig
from hardware.safety import SafetyConfig

GripperDeviceConfig = Annotated[RobotiqConfig | FlexivGripperConfig, Field(discriminator="type")]


class RealDevicesConfig(StrictModel):
    """The physical devices of a cell, its calibration file and its safety limits.

    ``calibration_file`` holds the hand-eye transform of ``calibrated_camera`` (default: the first
    camera): T_flange_cam for a camera on the flange, T_base_cam for a fixed one. It replaces that
    camera's nominal mount pose from the cell config.
    """

    robot: FlexivArmConfig
    cameras: list[RealSenseConfig] = Field(min_length=1)
    gripper: GripperDeviceConfig
    calibration_file: Path | None = None
    calibrated_camera: str | None = None
    require_calibration: bool = Field(default=True, description="refuse motion without a valid calibration")
    max_calibration_age_days: float = Field(
        default=30.0, gt=0.0, description="older calibrations are flagged"
    )
    safety: SafetyConfig = SafetyConfig()

    @model_validator(mode="after")
    def _consistent(self) -> RealDevicesConfig:
        names = [c.name for c in self.cameras]
        if len(set(names)) != len(names):
            raise ValueError(f"real.cameras has duplicate names: {names}")
        serials = [c.serial for c in self.cameras]
        if len(set(serials)) != len(serials):
            raise ValueError(f"real.cameras has duplicate serial numbers: {serials}")
        if self.calibrated_camera is not None and self.calibrated_camera not in names:
            raise ValueError(f"real.calibrated_camera {self.calibrated_camera!r} is not one of {names}")
        return self

    @property
    def calibration_camera(self) -> str:
        """Name of the camera the calibration file belongs to."""
        return self.calibrated_camera or self.cameras[0].name


class RealCellConfig(CellConfig):
    """A cell config with its physical devices (``real``)."""

    real: RealDevicesConfig

    @model_validator(mode="after")
    def _devices_match_cell(self) -> RealCellConfig:
        mounts = [m.name for m in self.cameras]
        for cam in self.real.cameras:
            if cam.name not in mounts:
                raise ValueError(
                    f"real camera {cam.name!r} has no mount in `cameras` (configured mounts: {mounts}); "
                    "add one with its mount type and nominal pose"
                )
            mount = self.camera(cam.name)
            if (mount.width, mount.height) != (cam.width, cam.height):
                raise ValueError(
                    f"camera {cam.name!r}: the mount says {mount.width} x {mount.height} but the device is "
                    f"configured for {cam.width} x {cam.height}"
                )
        safety = self.real.safety
        for j, (planned, cap) in enumerate(zip(self.motion.max_velocity, safety.max_velocity, strict=True)):
            if planned * self.motion.velocity_scale > cap * safety.velocity_scale * (1 + 1e-9):
                raise ValueError(
                    f"joint{j + 1}: motion plans up to {planned * self.motion.velocity_scale:.3f} rad/s but "
                    f"real.safety allows {cap * safety.velocity_scale:.3f} rad/s, so every fast move would "
                    "be refused; lower motion.velocity_scale or raise real.safety.velocity_scale"
                )
        if self.gripper.max_width != self.real.gripper.max_width:
            raise ValueError(
                f"gripper.max_width ({self.gripper.max_width}) and real.gripper.max_width "
                f"({self.real.gripper.max_width}) disagree"
            )
        return self

    @classmethod
    def from_yaml(cls, path: str | Path) -> RealCellConfig:
        """Load a real cell config; a relative ``calibration_file`` is taken relative to the YAML file.

        Raises:
            FileNotFoundError: if the file does not exist.
            ValueError: if the YAML is invalid or a field is wrong (the message names it).
        """
        config = super().from_yaml(path)
        assert isinstance(config, RealCellConfig)
        calibration = config.real.calibration_file
        if calibration is not None and not calibration.is_absolute():
            real = config.real.model_copy(update={"calibration_file": Path(path).parent / calibration})
            config = config.model_copy(update={"real": real})
        return config


def load_cell_config(path: str | Path) -> CellConfig:
    """A :class:`RealCellConfig` if the YAML has a ``real`` section, else a plain :class:`CellConfig`."""
    import yaml

    text = Path(path).read_text()
    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as err:
        raise ValueError(f"{path}: not valid YAML: {err}") from err
    if isinstance(data, dict) and "real" in data:
        return RealCellConfig.from_yaml(path)
    return CellConfig.from_yaml(path)
