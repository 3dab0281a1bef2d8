"""Calibration on the simulated cell: a textured ChArUco board on the PyBullet table, the wrist camera
mounted off its nominal pose, the robot moving through generated poses; the CLI recovers the true mount,
writes the file, and `verify` finds the table where it is."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from adqn.cli.main import main
from calibration.result import HandEyeResult

pytestmark = pytest.mark.slow


def test_sim_calibration_recovers_the_true_mount(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    out = tmp_path / "calibration.json"
    record = tmp_path / "samples"
    argv = ["calibrate", "--backend", "sim", "--n-poses", "12", "--out", str(out), "--record", str(record)]
    with caplog.at_level("INFO", logger="calibration.session"):
        code = main(argv)
    printed = capsys.readouterr().out
    report = json.loads((tmp_path / "calibration.report.json").read_text())
    assert code == 0, printed
    assert report["nominal_mount_error"]["mm"] == pytest.approx(4.0, abs=1e-6)
    assert report["error_vs_true_mount"]["mm"] < 1.0
    assert report["error_vs_true_mount"]["deg"] < 0.1
    assert HandEyeResult.load(out).mode == "eye_in_hand"
    assert report["written"] == str(out) and report["verdict"]["passed"] is True
    # One log line per pose: what the camera saw there, or why the pose was skipped.
    poses = [r.getMessage() for r in caplog.records if r.getMessage().startswith("pose ")]
    assert len(poses) == report["poses"] == 12
    assert poses[0].startswith("pose 1/12: ")
    seen = [line for line in poses if "board seen" in line]
    assert len(seen) >= report["views_used"] and re.search(r"board seen, \d+ corners$", seen[0])
    # The verdict: each figure with its uncertainty and threshold, then PASS.
    error = report["verdict"]["figures"][1]
    assert error["name"] == "translation error" and error["value"] == pytest.approx(
        report["error_vs_true_mount"]["mm"], abs=1e-3
    )
    assert re.search(r"translation error \d+\.\d+ \+/- \d+\.\d+ mm .*\(threshold 2 mm\): PASS", printed)
    assert re.search(r"rotation error \d+\.\d+ \+/- \d+\.\d+ deg .*\(threshold 0.5 deg\): PASS", printed)
    assert "reprojection RMS" in printed and printed.rstrip().splitlines()[-3:][0] == "verdict: PASS"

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


def test_an_impossible_threshold_fails_with_exit_1_and_keeps_the_result(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, report_path = tmp_path / "calibration.yaml", tmp_path / "runs" / "report.json"
    argv = ["calibrate", "--n-poses", "12", "--out", str(out), "--report", str(report_path)]
    assert main([*argv, "--max-translation-mm", "0.001"]) == 1
    printed = capsys.readouterr().out
    assert re.search(r"translation error .* \(threshold 0.001 mm\): FAIL", printed)
    assert "verdict: FAIL" in printed
    # The cell would use whatever the calibration file holds: it is not written; the report keeps it all.
    assert not out.exists() and f"NOT written to {out}" in printed
    report = json.loads(report_path.read_text())
    assert report["verdict"]["passed"] is False and report["written"] is None
    assert report["thresholds"]["max_translation_mm"] == 0.001
    kept = HandEyeResult.from_dict(report["result"])
    assert kept.passed  # the solve's own checks passed: only the stated threshold failed
    assert report["error_vs_true_mount"]["mm"] < 1.0


@pytest.mark.parametrize("flag", ["--max-rms-px", "--max-translation-mm", "--max-rotation-deg"])
def test_a_threshold_must_be_positive(flag: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", flag, "0"]) == 2
    assert f"{flag} must be a positive threshold" in capsys.readouterr().err
