"""Automatic pose generation (in view, reachable, above the table, diverse) and poses files."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from calibration import PoseGenerationError, robot_side
from calibration.detect import project_points
from calibration.poses import PoseGenerationConfig, check_pose, generate_poses, load_poses, save_poses
from calibration.solvers import check_motion_diversity
from calibration.synthetic import (
    HandEyeScenario,
    eye_in_hand_scenario,
    eye_to_hand_scenario,
    rizon4_workspace_sphere,
    scenario_poses,
)
from hardware.transforms import invert, make_transform, rotation_angle

MakeScenario = Callable[[], HandEyeScenario]


@pytest.mark.parametrize("make_scenario", [eye_in_hand_scenario, eye_to_hand_scenario])
def test_generated_poses_keep_the_board_in_view_and_are_diverse(make_scenario: MakeScenario) -> None:
    scenario = make_scenario()
    poses = scenario_poses(scenario, n_poses=20)
    assert len(poses) == 20
    corners = scenario.board.object_points()
    tilts, distances = [], []
    for T in poses:
        assert rizon4_workspace_sphere(T)
        assert T[2, 3] > 0.05  # flange above the table
        # Planned with a nominal mount 1 cm / 2 deg off the truth, the board must still be fully in view.
        B = scenario.T_cam_board(T)
        uv = project_points(corners, B, scenario.intrinsics)
        assert (uv >= 0).all() and (uv[:, 0] < 640).all() and (uv[:, 1] < 480).all()
        tilts.append(np.degrees(rotation_angle(B[:3, :3], np.eye(3))))
        distances.append(float(np.linalg.norm(B[:3, 3] + B[:3, :3] @ scenario.board.center)))
    assert max(tilts) > 30.0  # large rotations, but not beyond the configured tilt and roll
    assert max(tilts) < 60.0
    assert min(distances) < 0.36 and max(distances) > 0.44
    screen = check_motion_diversity([robot_side(scenario.mode, T) for T in poses], frame="any")
    assert screen.axis_spread_deg > 60.0
    assert screen.informative >= 150


def test_generation_is_deterministic_per_seed() -> None:
    scenario = eye_in_hand_scenario()
    a = scenario_poses(scenario, n_poses=6, seed=3)
    b = scenario_poses(scenario, n_poses=6, seed=3)
    c = scenario_poses(scenario, n_poses=6, seed=4)
    np.testing.assert_array_equal(np.stack(a), np.stack(b))
    assert not np.allclose(np.stack(a), np.stack(c))


def test_reachability_is_asked_for_every_kept_pose_and_refusal_is_reported() -> None:
    scenario = eye_in_hand_scenario()
    asked: list[np.ndarray] = []

    def only_left_half(T: np.ndarray) -> bool:
        asked.append(T)
        return bool(T[1, 3] > -0.12)

    poses = generate_poses(
        mode=scenario.mode,
        board=scenario.board,
        intrinsics=scenario.intrinsics,
        X_guess=scenario.X,
        Y_guess=scenario.Y,
        config=PoseGenerationConfig(n_poses=8),
        is_reachable=only_left_half,
    )
    assert all(T[1, 3] > -0.12 for T in poses)
    assert any(T[1, 3] <= -0.12 for T in asked)
    with pytest.raises(PoseGenerationError, match="not reachable"):
        generate_poses(
            mode=scenario.mode,
            board=scenario.board,
            intrinsics=scenario.intrinsics,
            X_guess=scenario.X,
            Y_guess=scenario.Y,
            is_reachable=lambda T: False,
        )


def test_table_clearance_counts_flange_mounted_points() -> None:
    scenario = eye_in_hand_scenario()
    tool_tip = np.array([0.0, 0.0, 0.36])  # a long tool below the flange

    def lowest_tip(poses: list[np.ndarray]) -> float:
        return min(float(T[2, :3] @ tool_tip + T[2, 3]) for T in poses)

    common = dict(
        mode=scenario.mode,
        board=scenario.board,
        intrinsics=scenario.intrinsics,
        X_guess=scenario.X,
        Y_guess=scenario.Y,
        config=PoseGenerationConfig(n_poses=12),
    )
    free = generate_poses(**common)  # type: ignore[arg-type]
    guarded = generate_poses(**common, extra_points_flange=[tool_tip])  # type: ignore[arg-type]
    assert lowest_tip(free) < 0.05  # the check has something to do
    assert lowest_tip(guarded) >= 0.05
    with pytest.raises(PoseGenerationError, match="too close to the table"):
        generate_poses(**common, extra_points_flange=[[0.0, 0.0, 0.6]])  # type: ignore[arg-type]
    T = make_transform(np.diag([1.0, -1.0, -1.0]), [0.5, 0.0, 0.3])
    tcp = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.2]])
    assert check_pose(T, is_reachable=None, table_height=0.0, min_clearance=0.05, points_flange=tcp) is None
    reason = check_pose(T, is_reachable=None, table_height=0.08, min_clearance=0.05, points_flange=tcp)
    assert reason is not None and "above the table" in reason
    nan = T.copy()
    nan[0, 3] = np.nan
    assert "NaN" in (
        check_pose(nan, is_reachable=None, table_height=0.0, min_clearance=0.0, points_flange=tcp) or ""
    )


def test_eye_to_hand_keeps_the_board_corners_above_the_table() -> None:
    scenario = eye_to_hand_scenario()
    poses = scenario_poses(scenario, n_poses=10)
    corners = scenario.board.object_points() @ scenario.Y[:3, :3].T + scenario.Y[:3, 3]
    for T in poses:
        assert (corners @ T[2, :3] + T[2, 3]).min() > 0.05
        # The board faces the camera: its printed side (-z of the board) points towards the camera.
        T_base_board = T @ scenario.Y
        to_camera = scenario.X[:3, 3] - T_base_board[:3, 3]
        assert to_camera @ -T_base_board[:3, 2] > 0


def test_pose_generation_config_refuses_impossible_settings() -> None:
    with pytest.raises(ValidationError, match="exceeds max_distance"):
        PoseGenerationConfig(min_distance=0.6, max_distance=0.4)
    with pytest.raises(ValidationError, match="n_poses"):
        PoseGenerationConfig(n_poses=2)
    with pytest.raises(ValidationError, match="max_tilt_deg"):
        PoseGenerationConfig(max_tilt_deg=80.0)


@pytest.mark.parametrize("suffix", [".json", ".yaml"])
def test_poses_file_round_trip(tmp_path: Path, suffix: str) -> None:
    poses = scenario_poses(eye_in_hand_scenario(), n_poses=5)
    path = tmp_path / f"poses{suffix}"
    save_poses(path, poses)
    loaded = load_poses(path)
    np.testing.assert_allclose(np.stack(loaded), np.stack(poses), atol=1e-12)


def test_poses_file_with_matrices_and_bad_entries(tmp_path: Path) -> None:
    good = tmp_path / "m.yaml"
    good.write_text("poses:\n  - T_base_flange: [[1,0,0,0.5],[0,-1,0,0],[0,0,-1,0.4],[0,0,0,1]]\n")
    np.testing.assert_allclose(load_poses(good)[0], make_transform(np.diag([1.0, -1, -1]), [0.5, 0, 0.4]))
    bad = tmp_path / "bad.yaml"
    bad.write_text("poses:\n  - {position: [0.5, 0, 0.4]}\n")
    with pytest.raises(ValueError, match="pose 0 needs 'position'"):
        load_poses(bad)
    skew = tmp_path / "skew.yaml"
    skew.write_text("poses:\n  - T_base_flange: [[2,0,0,0.5],[0,1,0,0],[0,0,1,0.4],[0,0,0,1]]\n")
    with pytest.raises(ValueError, match="pose 0 is not a rigid transform"):
        load_poses(skew)
    empty = tmp_path / "empty.yaml"
    empty.write_text("frame: base\n")
    with pytest.raises(ValueError, match="non-empty 'poses' list"):
        load_poses(empty)
    assert invert(load_poses(good)[0]) @ load_poses(good)[0] == pytest.approx(np.eye(4))
