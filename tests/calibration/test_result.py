"""The calibration file: contents, round trip, validation on load, and the quality gate."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from calibration import CalibrationFileError
from calibration.lens import LensDistortion
from calibration.pipeline import SolverSettings, solve_hand_eye
from calibration.result import HandEyeResult, QualityLimits, quality_failures
from calibration.synthetic import eye_in_hand_scenario, make_observations, scenario_poses
from hardware.config import CellConfig
from hardware.transforms import matrix_to_pose, pose_to_matrix


@pytest.fixture(scope="module")
def result() -> HandEyeResult:
    scenario = eye_in_hand_scenario()
    observations = make_observations(
        scenario,
        scenario_poses(scenario, n_poses=8),
        corner_noise_px=0.3,
        translation_sigma=1e-4,
        rotation_sigma=np.radians(0.01),
        rng=np.random.default_rng(0),
    )
    return solve_hand_eye(
        observations,
        mode="eye_in_hand",
        board=scenario.board,
        intrinsics=scenario.intrinsics,
        settings=SolverSettings(bootstrap_resamples=6),
        camera_serial="D435-7",
        robot_serial="RZ4-3",
    )


def test_file_carries_what_perception_and_the_pick_loop_need(result: HandEyeResult, tmp_path: Path) -> None:
    path = result.save(tmp_path / "cal.yaml")
    data = yaml.safe_load(path.read_text())
    assert data["format"] == "adqn-hand-eye/1" and data["mode"] == "eye_in_hand"
    block = data["transform"]
    assert (block["parent_frame"], block["child_frame"]) == ("flange", "camera")
    np.testing.assert_allclose(np.asarray(block["matrix"]), result.T, atol=1e-12)
    np.testing.assert_allclose(pose_to_matrix(block["position"], block["quat_xyzw"]), result.T, atol=1e-9)
    assert data["board_pose"]["parent_frame"] == "base"
    assert data["method"].startswith("joint refinement") and data["initial_method"] in data["method"]
    assert len(data["residuals"]["views"]) == 8 and data["residuals"]["rms_px"] > 0
    assert data["uncertainty"]["confidence"]["resamples"] == 6
    assert len(data["uncertainty"]["sigma_translation_mm"]) == 3
    assert {m["method"] for m in data["closed_form"]} >= {"tsai", "park", "horaud", "andreff", "daniilidis"}
    assert data["camera"]["serial"] == "D435-7" and data["camera"]["intrinsics"]["fx"] == 610.0
    assert data["camera"]["distortion"] is None  # solved as a pinhole camera
    assert data["robot"]["serial"] == "RZ4-3" and data["robot"]["pose_noise"]["translation_m"] == 1e-4
    assert data["checks"]["passed"] is True and data["date"].endswith("+00:00")
    assert not list(tmp_path.glob("*.partial"))


@pytest.mark.parametrize("suffix", [".yaml", ".yml", ".json"])
def test_round_trip(result: HandEyeResult, tmp_path: Path, suffix: str) -> None:
    loaded = HandEyeResult.load(result.save(tmp_path / f"cal{suffix}"))
    assert loaded.to_dict() == result.to_dict()
    np.testing.assert_array_equal(loaded.T, result.T)


def test_the_file_records_the_lens_the_corners_were_undistorted_with(
    result: HandEyeResult, tmp_path: Path
) -> None:
    lens = LensDistortion(model="inverse_brown_conrady", coefficients=(0.12, -0.25, 0.001, -0.0015, 0.1))
    distorted = dataclasses.replace(result, distortion=lens)
    path = distorted.save(tmp_path / "cal.yaml")
    assert yaml.safe_load(path.read_text())["camera"]["distortion"]["model"] == "inverse_brown_conrady"
    assert HandEyeResult.load(path).distortion == lens
    # A file written before the lens was recorded reads as a pinhole camera.
    data = result.to_dict()
    del data["camera"]["distortion"]
    assert HandEyeResult.from_dict(data).distortion is None
    data["camera"]["distortion"] = {"model": "fisheye", "coefficients": [0, 0, 0, 0, 0]}
    with pytest.raises(CalibrationFileError, match="malformed"):
        HandEyeResult.from_dict(data)


def test_T_is_a_copy(result: HandEyeResult) -> None:
    T = result.T
    T[0, 3] = 99.0
    assert result.T[0, 3] != 99.0


def test_eye_in_hand_base_pose_needs_the_flange_pose(result: HandEyeResult) -> None:
    with pytest.raises(ValueError, match="needs T_base_flange"):
        result.T_base_cam()


def _write(tmp_path: Path, data: dict[str, object]) -> Path:
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(data))
    return path


def test_edited_or_foreign_files_are_refused(result: HandEyeResult, tmp_path: Path) -> None:
    data = result.to_dict()
    data["transform"]["matrix"][0][3] += 0.01  # edited the matrix but not the position
    with pytest.raises(CalibrationFileError, match="disagree"):
        HandEyeResult.load(_write(tmp_path, data))

    data = result.to_dict()
    data["transform"]["matrix"][0][0] = 2.0
    with pytest.raises(CalibrationFileError, match="not a rigid transform"):
        HandEyeResult.load(_write(tmp_path, data))

    data = result.to_dict()
    data["format"] = "easy_handeye"
    with pytest.raises(CalibrationFileError, match="format"):
        HandEyeResult.load(_write(tmp_path, data))

    data = result.to_dict()
    del data["residuals"]
    with pytest.raises(CalibrationFileError, match="malformed"):
        HandEyeResult.load(_write(tmp_path, data))

    data = result.to_dict()
    data["mode"] = "eye_on_hand"
    with pytest.raises(CalibrationFileError, match="unknown calibration mode"):
        HandEyeResult.load(_write(tmp_path, data))

    garbage = tmp_path / "garbage.yaml"
    garbage.write_text("transform: [unclosed\n")
    with pytest.raises(CalibrationFileError, match="neither YAML nor JSON"):
        HandEyeResult.load(garbage)
    with pytest.raises(FileNotFoundError):
        HandEyeResult.load(tmp_path / "missing.yaml")
    with pytest.raises(ValueError, match=r"\.yaml, \.yml or \.json"):
        result.save(tmp_path / "cal.txt")


def test_quality_checks_name_the_problem_and_the_fix(result: HandEyeResult) -> None:
    assert quality_failures(result, QualityLimits()) == ()
    tight = QualityLimits(max_rms_px=0.01, max_ci_translation_mm=1e-4, max_ci_rotation_deg=1e-5)
    failures = quality_failures(result, tight)
    assert len(failures) == 3
    assert "reprojection RMS" in failures[0] and "intrinsics" in failures[0]
    assert "translation interval" in failures[1] and "add poses" in failures[1]
    assert "rotation interval" in failures[2]
    assert result.leave_one_out is not None
    loo_tight = QualityLimits(max_loo_translation_mm=1e-6)
    (loo_failure,) = quality_failures(result, loo_tight)
    worst = result.views[result.leave_one_out.most_influential_view].index
    assert f"leaving out sample {worst}" in loo_failure
    no_ci = dataclasses.replace(result, confidence=None)
    assert "no bootstrap confidence interval" in quality_failures(no_ci, QualityLimits())[0]
    assert quality_failures(no_ci, QualityLimits(require_confidence=False)) == ()


def test_apply_to_updates_the_configured_wrist_camera(result: HandEyeResult) -> None:
    cell = CellConfig()
    wrist = result.apply_to(cell.camera("wrist"))
    np.testing.assert_allclose(wrist.T_mount_cam, result.T, atol=1e-9)
    assert wrist.name == "wrist" and wrist.mount == "flange" and wrist.fx == result.intrinsics.fx
    assert wrist.baseline == cell.camera("wrist").baseline  # the rest of the camera is kept
    with pytest.raises(ValueError, match="mounted 'fixed' but this is a eye_in_hand calibration"):
        result.apply_to(cell.camera("overhead"))


def test_quaternion_in_the_file_is_xyzw(result: HandEyeResult) -> None:
    _, quat = matrix_to_pose(result.T)
    data = result.to_dict()
    np.testing.assert_allclose(data["transform"]["quat_xyzw"], quat)
    # The wrist camera turns 90 deg about the flange z axis: the z component dominates, w is last.
    assert abs(quat[2]) > 0.6 and abs(quat[3]) > 0.6
