"""The result in the layout easy_handeye (ROS) stores and its publisher loads.

easy_handeye keeps one YAML file per calibration: ``parameters`` (the frame names, ``eye_on_hand``) and
``transformation`` (x, y, z, qx, qy, qz, qw) from ``robot_effector_frame`` (eye-on-hand) or
``robot_base_frame`` (eye-on-base) to ``tracking_base_frame`` (the camera).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import yaml

from calibration.errors import QualityCheckError
from calibration.result import HandEyeResult
from hardware.transforms import matrix_to_pose


def easy_handeye_dict(
    result: HandEyeResult,
    *,
    namespace: str = "adqn_handeye",
    robot_base_frame: str = "base_link",
    robot_effector_frame: str = "flange",
    tracking_marker_frame: str = "board",
) -> dict[str, Any]:
    """The calibration as easy_handeye's ``HandeyeCalibration.to_dict`` lays it out."""
    position, quat = matrix_to_pose(result.X)
    return {
        "parameters": {
            "namespace": namespace,
            "eye_on_hand": result.mode == "eye_in_hand",
            "robot_base_frame": robot_base_frame,
            "robot_effector_frame": robot_effector_frame,
            "tracking_base_frame": result.camera_frame,
            "tracking_marker_frame": tracking_marker_frame,
        },
        "transformation": {
            "x": float(position[0]),
            "y": float(position[1]),
            "z": float(position[2]),
            "qx": float(quat[0]),
            "qy": float(quat[1]),
            "qz": float(quat[2]),
            "qw": float(quat[3]),
        },
    }


def save_easy_handeye(result: HandEyeResult, path: str | Path, **frames: str) -> Path:
    """Write ``easy_handeye_dict`` as YAML (only for a result that passed its checks).

    Raises:
        QualityCheckError: if the result failed its checks (nothing is written).
    """
    if result.failures:
        raise QualityCheckError(
            "refusing to write a calibration that failed its checks: " + "; ".join(result.failures)
        )
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_name(target.name + ".partial")
    partial.write_text(yaml.safe_dump(easy_handeye_dict(result, **frames), sort_keys=False))
    os.replace(partial, target)
    return target
