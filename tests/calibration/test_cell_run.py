"""Calibration on the simulated cell: a textured ChArUco board on the PyBullet table, the wrist camera
mounted off its nominal pose, the robot moving through generated poses; the CLI recovers the true mount,
writes the file, and `verify` finds the table where it is."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from adqn.cli.main import main
from calibration.result import HandEyeResult

pytestmark = pytest.mark.slow


def test_sim_calibration_recovers_the_true_mount(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "calibration.json"
    record = tmp_path / "samples"
    code = main(
        ["calibrate", "--backend", "sim", "--n-poses", "12", "--out", str(out), "--record", str(record)]
    )
    report = json.loads(capsys.readouterr().out)
    assert code == 0, report
    assert report["nominal_mount_error"]["mm"] == pytest.approx(4.0, abs=1e-6)
    assert report["error_vs_true_mount"]["mm"] < 1.0
    assert report["error_vs_true_mount"]["deg"] < 0.1
    assert HandEyeResult.load(out).mode == "eye_in_hand"

    assert main(["calibrate", "verify", str(out), "--samples", str(record)]) == 0
    check = json.loads(capsys.readouterr().out)
    assert abs(check["table_offset_mm"]) < 1.0 and check["table_tilt_deg"] < 0.3
    assert check["board_reprojection_rms_px"] < 1.0

    # Offline: the recorded samples solve to the same mount.
    assert main(["calibrate", "solve", str(record), "--out", str(tmp_path / "offline.json")]) == 0
    offline = HandEyeResult.load(tmp_path / "offline.json")
    assert abs(offline.T - HandEyeResult.load(out).T).max() < 1e-6


def test_sim_calibration_refuses_eye_to_hand(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", "--backend", "sim", "--mode", "eye_to_hand"]) == 2
    assert "eye_in_hand" in capsys.readouterr().err
