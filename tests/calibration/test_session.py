"""End to end on rendered images: calibrate, write and read the file, record and reload samples, and
every refusal (each with a clear error and no file written)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from calibration import (
    BoardNotFoundError,
    DegenerateMotionError,
    InvalidSampleError,
    QualityCheckError,
    TooFewViewsError,
)
from calibration.board import BoardSpec
from calibration.pipeline import SolverSettings, calibrate
from calibration.poses import viewpoint
from calibration.recording import calibrate_recording, load_samples, record_samples
from calibration.result import HandEyeResult, QualityLimits
from calibration.samples import CalibrationSample
from calibration.session import capture_samples
from calibration.synthetic import (
    HandEyeScenario,
    eye_in_hand_scenario,
    eye_to_hand_scenario,
    make_samples,
    render_board,
    scenario_poses,
)
from calibration.uncertainty import deviation
from hardware.transforms import invert

FAST = SolverSettings(
    bootstrap_resamples=0, leave_one_out=False, limits=QualityLimits(require_confidence=False)
)
ROBOT_NOISE = {"translation_sigma": 1e-4, "rotation_sigma": float(np.radians(0.01))}


@dataclass(frozen=True)
class Captured:
    scenario: HandEyeScenario
    samples: list[CalibrationSample]


@pytest.fixture(scope="module")
def eye_in_hand() -> Captured:
    """20 rendered views of the eye-in-hand cell (rendered once for the module)."""
    scenario = eye_in_hand_scenario()
    poses = scenario_poses(scenario, n_poses=20)
    return Captured(scenario, make_samples(scenario, poses, rng=np.random.default_rng(0), **ROBOT_NOISE))


def test_calibrate_from_images_meets_the_bounds_and_writes_a_readable_file(
    eye_in_hand: Captured, tmp_path: Path
) -> None:
    scenario, samples = eye_in_hand.scenario, eye_in_hand.samples
    output = tmp_path / "wrist_camera.yaml"
    result = calibrate(
        samples,
        mode="eye_in_hand",
        board=scenario.board,
        intrinsics=scenario.intrinsics,
        settings=SolverSettings(bootstrap_resamples=10, leave_one_out=False),
        camera_serial="D435-123",
        robot_serial="RZ4-9",
        camera_frame="wrist_color_optical",
        output=output,
    )
    error = deviation(result.T, scenario.X)
    assert error.translation_mm <= 1.0 and error.rotation_deg <= 0.1, error
    assert result.passed and output.is_file()
    assert len(result.views) == 20 and result.rms_px < 0.2

    loaded = HandEyeResult.load(output)
    np.testing.assert_allclose(loaded.T, result.T, atol=1e-12)
    assert loaded.parent_frame == "flange" and loaded.camera_frame == "wrist_color_optical"
    assert loaded.camera_serial == "D435-123" and loaded.robot_serial == "RZ4-9"
    assert loaded.intrinsics == scenario.intrinsics and loaded.board == scenario.board
    assert loaded.confidence == result.confidence and loaded.views == result.views
    T_flange = samples[0].T_base_flange
    np.testing.assert_allclose(loaded.T_base_cam(T_flange), T_flange @ result.T)


def test_eye_to_hand_from_images_recovers_the_fixed_camera() -> None:
    scenario = eye_to_hand_scenario()
    samples = make_samples(
        scenario, scenario_poses(scenario, n_poses=12), rng=np.random.default_rng(1), **ROBOT_NOISE
    )
    result = calibrate(
        samples, mode="eye_to_hand", board=scenario.board, intrinsics=scenario.intrinsics, settings=FAST
    )
    error = deviation(result.T, scenario.X)
    assert error.translation_mm <= 1.0 and error.rotation_deg <= 0.1, error
    assert result.parent_frame == "base"
    np.testing.assert_allclose(result.T_base_cam(), result.T)
    assert deviation(result.Y, scenario.Y).translation_mm < 1.0  # the board on the flange, too


def test_record_and_load_samples_round_trip_and_solve_the_same(eye_in_hand: Captured, tmp_path: Path) -> None:
    scenario, samples = eye_in_hand.scenario, eye_in_hand.samples
    subset = samples[:8]
    directory = record_samples(
        tmp_path / "rec", subset, intrinsics=scenario.intrinsics, camera_serial="D435-1", robot_serial="RZ4-2"
    )
    assert sorted(p.name for p in directory.iterdir())[:2] == ["intrinsics.json", "poses.json"]
    recorded = load_samples(directory)
    assert recorded.intrinsics == scenario.intrinsics
    assert (recorded.camera_serial, recorded.robot_serial) == ("D435-1", "RZ4-2")
    for original, back in zip(subset, recorded.samples, strict=True):
        np.testing.assert_array_equal(original.image, back.image)  # PNG is lossless, RGB order kept
        np.testing.assert_array_equal(original.T_base_flange, back.T_base_flange)
        assert original.stamp == back.stamp
    with pytest.raises(FileExistsError, match="already holds a recording"):
        record_samples(directory, subset)
    direct = calibrate(
        subset, mode="eye_in_hand", board=scenario.board, intrinsics=scenario.intrinsics, settings=FAST
    )
    offline = calibrate_recording(directory, mode="eye_in_hand", board=scenario.board, settings=FAST)
    np.testing.assert_allclose(offline.T, direct.T, atol=1e-12)
    assert (offline.camera_serial, offline.robot_serial) == ("D435-1", "RZ4-2")
    bare = record_samples(tmp_path / "bare", subset[:3])
    with pytest.raises(InvalidSampleError, match="pass the camera intrinsics"):
        calibrate_recording(bare, mode="eye_in_hand", board=scenario.board)


def test_fewer_than_three_usable_views_is_refused(eye_in_hand: Captured, tmp_path: Path) -> None:
    scenario, samples = eye_in_hand.scenario, eye_in_hand.samples
    blank = np.full((480, 640, 3), 120, dtype=np.uint8)
    mixed = samples[:2] + [CalibrationSample(blank, s.T_base_flange, s.stamp) for s in samples[2:5]]
    output = tmp_path / "out.yaml"
    with pytest.raises(TooFewViewsError, match=r"only 2 of 5 views are usable \(need 3\)") as info:
        calibrate(
            mixed, mode="eye_in_hand", board=scenario.board, intrinsics=scenario.intrinsics, output=output
        )
    assert "sample 2: board not found" in str(info.value)
    assert not output.exists()


def test_rotations_about_one_axis_only_are_refused(tmp_path: Path) -> None:
    """The camera only spins about its optical axis (and moves along it): the mount's offset along that
    axis cannot be determined, and the error says which rotation to add."""
    scenario = eye_in_hand_scenario()
    samples = []
    for k, roll in enumerate(np.radians([-40, -25, -10, 5, 20, 35])):
        B = viewpoint(scenario.board, tilt_x=0.0, tilt_y=0.0, roll=float(roll), distance=0.35 + 0.02 * k)
        T_base_flange = scenario.Y @ invert(B) @ invert(scenario.X)
        image = render_board(scenario.board, B, scenario.intrinsics, rng=np.random.default_rng(k))
        samples.append(CalibrationSample(image, T_base_flange, float(k)))
    output = tmp_path / "out.json"
    with pytest.raises(DegenerateMotionError, match="perpendicular") as info:
        calibrate(
            samples, mode="eye_in_hand", board=scenario.board, intrinsics=scenario.intrinsics, output=output
        )
    assert "same axis" in str(info.value) and "flange frame" in str(info.value)
    assert not output.exists()


def test_board_never_found_is_refused_with_a_hint(eye_in_hand: Captured, tmp_path: Path) -> None:
    scenario, samples = eye_in_hand.scenario, eye_in_hand.samples
    output = tmp_path / "out.yaml"
    blank = [CalibrationSample(np.zeros((480, 640), np.uint8), s.T_base_flange) for s in samples[:4]]
    with pytest.raises(BoardNotFoundError, match="not found in any of the 4 images") as info:
        calibrate(
            blank, mode="eye_in_hand", board=scenario.board, intrinsics=scenario.intrinsics, output=output
        )
    assert "dictionary" in str(info.value)
    # The same images read as a board printed with the pre-4.6 pattern: markers but no corners.
    with pytest.raises(BoardNotFoundError, match="legacy_pattern"):
        calibrate(
            samples[:4],
            mode="eye_in_hand",
            board=BoardSpec(legacy_pattern=True),
            intrinsics=scenario.intrinsics,
            output=output,
        )
    assert not output.exists()


def test_nan_poses_are_refused_everywhere(eye_in_hand: Captured, tmp_path: Path) -> None:
    scenario, samples = eye_in_hand.scenario, eye_in_hand.samples
    nan_pose = samples[0].T_base_flange.copy()
    nan_pose[1, 3] = np.nan
    with pytest.raises(InvalidSampleError, match="NaN"):
        CalibrationSample(samples[0].image, nan_pose)
    # A pose that became NaN after construction (arrays are mutable) is caught by calibrate.
    broken = [CalibrationSample(s.image, s.T_base_flange.copy(), s.stamp) for s in samples[:6]]
    broken[3].T_base_flange[0, 0] = np.nan
    output = tmp_path / "out.yaml"
    with pytest.raises(InvalidSampleError, match=r"sample 3 .*NaN"):
        calibrate(
            broken, mode="eye_in_hand", board=scenario.board, intrinsics=scenario.intrinsics, output=output
        )
    assert not output.exists()
    # A recording with a NaN pose names the entry.
    directory = record_samples(tmp_path / "rec", samples[:3])
    meta = json.loads((directory / "poses.json").read_text())
    meta["samples"][2]["T_base_flange"][2][3] = float("nan")
    (directory / "poses.json").write_text(json.dumps(meta))
    with pytest.raises(InvalidSampleError, match=r"entry 2: T_base_flange .*NaN"):
        load_samples(directory)
    with pytest.raises(InvalidSampleError, match=r"no poses\.json"):
        load_samples(tmp_path / "nowhere")


def test_images_that_do_not_match_the_intrinsics_are_refused(
    eye_in_hand: Captured,
) -> None:
    scenario, samples = eye_in_hand.scenario, eye_in_hand.samples
    small = [CalibrationSample(s.image[:240, :320], s.T_base_flange) for s in samples[:3]]
    with pytest.raises(InvalidSampleError, match="320 x 240 but the intrinsics are for 640 x 480"):
        calibrate(small, mode="eye_in_hand", board=scenario.board, intrinsics=scenario.intrinsics)
    with pytest.raises(InvalidSampleError, match="uint8"):
        CalibrationSample(samples[0].image.astype(np.float32), samples[0].T_base_flange)
    with pytest.raises(ValueError, match="unknown calibration mode"):
        calibrate(samples[:3], mode="eye_on_hand", board=scenario.board, intrinsics=scenario.intrinsics)  # type: ignore[arg-type]


def test_a_result_failing_its_checks_is_returned_but_never_written(
    eye_in_hand: Captured, tmp_path: Path
) -> None:
    scenario, samples = eye_in_hand.scenario, eye_in_hand.samples
    strict = SolverSettings(bootstrap_resamples=0, leave_one_out=False)  # confidence interval required
    result = calibrate(
        samples[:6], mode="eye_in_hand", board=scenario.board, intrinsics=scenario.intrinsics, settings=strict
    )
    assert not result.passed and "no bootstrap confidence interval" in result.failures[0]
    output = tmp_path / "out.yaml"
    with pytest.raises(QualityCheckError, match="refusing to write"):
        result.save(output)
    with pytest.raises(QualityCheckError):
        calibrate(
            samples[:6],
            mode="eye_in_hand",
            board=scenario.board,
            intrinsics=scenario.intrinsics,
            settings=strict,
            output=output,
        )
    assert not output.exists() and not list(tmp_path.iterdir())


def test_capture_checks_each_pose_before_moving_and_records_the_measured_pose(
    eye_in_hand: Captured,
) -> None:
    samples = eye_in_hand.samples
    targets = [s.T_base_flange for s in samples[:4]]
    low = targets[1].copy()
    low[2, 3] = 0.02  # flange 2 cm above the table
    targets[1] = low
    moved: list[np.ndarray] = []
    clock = iter(np.arange(100.0))

    def move_to(T: np.ndarray) -> None:
        moved.append(T)

    def measured() -> np.ndarray:
        T = moved[-1].copy()
        T[0, 3] += 1e-4  # the arm stops a little off the target
        return T

    report = capture_samples(
        targets,
        move_to=move_to,
        read_flange_pose=measured,
        capture_image=lambda: samples[len(moved) - 1].image,
        now=lambda: float(next(clock)),
        is_reachable=lambda T: not np.allclose(T, targets[3]),
    )
    assert [r.index for r in report.skipped] == [1, 3]
    assert "above the table" in report.skipped[0].reason and report.skipped[1].reason == "not reachable"
    assert len(moved) == 2 and len(report.samples) == 2
    np.testing.assert_allclose(report.samples[1].T_base_flange[0, 3], targets[2][0, 3] + 1e-4)
    assert report.samples[0].stamp < report.samples[1].stamp
