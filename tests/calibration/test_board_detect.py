"""Board geometry, ChArUco / checkerboard detection on rendered images, and per-view pose estimation."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from calibration.board import BoardSpec
from calibration.detect import BoardDetection, BoardDetector, estimate_board_pose, project_points, to_gray
from calibration.poses import viewpoint
from calibration.synthetic import d435_intrinsics, render_board
from calibration.uncertainty import deviation

INTRINSICS = d435_intrinsics()


def test_object_points_match_opencv_charuco_corners() -> None:
    board = BoardSpec()
    expected = board.charuco_board().getChessboardCorners()
    np.testing.assert_allclose(board.object_points(), expected, atol=1e-7)
    assert board.corner_count == 70
    np.testing.assert_allclose(board.center, [0.1375, 0.1, 0.0])


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"marker_length": 0.03}, "smaller than square_length"),
        ({"dictionary": "DICT_9X9_7"}, "unknown ArUco dictionary"),
        ({"dictionary": "DICT_4X4_50", "squares_x": 12, "squares_y": 10}, "choose a larger dictionary"),
        ({"kind": "checkerboard", "squares_x": 9, "squares_y": 7}, "symmetric under a half turn"),
        ({"squares_x": 2}, "greater than or equal to 3"),
        ({"sqaure_length": 0.02}, "Extra inputs"),
    ],
)
def test_bad_board_specs_are_refused(fields: dict[str, object], message: str) -> None:
    with pytest.raises(ValidationError, match=message):
        BoardSpec.model_validate(fields)


@pytest.mark.parametrize("roll", [0.0, 0.6, np.pi])
def test_charuco_corners_are_subpixel_accurate_on_rendered_images(roll: float) -> None:
    board = BoardSpec()
    T_cam_board = viewpoint(board, tilt_x=0.35, tilt_y=-0.25, roll=roll, distance=0.42)
    image = render_board(board, T_cam_board, INTRINSICS, rng=np.random.default_rng(1))
    detection = BoardDetector(board).detect(image)
    assert detection.count >= 60
    assert len(set(detection.ids.tolist())) == detection.count
    truth = project_points(detection.object_points, T_cam_board, INTRINSICS)
    error = detection.image_points - truth
    assert np.sqrt(np.mean(np.sum(error**2, axis=1))) < 0.15
    assert np.abs(error.mean(axis=0)).max() < 0.05

    view = estimate_board_pose(detection, INTRINSICS)
    assert view.accepted and view.T_cam_board is not None
    assert view.rms_px < 0.15
    pose_error = deviation(view.T_cam_board, T_cam_board)
    assert pose_error.translation_mm < 0.5 and pose_error.rotation_deg < 0.1


def test_legacy_pattern_flag_decides_whether_an_old_board_is_read() -> None:
    """An 8-row board printed with the pre-4.6 layout: markers are found either way, corners only with
    the legacy flag (OpenCV stays silent otherwise, so the detection reports the markers it saw)."""
    old_board = BoardSpec(legacy_pattern=True)
    T_cam_board = viewpoint(old_board, tilt_x=0.2, tilt_y=0.1, roll=0.3, distance=0.4)
    image = render_board(old_board, T_cam_board, INTRINSICS, rng=np.random.default_rng(2))
    with_flag = BoardDetector(old_board).detect(image)
    without_flag = BoardDetector(BoardSpec(legacy_pattern=False)).detect(image)
    assert with_flag.count >= 60
    assert without_flag.count == 0 and without_flag.markers_found >= 30


@pytest.mark.parametrize("roll", [0.0, np.pi, -2.0])
def test_checkerboard_pose_is_unambiguous_under_any_roll(roll: float) -> None:
    board = BoardSpec(kind="checkerboard")
    T_cam_board = viewpoint(board, tilt_x=-0.3, tilt_y=0.2, roll=roll, distance=0.4)
    image = render_board(board, T_cam_board, INTRINSICS, rng=np.random.default_rng(3))
    detection = BoardDetector(board).detect(image)
    assert detection.count == board.corner_count
    view = estimate_board_pose(detection, INTRINSICS)
    assert view.T_cam_board is not None
    pose_error = deviation(view.T_cam_board, T_cam_board)
    assert pose_error.translation_mm < 0.5 and pose_error.rotation_deg < 0.1


def test_blank_image_gives_an_empty_detection_and_a_rejected_view() -> None:
    image = np.full((480, 640, 3), 128, dtype=np.uint8)
    detection = BoardDetector(BoardSpec()).detect(image)
    assert detection.count == 0 and detection.markers_found == 0
    view = estimate_board_pose(detection, INTRINSICS)
    assert not view.accepted and view.rejection == "board not found"


def _projected(board: BoardSpec, ids: np.ndarray, noise: float) -> BoardDetection:
    T_cam_board = viewpoint(board, tilt_x=0.2, tilt_y=0.2, roll=0.1, distance=0.4)
    obj = board.object_points()[ids]
    uv = project_points(obj, T_cam_board, INTRINSICS) + np.random.default_rng(4).normal(
        0, noise, (len(ids), 2)
    )
    return BoardDetection(ids=ids, image_points=uv, object_points=obj)


def test_views_with_few_corners_high_rms_or_collinear_corners_are_rejected() -> None:
    board = BoardSpec()
    few = estimate_board_pose(_projected(board, np.arange(5), 0.1), INTRINSICS, min_corners=8)
    assert not few.accepted and few.rejection == "only 5 corners (need 8)"
    noisy = estimate_board_pose(_projected(board, np.arange(70), 3.0), INTRINSICS, max_rms_px=1.0)
    assert not noisy.accepted and "exceeds 1.00 px" in (noisy.rejection or "")
    assert noisy.T_cam_board is not None and noisy.rms_px > 1.0
    one_row = estimate_board_pose(_projected(board, np.arange(10), 0.1), INTRINSICS)
    assert not one_row.accepted and one_row.rejection == "corners are collinear"
    good = estimate_board_pose(_projected(board, np.arange(70), 0.3), INTRINSICS)
    assert good.accepted and 0.2 < good.rms_px < 0.5


def test_to_gray_refuses_wrong_images() -> None:
    with pytest.raises(ValueError, match="uint8"):
        to_gray(np.zeros((4, 4, 3), dtype=np.float32))
    with pytest.raises(ValueError, match="H x W x 3"):
        to_gray(np.zeros((4, 4, 4), dtype=np.uint8))
    assert to_gray(np.zeros((4, 5, 3), dtype=np.uint8)).shape == (4, 5)
