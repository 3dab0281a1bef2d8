"""The hand-eye calibration file as the hardware layer reads it: the mount transform, its mode and date.

The calibration package writes the file (``calibration.result.HandEyeResult.save``); the hardware layer
only needs the transform back, so it reads any JSON or YAML file that holds a rigid 4x4 matrix.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import yaml

from hardware.transforms import Matrix4, rigidity_error


@dataclass(frozen=True)
class CalibrationRecord:
    """What the hardware layer reads from a calibration file.

    Attributes:
        T: the calibrated mount, T_flange_cam (eye-in-hand) or T_base_cam (eye-to-hand).
        mode: ``eye_in_hand`` or ``eye_to_hand`` where the file says so.
        date: when it was made, where the file says so (timezone-aware).
    """

    T: Matrix4
    mode: str | None = None
    date: datetime | None = None

    def camera_pose(self, T_base_flange: Matrix4 | None = None) -> Matrix4:
        """T_base_cam at capture time: the file's transform for a fixed (eye-to-hand) camera, the flange
        pose times it for a flange-mounted one (a file that names no mode is taken as eye-in-hand).

        Raises:
            ValueError: if an eye-in-hand camera's pose is asked for without the flange pose.
        """
        if self.mode == "eye_to_hand":
            return np.array(self.T, dtype=np.float64)
        if T_base_flange is None:
            raise ValueError("an eye-in-hand camera's base pose needs T_base_flange at capture time")
        return np.asarray(T_base_flange, dtype=np.float64) @ self.T


def read_calibration(path: str | Path) -> CalibrationRecord:
    """Read a JSON or YAML calibration file holding a finite rigid 4x4 transform.

    The transform is looked up under ``T`` or ``matrix`` at the top level, or under
    ``transform.matrix`` (the layout the calibration package writes).

    Raises:
        FileNotFoundError: if the file does not exist.
        ValueError: if it does not parse or holds no finite rigid 4x4 transform.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"calibration file {path} does not exist; run `adqn calibrate` to make one")
    try:
        data = yaml.safe_load(path.read_text())  # YAML also reads JSON
    except yaml.YAMLError as err:
        raise ValueError(f"calibration file {path} does not parse: {err}") from err
    if not isinstance(data, dict):
        raise ValueError(f"calibration file {path} does not hold a mapping")
    nested = data.get("transform")
    block = nested if isinstance(nested, dict) and "matrix" in nested else data
    raw = block.get("T", block.get("matrix"))
    if raw is None:
        raise ValueError(
            f"calibration file {path} has no 4x4 transform under 'T', 'matrix' or 'transform.matrix'"
        )
    try:
        T = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"calibration file {path}: the transform is not a numeric 4x4 matrix") from err
    problem = rigidity_error(T)
    if problem is not None:
        raise ValueError(f"calibration file {path}: the transform is not rigid: {problem}")
    mode = data.get("mode")
    return CalibrationRecord(T=T, mode=str(mode) if mode else None, date=_parse_date(data.get("date")))


def _parse_date(value: object) -> datetime | None:
    if isinstance(value, datetime):
        return value if value.tzinfo else value.replace(tzinfo=timezone.utc)
    if isinstance(value, str):
        try:
            parsed = datetime.fromisoformat(value)
        except ValueError:
            return None
        return parsed if parsed.tzinfo else parsed.replace(tzinfo=timezone.utc)
    return None
