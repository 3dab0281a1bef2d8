"""Closed-form solvers and motion screening: conventions checked on exact data, refusals on bad motion."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from calibration import DegenerateMotionError, robot_side
from calibration.solvers import (
    HAND_EYE_METHODS,
    ROBOT_WORLD_METHODS,
    check_motion_diversity,
    closed_form_estimates,
    mean_transform,
    validate_transform,
)
from calibration.synthetic import (
    HandEyeScenario,
    exp_se3,
    eye_in_hand_scenario,
    eye_to_hand_scenario,
    scenario_poses,
)
from calibration.uncertainty import deviation
from hardware.transforms import make_transform

MakeScenario = Callable[[], HandEyeScenario]


@pytest.mark.parametrize("make_scenario", [eye_in_hand_scenario, eye_to_hand_scenario])
def test_every_valid_method_recovers_the_exact_mount(make_scenario: MakeScenario) -> None:
    """On noise-free board poses each method returns the true X and Y or is flagged: this pins the
    argument conventions of both OpenCV entry points in both modes."""
    scenario = make_scenario()
    poses = scenario_poses(scenario, n_poses=8)
    P = [robot_side(scenario.mode, T) for T in poses]
    B = [scenario.T_cam_board(T) for T in poses]
    estimates = closed_form_estimates(P, B)
    assert [e.method for e in estimates] == [*HAND_EYE_METHODS, *ROBOT_WORLD_METHODS]
    valid = [e for e in estimates if e.valid]
    assert len(valid) >= 6, [(e.method, e.problem) for e in estimates]
    for estimate in valid:
        assert estimate.X is not None and estimate.Y is not None
        x_err, y_err = deviation(estimate.X, scenario.X), deviation(estimate.Y, scenario.Y)
        assert x_err.translation_mm < 1e-3 and x_err.rotation_deg < 1e-4, (estimate.method, x_err)
        assert y_err.translation_mm < 1e-3 and y_err.rotation_deg < 1e-4, (estimate.method, y_err)
        assert estimate.spread_mm < 1e-3
    if scenario.mode == "eye_in_hand":
        assert len(valid) == len(estimates)


def test_tsai_breakdown_near_a_half_turn_mount_is_caught() -> None:
    """The fixed camera's mount is a half turn from the base axes, where Tsai's parametrisation is
    singular: OpenCV returns a rigid but wrong transform, which must be flagged, not passed on."""
    scenario = eye_to_hand_scenario()
    poses = scenario_poses(scenario, n_poses=8)
    P = [robot_side(scenario.mode, T) for T in poses]
    B = [scenario.T_cam_board(T) for T in poses]
    estimates = {e.method: e for e in closed_form_estimates(P, B)}
    tsai = estimates["tsai"]
    assert tsai.X is not None and deviation(tsai.X, scenario.X).translation_mm > 10.0
    assert not tsai.valid and "inconsistent" in (tsai.problem or "")
    assert tsai.spread_mm > 50.0


def test_swapped_convention_does_not_recover_the_mount() -> None:
    """Feeding T_base_flange to an eye-to-hand problem (the classic mistake) must not look right."""
    scenario = eye_to_hand_scenario()
    poses = scenario_poses(scenario, n_poses=8)
    B = [scenario.T_cam_board(T) for T in poses]
    wrong = closed_form_estimates(poses, B)
    for estimate in wrong:
        if estimate.X is not None:
            assert deviation(estimate.X, scenario.X).translation_mm > 50.0


def test_validate_transform_flags_opencv_silent_identity_and_nan() -> None:
    assert validate_transform(np.eye(4)) is not None
    assert "identity" in (validate_transform(np.eye(4)) or "")
    bad = np.eye(4)
    bad[0, 3] = np.nan
    assert validate_transform(bad) is not None
    skew = np.eye(4)
    skew[0, 1] = 0.3
    assert "orthonormal" in (validate_transform(skew) or "")
    assert validate_transform(make_transform(translation=[0.06, 0.0, 0.04])) is None


def test_mean_transform_of_symmetric_perturbations_is_the_centre() -> None:
    centre = exp_se3(np.array([0.3, -0.2, 1.0, 0.1, 0.2, 0.3]))
    twist = np.array([0.05, 0.02, -0.03, 0.01, -0.02, 0.005])
    mean = mean_transform([centre @ exp_se3(twist), centre @ exp_se3(-twist)])
    err = deviation(mean, centre)
    assert err.translation_mm < 1e-6 * 1000 and err.rotation_deg < 0.01


def _rotations_about(axis: np.ndarray, angles_deg: list[float]) -> list[np.ndarray]:
    base = make_transform(translation=[0.5, 0.0, 0.4])
    out = []
    for k, angle in enumerate(angles_deg):
        T = base @ exp_se3(np.concatenate([axis * np.radians(angle), [0.01 * k, -0.02 * k, 0.005 * k]]))
        out.append(T)
    return out


def test_motions_about_one_axis_are_refused_with_the_axis_to_add() -> None:
    axis = np.array([0.0, 0.0, 1.0])
    poses = _rotations_about(axis, [0, 15, -20, 30, -10, 25])
    with pytest.raises(DegenerateMotionError, match="perpendicular") as info:
        check_motion_diversity(poses, frame="flange")
    message = str(info.value)
    assert "(+0.00, +0.00, +1.00)" in message or "(-0.00, -0.00, -1.00)" in message or "1.00)" in message
    assert "flange frame" in message


def test_pure_translations_are_refused() -> None:
    poses = [make_transform(translation=[0.5 + 0.02 * k, 0.01 * k, 0.4]) for k in range(6)]
    with pytest.raises(DegenerateMotionError, match="pure translations"):
        check_motion_diversity(poses, frame="flange")


def test_screening_counts_small_and_half_turn_pairs() -> None:
    poses = _rotations_about(np.array([1.0, 0.0, 0.0]), [0, 2, 30])
    poses += _rotations_about(np.array([0.0, 1.0, 0.0]), [25])
    poses.append(poses[0] @ exp_se3(np.array([0.0, 0.0, np.radians(179.0), 0.0, 0.0, 0.0])))
    screen = check_motion_diversity(poses, frame="flange")
    assert screen.pairs == 10
    assert screen.small >= 1  # poses 0 and 1 differ by 2 deg
    assert screen.half_turn >= 1  # the last pose is a half turn from the first
    assert screen.half_turn_views  # some view is set aside for the closed forms
    assert screen.axis_spread_deg > 10.0
