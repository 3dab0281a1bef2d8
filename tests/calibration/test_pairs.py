"""Pose pairs from a user's own detector: the file format, its solve (the same screening, robust fit,
outlier rejection and uncertainty as images) and the CLI round trip with its printed verdict."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from adqn.cli.main import main
from calibration import DegenerateMotionError, InvalidSampleError
from calibration.pairs import PosePair, load_pose_pairs, save_pose_pairs, solve_pose_pairs
from calibration.pipeline import SolverSettings
from calibration.result import HandEyeResult
from calibration.synthetic import (
    HandEyeScenario,
    exp_se3,
    eye_in_hand_scenario,
    eye_to_hand_scenario,
    make_pose_pairs,
    scenario_poses,
)
from calibration.uncertainty import deviation
from hardware.calibration_file import read_calibration
from hardware.transforms import pose_to_matrix

TARGET_NOISE = (float(np.radians(0.1)), 0.0005)  # per axis, about the board centre
ROBOT = {"translation_sigma": 1e-4, "rotation_sigma": float(np.radians(0.01))}


def pairs_of(scenario: HandEyeScenario, n_poses: int, seed: int, **kwargs: object) -> list[PosePair]:
    poses = scenario_poses(scenario, n_poses=n_poses, **kwargs)  # type: ignore[arg-type]
    return make_pose_pairs(
        scenario, poses, target_sigma=TARGET_NOISE, rng=np.random.default_rng(seed), **ROBOT
    )


def test_pose_pair_file_round_trip_through_the_cli_passes_and_writes_every_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = eye_in_hand_scenario()
    pairs = pairs_of(scenario, 20, seed=0)
    path = save_pose_pairs(tmp_path / "pairs.yaml", pairs, mode="eye_in_hand")
    loaded, mode = load_pose_pairs(path)
    assert mode == "eye_in_hand" and len(loaded) == 20
    for a, b in zip(pairs, loaded, strict=True):
        np.testing.assert_allclose(a.T_cam_target, b.T_cam_target, atol=1e-12)
        assert a.covariance is not None and b.covariance is not None
        np.testing.assert_allclose(a.covariance, b.covariance, rtol=1e-9)

    out, ros = tmp_path / "cal.json", tmp_path / "cal_ros.yaml"
    code = main(["calibrate", "solve", "--pairs", str(path), "--out", str(out), "--ros-out", str(ros)])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "bootstrap 100/100" in printed  # progress while solving
    assert re.search(r"translation uncertainty \d+\.\d+ mm .*\(threshold 2 mm\): PASS", printed)
    assert re.search(r"rotation uncertainty \d+\.\d+ deg .*\(threshold 0.5 deg\): PASS", printed)
    assert "verdict: PASS" in printed and "reprojection RMS" not in printed  # no corners in pose pairs
    result = HandEyeResult.load(out)
    assert result.source == "pose pairs" and result.board is None and len(result.views) == 20
    error, ci = deviation(result.T, scenario.X), result.confidence
    assert error.translation_mm < 1.0 and error.rotation_deg < 0.2, error
    assert (
        ci is not None and error.translation_mm < ci.translation_mm and error.rotation_deg < ci.rotation_deg
    )
    # The hardware layer reads the same file; easy_handeye's layout holds the same transform.
    record = read_calibration(out)
    np.testing.assert_allclose(record.T, result.T, atol=1e-12)
    assert record.mode == "eye_in_hand"
    ros_data = yaml.safe_load(ros.read_text())
    assert ros_data["parameters"]["eye_on_hand"] is True
    t = ros_data["transformation"]
    T_ros = pose_to_matrix([t["x"], t["y"], t["z"]], [t["qx"], t["qy"], t["qz"], t["qw"]])
    np.testing.assert_allclose(T_ros, result.T, atol=1e-9)


def test_a_failing_pose_pair_solve_prints_fail_and_writes_no_calibration(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = save_pose_pairs(
        tmp_path / "pairs.json", pairs_of(eye_in_hand_scenario(), 12, seed=1), mode="eye_in_hand"
    )
    out, ros, report = tmp_path / "cal.yaml", tmp_path / "ros.yaml", tmp_path / "report.json"
    argv = ["calibrate", "solve", "--pairs", str(path), "--out", str(out), "--ros-out", str(ros)]
    code = main([*argv, "--report", str(report), "--max-translation-mm", "0.01", "--quiet"])
    printed = capsys.readouterr().out
    assert code == 1
    assert re.search(r"translation uncertainty \d+\.\d+ mm .*\(threshold 0.01 mm\): FAIL", printed)
    assert printed.splitlines()[0].startswith("12 views used")  # --quiet: no progress lines
    assert "verdict: FAIL" in printed and "NOT written" in printed
    assert not out.exists() and not ros.exists()
    assert json.loads(report.read_text())["verdict"]["passed"] is False


def test_eye_to_hand_pairs_give_the_fixed_camera_pose_in_the_file(tmp_path: Path) -> None:
    scenario = eye_to_hand_scenario()
    result = solve_pose_pairs(pairs_of(scenario, 15, seed=2), mode="eye_to_hand", output=tmp_path / "c.yaml")
    data = yaml.safe_load((tmp_path / "c.yaml").read_text())
    assert data["mode"] == "eye_to_hand" and data["transform"]["parent_frame"] == "base"
    np.testing.assert_allclose(np.asarray(data["T_base_cam"]), result.T_base_cam(), atol=1e-12)
    # What a server needs for a fixed camera, read by the hardware layer's reader: mode and T_base_cam.
    record = read_calibration(tmp_path / "c.yaml")
    assert record.mode == "eye_to_hand"
    np.testing.assert_allclose(record.camera_pose(), result.T_base_cam(), atol=1e-12)
    error = deviation(result.T_base_cam(), scenario.X)
    assert error.translation_mm < 1.0 and error.rotation_deg < 0.2, error


@pytest.mark.parametrize("degrees", [5.0, 8.0])
def test_outlier_pairs_are_rejected_with_the_reason(degrees: float) -> None:
    """Two views a few degrees off (a misdetected board, or a pose paired with the wrong image). At 8 deg
    every closed form's largest board-pose spread exceeds its 5 deg limit: the closed forms are judged on
    most views, so the solve still starts and drops the two."""
    scenario = eye_in_hand_scenario()
    pairs = pairs_of(scenario, 20, seed=3)
    for k in (4, 13):
        bad = pairs[k]
        turned = bad.T_cam_target @ exp_se3(np.array([np.radians(degrees), 0.0, 0.0, 0.0, 0.0, 0.0]))
        pairs[k] = dataclasses.replace(bad, T_cam_target=turned)
    result = solve_pose_pairs(pairs, mode="eye_in_hand", settings=SolverSettings(bootstrap_resamples=0))
    assert [r.index for r in result.rejected] == [4, 13]
    assert all("inconsistent with the other views" in r.reason for r in result.rejected)
    error = deviation(result.T, scenario.X)
    assert error.translation_mm < 1.0 and error.rotation_deg < 0.2, error


def test_pairs_without_covariances_are_weighted_by_the_estimated_noise() -> None:
    scenario = eye_in_hand_scenario()
    pairs = [dataclasses.replace(p, covariance=None) for p in pairs_of(scenario, 20, seed=4)]
    result = solve_pose_pairs(pairs, mode="eye_in_hand", settings=SolverSettings(bootstrap_resamples=0))
    # The noise the pairs show about the board centre appears, in the board frame, near these sizes.
    assert 0.06 < result.target_noise_deg < 0.15 and 0.3 < result.target_noise_mm < 1.2
    error = deviation(result.T, scenario.X)
    assert error.translation_mm < 1.0 and error.rotation_deg < 0.2, error


def test_narrow_or_one_axis_motion_of_pose_pairs_is_refused_before_solving() -> None:
    scenario = eye_in_hand_scenario()
    with pytest.raises(DegenerateMotionError, match=r"predicted to reach only .* Add poses rotated by 15-30"):
        solve_pose_pairs(pairs_of(scenario, 20, seed=5, max_angle_deg=4.0), mode="eye_in_hand")
    poses = scenario_poses(scenario, n_poses=6)
    about_z = [
        poses[0] @ exp_se3(np.array([0.0, 0.0, np.radians(a), 0.0, 0.0, 0.0]))
        for a in (0, 10, 20, 30, 40, 50)
    ]
    pairs = make_pose_pairs(
        scenario, about_z, target_sigma=TARGET_NOISE, rng=np.random.default_rng(0), **ROBOT
    )
    with pytest.raises(DegenerateMotionError, match="nearly the same axis"):
        solve_pose_pairs(pairs, mode="eye_in_hand")


def test_malformed_pose_pair_files_are_refused_with_what_to_fix(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pairs = pairs_of(eye_in_hand_scenario(), 5, seed=6)
    path = save_pose_pairs(tmp_path / "p.json", pairs, mode="eye_in_hand")
    data = json.loads(path.read_text())
    data["pairs"][2]["T_cam_target"] = np.diag([1.0, 1.0, 2.0, 1.0]).tolist()
    path.write_text(json.dumps(data))
    with pytest.raises(InvalidSampleError, match="pair 2: T_cam_target is not a rigid transform"):
        load_pose_pairs(path)
    assert main(["calibrate", "solve", "--pairs", str(path)]) == 1
    assert "calibration failed:" in capsys.readouterr().out
    data["pairs"][2] = {**data["pairs"][1], "covariance": (-np.eye(6)).tolist()}
    path.write_text(json.dumps(data))
    with pytest.raises(InvalidSampleError, match="pair 2: covariance must be symmetric positive definite"):
        load_pose_pairs(path)
    path.write_text(json.dumps({"pairs": []}))
    with pytest.raises(InvalidSampleError, match="format: adqn-pose-pairs/1"):
        load_pose_pairs(path)
    assert main(["calibrate", "solve"]) == 2  # neither a folder nor --pairs
    assert "one of the two" in capsys.readouterr().err
