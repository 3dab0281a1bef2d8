"""Accuracy in simulation with realistic noise: D435 intrinsics, 0.3 px corner noise, robot pose noise
0.1 mm / 0.01 deg per axis, 20 generated poses. Projected corners keep these tests fast; the image path
is covered in test_session.py."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from calibration.pipeline import SolverSettings, solve_hand_eye
from calibration.samples import BoardObservation
from calibration.synthetic import (
    HandEyeScenario,
    exp_se3,
    eye_in_hand_scenario,
    eye_to_hand_scenario,
    make_observations,
    scenario_poses,
)
from calibration.uncertainty import deviation
from hardware.transforms import pose_to_matrix

MakeScenario = Callable[[], HandEyeScenario]
FAST = SolverSettings(bootstrap_resamples=0, leave_one_out=False)
SEEDS = range(12)  # fixed draws: enough that the comparison reflects the methods, not luck


def observe(scenario: HandEyeScenario, poses: list[np.ndarray], seed: int) -> list[BoardObservation]:
    return make_observations(
        scenario,
        poses,
        corner_noise_px=0.3,
        translation_sigma=1e-4,
        rotation_sigma=np.radians(0.01),
        rng=np.random.default_rng(seed),
    )


@pytest.mark.parametrize("make_scenario", [eye_in_hand_scenario, eye_to_hand_scenario])
def test_mount_within_1mm_and_0_1deg_and_better_than_every_closed_form(make_scenario: MakeScenario) -> None:
    """Per noise draw: within the bounds, and within 3 predicted sigmas (the accuracy figure is honest).
    Over the draws: lower RMS error than each OpenCV closed form on the same data, in translation and
    in rotation."""
    scenario = make_scenario()
    poses = scenario_poses(scenario, n_poses=20)
    ours: list[tuple[float, float]] = []
    closed: dict[str, list[tuple[float, float]]] = {}
    for seed in SEEDS:
        result = solve_hand_eye(
            observe(scenario, poses, seed),
            mode=scenario.mode,
            board=scenario.board,
            intrinsics=scenario.intrinsics,
            settings=FAST,
        )
        error = deviation(result.X, scenario.X)
        assert error.translation_mm <= 1.0 and error.rotation_deg <= 0.1, (seed, error)
        assert error.translation_mm <= 3.0 * float(np.linalg.norm(result.sigma_translation_mm))
        assert error.rotation_deg <= 3.0 * float(np.linalg.norm(result.sigma_rotation_deg))
        assert len(result.views) == 20 and not result.rejected
        assert 0.27 < result.corner_sigma_px < 0.33  # estimated from the PnP residuals
        ours.append((error.translation_mm, error.rotation_deg))
        for report in result.closed_form:
            if report.valid and report.position is not None and report.quat_xyzw is not None:
                e = deviation(pose_to_matrix(report.position, report.quat_xyzw), scenario.X)
                closed.setdefault(report.method, []).append((e.translation_mm, e.rotation_deg))
    rms_ours = np.sqrt(np.mean(np.square(ours), axis=0))
    complete = {m: np.sqrt(np.mean(np.square(v), axis=0)) for m, v in closed.items() if len(v) == len(SEEDS)}
    assert len(complete) >= 6
    best_translation = min(v[0] for v in complete.values())
    best_rotation = min(v[1] for v in complete.values())
    assert rms_ours[0] < best_translation, (rms_ours, complete)
    assert rms_ours[1] < best_rotation, (rms_ours, complete)


def test_robust_loss_gives_the_same_accuracy() -> None:
    scenario = eye_to_hand_scenario()
    observations = observe(scenario, scenario_poses(scenario, n_poses=12), seed=5)
    robust = SolverSettings(bootstrap_resamples=0, leave_one_out=False, loss="soft_l1")
    result = solve_hand_eye(
        observations,
        mode=scenario.mode,
        board=scenario.board,
        intrinsics=scenario.intrinsics,
        settings=robust,
    )
    error = deviation(result.X, scenario.X)
    assert error.translation_mm <= 1.0 and error.rotation_deg <= 0.1, error


def test_result_does_not_depend_on_sample_order() -> None:
    scenario = eye_in_hand_scenario()
    observations = observe(scenario, scenario_poses(scenario, n_poses=12), seed=7)
    order = np.random.default_rng(0).permutation(len(observations))
    a = solve_hand_eye(
        observations, mode=scenario.mode, board=scenario.board, intrinsics=scenario.intrinsics, settings=FAST
    )
    b = solve_hand_eye(
        [observations[i] for i in order],
        mode=scenario.mode,
        board=scenario.board,
        intrinsics=scenario.intrinsics,
        settings=FAST,
    )
    # Compared element-wise: an angle from arccos cannot resolve differences below about 2e-6 deg.
    np.testing.assert_allclose(a.X, b.X, atol=1e-9)


def test_a_view_with_a_wrong_robot_pose_is_rejected_and_reported() -> None:
    """One flange pose recorded 8 mm / 0.5 deg off (e.g. read before the arm settled)."""
    scenario = eye_in_hand_scenario()
    observations = observe(scenario, scenario_poses(scenario, n_poses=15), seed=3)
    bad = observations[6]
    # Off by a 0.5 deg turn about the base y axis plus an 8 mm shift along base x.
    shifted = exp_se3(np.array([0.0, np.radians(0.5), 0.0, 0.008, 0.0, 0.0])) @ bad.T_base_flange
    observations[6] = BoardObservation(T_base_flange=shifted, detection=bad.detection, stamp=bad.stamp)
    result = solve_hand_eye(
        observations, mode=scenario.mode, board=scenario.board, intrinsics=scenario.intrinsics, settings=FAST
    )
    assert [r.index for r in result.rejected] == [6]
    assert "flange pose needed a" in result.rejected[0].reason
    assert 6 not in [v.index for v in result.views]
    error = deviation(result.X, scenario.X)
    assert error.translation_mm <= 1.0 and error.rotation_deg <= 0.1


def test_uncertainty_figures_are_computed_and_cover_the_error() -> None:
    scenario = eye_to_hand_scenario()
    observations = observe(scenario, scenario_poses(scenario, n_poses=12), seed=11)
    settings = SolverSettings(bootstrap_resamples=12, leave_one_out=True, seed=5)
    result = solve_hand_eye(
        observations,
        mode=scenario.mode,
        board=scenario.board,
        intrinsics=scenario.intrinsics,
        settings=settings,
    )
    error = deviation(result.X, scenario.X)
    ci, loo = result.confidence, result.leave_one_out
    assert ci is not None and loo is not None
    assert ci.resamples == 12 and ci.failed == 0 and ci.level == 0.95
    # Intervals are of the size the noise implies: not zero, and not uselessly wide.
    assert 0.05 < ci.translation_mm < 1.5 and 0.005 < ci.rotation_deg < 0.2
    assert error.translation_mm < 2.0 * ci.translation_mm
    lower, upper = np.asarray(ci.translation_lower_mm), np.asarray(ci.translation_upper_mm)
    truth_mm = scenario.X[:3, 3] * 1000.0
    assert (lower - 0.5 < truth_mm).all() and (truth_mm < upper + 0.5).all()
    assert len(loo.translation_mm) == 12 and 0.0 < loo.max_translation_mm < 1.0
    assert 0 <= loo.most_influential_view < 12
    assert result.passed, result.failures
    # Per-view residuals and robot-pose corrections are of the size of the stated noises.
    assert all(0.15 < v.rms_px < 0.5 for v in result.views)
    assert all(v.correction_mm < 0.6 and v.correction_deg < 0.06 for v in result.views)
