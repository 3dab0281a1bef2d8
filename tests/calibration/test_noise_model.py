"""The error model's per-view target-pose noise: estimated from the views, honest intervals under both
noise kinds, and designs refused before solving when their motions cannot reach the limits."""

from __future__ import annotations

import numpy as np
import pytest

from calibration import DegenerateMotionError
from calibration.design import predict_planned
from calibration.pipeline import SolverSettings, solve_hand_eye
from calibration.samples import BoardObservation
from calibration.synthetic import (
    HandEyeScenario,
    eye_in_hand_scenario,
    eye_to_hand_scenario,
    make_observations,
    scenario_poses,
)
from calibration.uncertainty import BootstrapInterval, combine, deviation

TARGET = (float(np.radians(0.15)), 0.001)  # per axis, about the board centre


def observe(
    scenario: HandEyeScenario, poses: list[np.ndarray], seed: int, target: tuple[float, float]
) -> list[BoardObservation]:
    return make_observations(
        scenario,
        poses,
        corner_noise_px=0.3,
        translation_sigma=1e-4,
        rotation_sigma=float(np.radians(0.01)),
        rng=np.random.default_rng(seed),
        target_sigma=target,
    )


def test_the_target_pose_noise_is_estimated_from_the_views() -> None:
    scenario = eye_in_hand_scenario()
    poses = scenario_poses(scenario, n_poses=20)
    settings = SolverSettings(bootstrap_resamples=0, leave_one_out=False)
    solve = {"mode": scenario.mode, "board": scenario.board, "intrinsics": scenario.intrinsics}
    noisy = solve_hand_eye(observe(scenario, poses, 0, TARGET), settings=settings, **solve)  # type: ignore[arg-type]
    assert 0.11 < noisy.target_noise_deg < 0.19 and 0.7 < noisy.target_noise_mm < 1.3
    clean = solve_hand_eye(observe(scenario, poses, 0, (0.0, 0.0)), settings=settings, **solve)  # type: ignore[arg-type]
    assert clean.target_noise_deg < 0.02 and clean.target_noise_mm < 0.1  # the corners explain the scatter


def test_the_headline_radius_is_the_models_unless_estimated_target_noise_dominates_it() -> None:
    boot = BootstrapInterval(0.95, 100, 0, 0.5, 0.05, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    model = {"gauss_newton_translation_mm": 0.3, "gauss_newton_rotation_deg": 0.08}
    noise = {"target_noise_deg": 0.0, "target_noise_mm": 0.0}
    corners = combine(boot, target_noise_share=(0.2, 0.1), **model, **noise)
    assert (corners.translation_mm, corners.rotation_deg) == (0.3, 0.08)  # a wider bootstrap is not taken
    assert corners.basis.startswith("translation: Gauss-Newton (target-pose noise 20% of its variance)")
    target = combine(boot, target_noise_share=(0.9, 0.5), **model, **noise)
    assert (target.translation_mm, target.rotation_deg) == (0.5, 0.08)  # the wider of the two
    assert (
        "translation: bootstrap (the wider" in target.basis
        and "rotation: Gauss-Newton (the wider" in target.basis
    )


@pytest.mark.parametrize("make_scenario", [eye_in_hand_scenario, eye_to_hand_scenario])
def test_the_95_percent_radius_covers_the_truth_under_target_pose_noise(make_scenario: object) -> None:
    """10 poses, 12 fixed draws: the radius covers the true error in at least 10 of them, and is not
    uselessly wide (the error reaches a third of it in at least a quarter of them)."""
    scenario = make_scenario()  # type: ignore[operator]
    poses = scenario_poses(scenario, n_poses=10)
    settings = SolverSettings(bootstrap_resamples=30, leave_one_out=False)
    covered, tight = np.zeros(2), np.zeros(2)
    for seed in range(12):
        result = solve_hand_eye(
            observe(scenario, poses, seed, TARGET),
            mode=scenario.mode,
            board=scenario.board,
            intrinsics=scenario.intrinsics,
            settings=settings,
        )
        ci, error = result.confidence, deviation(result.X, scenario.X)
        assert ci is not None and ci.translation_mm >= ci.gauss_newton_translation_mm
        ratio = np.array([error.translation_mm / ci.translation_mm, error.rotation_deg / ci.rotation_deg])
        covered += ratio <= 1.0
        tight += ratio >= 1 / 3
    assert (covered >= 10).all(), covered
    assert (tight >= 3).all(), tight


def test_narrow_motion_is_refused_before_solving_with_the_rotations_to_add() -> None:
    scenario = eye_in_hand_scenario()
    poses = scenario_poses(scenario, n_poses=20, max_angle_deg=4.0)  # tilts and rolls under 4 deg
    lines: list[str] = []
    with pytest.raises(DegenerateMotionError) as refused:
        solve_hand_eye(
            observe(scenario, poses, 0, (0.0, 0.0)),
            mode=scenario.mode,
            board=scenario.board,
            intrinsics=scenario.intrinsics,
            progress=lines.append,
        )
    message = str(refused.value)
    assert "predicted to reach only" in message and "before solving" in message
    assert "Add poses rotated by 15-30 deg about (" in message and "in the flange frame" in message
    assert len(lines) == 1 and lines[0].startswith("20 views screened")  # no fit, no bootstrap ran
    # Solved anyway, the design shows why: far from the error a normal design reaches.
    unscreened = SolverSettings(screen_design=False, bootstrap_resamples=0, leave_one_out=False)
    narrow = solve_hand_eye(
        observe(scenario, poses, 0, (0.0, 0.0)),
        mode=scenario.mode,
        board=scenario.board,
        intrinsics=scenario.intrinsics,
        settings=unscreened,
    )
    assert narrow.motion.predicted_translation_mm > 2.0
    assert narrow.motion.largest_rotation_deg < 12.0


@pytest.mark.parametrize("make_scenario", [eye_in_hand_scenario, eye_to_hand_scenario])
def test_planned_poses_are_judged_before_the_robot_moves(make_scenario: object) -> None:
    scenario = make_scenario()  # type: ignore[operator]
    settings = SolverSettings()
    plan = {
        "mode": scenario.mode,
        "board": scenario.board,
        "intrinsics": scenario.intrinsics,
        "X_guess": scenario.X,
        "Y_guess": scenario.Y,
        "target_noise": settings.target_noise.sigma(),
        "robot": settings.robot_noise.sigma(),
    }
    limits = {"max_translation_mm": 2.0, "max_rotation_deg": 0.2}
    good = predict_planned(poses=scenario_poses(scenario, n_poses=10), **plan)  # type: ignore[arg-type]
    assert good.problem(**limits) is None and good.translation_mm < 1.0
    narrow = predict_planned(poses=scenario_poses(scenario, n_poses=20, max_angle_deg=4.0), **plan)  # type: ignore[arg-type]
    message = narrow.problem(**limits)
    assert message is not None and "Add poses rotated by 15-30 deg about" in message
    assert narrow.translation_mm > 3 * good.translation_mm
