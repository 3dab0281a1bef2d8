"""The hardware layer reads the hand-eye calibration file: transform, mode and date, or a clear refusal."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hardware.calibration_file import read_calibration
from tests.hardware.test_safety import GOOD_T, write


def test_read_calibration_reports_the_transform_mode_and_date(tmp_path: Path) -> None:
    path = write(
        tmp_path / "c.yaml", {"mode": "eye_in_hand", "date": "2025-01-02T03:04:05", "T": GOOD_T.tolist()}
    )
    record = read_calibration(path)
    np.testing.assert_allclose(record.T, GOOD_T)
    assert record.mode == "eye_in_hand"
    assert record.date is not None and record.date.year == 2025 and record.date.tzinfo is not None
    write(tmp_path / "nan.json", {"T": [[float("nan")] * 4] * 4})
    with pytest.raises(ValueError, match="NaN"):
        read_calibration(tmp_path / "nan.json")
    write(tmp_path / "text.json", {"T": "identity"})
    with pytest.raises(ValueError):
        read_calibration(tmp_path / "text.json")
    with pytest.raises(FileNotFoundError, match="adqn calibrate"):
        read_calibration(tmp_path / "absent.yaml")
