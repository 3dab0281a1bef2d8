"""Verification: table plane from depth in the base frame, and board reprojection from a calibration."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from calibration import VerificationError
from calibration.detect import BoardDetection
from calibration.pipeline import SolverSettings, solve_hand_eye
from calibration.samples import BoardObservation
from calibration.synthetic import (
    d435_intrinsics,
    exp_se3,
    eye_in_hand_scenario,
    make_observations,
    scenario_poses,
)
from calibration.verify import depth_to_base_points, fit_table_plane, reproject_board
from hardware.config import look_at_quat
from hardware.transforms import pose_to_matrix
from hardware.types import CameraIntrinsics, RGBDFrame

INTRINSICS = d435_intrinsics()
EYE = (0.55, 0.05, 0.60)
T_BASE_CAM = pose_to_matrix(EYE, look_at_quat(EYE, (0.58, 0.0, 0.0)))  # type: ignore[arg-type]


def table_depth(
    T_base_cam: np.ndarray, intrinsics: CameraIntrinsics, *, table_z: float, rng: np.random.Generator
) -> np.ndarray:
    """Depth (m) of a table at ``table_z`` with a 6 cm box on it, D435-like noise and a few holes."""
    v, u = np.mgrid[0 : intrinsics.height, 0 : intrinsics.width]
    rays = np.stack(
        [(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, np.ones_like(u, float)], -1
    )
    dirs = rays @ T_base_cam[:3, :3].T
    origin = T_base_cam[:3, 3]
    depth = (table_z - origin[2]) / dirs[..., 2]
    hit = origin + depth[..., None] * dirs
    on_box = (np.abs(hit[..., 0] - 0.6) < 0.05) & (np.abs(hit[..., 1] + 0.05) < 0.08)
    depth = np.where(on_box, (table_z + 0.06 - origin[2]) / dirs[..., 2], depth)
    depth = depth + rng.normal(0.0, 1e-3, depth.shape) * depth**2 / 0.36  # about 1 mm at 0.6 m
    depth[rng.random(depth.shape) < 0.05] = 0.0
    return depth.astype(np.float32)


def frame(depth: np.ndarray, T_base_cam: np.ndarray) -> RGBDFrame:
    color = np.zeros((INTRINSICS.height, INTRINSICS.width, 3), np.uint8)
    return RGBDFrame(color=color, depth=depth, intrinsics=INTRINSICS, T_base_cam=T_base_cam)


def test_correct_camera_pose_gives_a_level_table_at_its_height() -> None:
    depth = table_depth(T_BASE_CAM, INTRINSICS, table_z=0.0, rng=np.random.default_rng(0))
    report = fit_table_plane(frame(depth, T_BASE_CAM), expected_height=0.0)
    assert abs(report.offset_m) < 5e-4 and report.tilt_deg < 0.1
    assert report.passed()
    assert report.inliers > 0.7 * report.points and report.rms_m < 2e-3
    assert report.normal[2] > 0.999


def test_a_wrong_camera_pose_shows_up_as_offset_and_tilt() -> None:
    depth = table_depth(T_BASE_CAM, INTRINSICS, table_z=0.0, rng=np.random.default_rng(1))
    # The pose believed for the camera is turned by 1 deg about its y axis.
    wrong = T_BASE_CAM @ exp_se3(np.array([0.0, np.radians(1.0), 0.0, 0.0, 0.0, 0.0]))
    wrong[2, 3] -= 0.006
    report = fit_table_plane(frame(depth, T_BASE_CAM), expected_height=0.0, T_base_cam=wrong)
    assert report.tilt_deg == pytest.approx(1.0, abs=0.1)
    assert not report.passed()
    lowered = T_BASE_CAM.copy()
    lowered[2, 3] -= 0.006
    shifted = fit_table_plane(frame(depth, T_BASE_CAM), expected_height=0.0, T_base_cam=lowered)
    assert shifted.offset_m == pytest.approx(-0.006, abs=5e-4) and shifted.tilt_deg < 0.1


def test_table_at_a_configured_height_and_points_input() -> None:
    depth = table_depth(T_BASE_CAM, INTRINSICS, table_z=0.025, rng=np.random.default_rng(2))
    points = depth_to_base_points(frame(depth, T_BASE_CAM))
    report = fit_table_plane(points, expected_height=0.025)
    assert abs(report.offset_m) < 5e-4 and report.height_m == pytest.approx(0.025, abs=5e-4)
    with_nan = np.vstack([points, np.full((10, 3), np.nan)])
    assert fit_table_plane(with_nan, expected_height=0.025).inliers > 0


def test_no_table_in_view_is_a_verification_error() -> None:
    empty = np.zeros((INTRINSICS.height, INTRINSICS.width), np.float32)
    with pytest.raises(VerificationError, match="valid points near the expected table height"):
        fit_table_plane(frame(empty, T_BASE_CAM))
    wall = np.column_stack([np.full(2000, 0.8), np.random.default_rng(0).random((2000, 2)) * [0.5, 0.04]])
    with pytest.raises(VerificationError, match="not horizontal"):
        fit_table_plane(wall, band_m=None)


def test_reprojection_with_the_calibration_matches_new_views_and_exposes_a_bad_one() -> None:
    scenario = eye_in_hand_scenario()
    noise = {"corner_noise_px": 0.3, "translation_sigma": 1e-4, "rotation_sigma": float(np.radians(0.01))}
    train = make_observations(
        scenario, scenario_poses(scenario, n_poses=12), rng=np.random.default_rng(0), **noise
    )
    result = solve_hand_eye(
        train,
        mode="eye_in_hand",
        board=scenario.board,
        intrinsics=scenario.intrinsics,
        settings=SolverSettings(bootstrap_resamples=0, leave_one_out=False),
    )
    fresh = make_observations(
        scenario, scenario_poses(scenario, n_poses=6, seed=9), rng=np.random.default_rng(1), **noise
    )
    good = reproject_board(result, fresh)
    assert good.rms_px < 0.8 and len(good.view_rms_px) == 6 and good.missing == ()
    shifted = dataclasses.replace(result, X=result.X @ exp_se3(np.array([0.0, 0.0, 0.0, 0.003, 0.0, 0.0])))
    bad = reproject_board(shifted, fresh)
    assert bad.rms_px > 3.0 * good.rms_px
    nothing = BoardDetection(
        ids=np.zeros(0, np.int64), image_points=np.zeros((0, 2)), object_points=np.zeros((0, 3))
    )
    blank = BoardObservation(T_base_flange=fresh[0].T_base_flange, detection=nothing)
    assert reproject_board(result, [*fresh, blank]).missing == (6,)
    with pytest.raises(VerificationError, match="not found in any"):
        reproject_board(result, [blank])
