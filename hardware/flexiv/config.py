"""Configuration of a Flexiv Rizon 4 backend: how to reach the robot and drive it (no SDK needed)."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, field_validator

from hardware.config import RIZON4_MAX_VELOCITY, MotionLimits, StrictModel


def _seven_positive(v: tuple[float, ...]) -> tuple[float, ...]:
    if len(v) != 7 or any(not (math.isfinite(x) and x > 0) for x in v):
        raise ValueError(f"expected 7 positive finite per-joint limits, got {v}")
    return v


class FlexivArmConfig(StrictModel):
    """How to reach and drive one Rizon 4.

    ``max_velocity``/``max_acceleration`` are the limits the controller applies while following the
    streamed positions (rad/s, rad/s^2); the acceleration default is the planner's conservative choice,
    since Flexiv publishes none.
    """

    serial: str = Field(min_length=1, description="robot serial number, e.g. Rizon4-123456")
    rdk_series: str = Field(default="1.9", pattern=r"^\d+\.\d+$", description="flexivrdk line to require")
    command_mode: Literal["stream", "primitive"] = "stream"
    stream_rate: float = Field(default=100.0, ge=1.0, le=100.0, description="joint command rate, Hz")
    max_velocity: tuple[float, ...] = RIZON4_MAX_VELOCITY
    max_acceleration: tuple[float, ...] = MotionLimits.model_fields["max_acceleration"].default
    primitive_speed: float = Field(default=0.2, gt=0.0, le=1.0, description="MoveJ/MoveL speed fraction")
    # Times in s, joint tolerances in rad, FK tolerances in m and rad.
    connect_timeout: float = Field(default=10.0, gt=0.0, description="wait for operational after Enable")
    start_tolerance: float = Field(default=0.02, gt=0.0, description="arm to trajectory start")
    settle_tolerance: float = Field(default=0.002, gt=0.0, description="arm to trajectory end when done")
    settle_timeout: float = Field(default=2.0, gt=0.0, description="after the last command")
    fk_position_tolerance: float = Field(default=0.001, gt=0.0, description="reported pose to our FK")
    fk_rotation_tolerance: float = Field(default=0.005, gt=0.0, description="reported pose to our FK")

    @field_validator("max_velocity", "max_acceleration")
    @classmethod
    def _per_joint(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        return _seven_positive(v)
