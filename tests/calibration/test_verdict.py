"""PASS or FAIL of a calibration: each figure against its threshold, with and without a ground truth."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from calibration.pipeline import SolverSettings, solve_hand_eye
from calibration.result import HandEyeResult
from calibration.synthetic import HandEyeScenario, eye_in_hand_scenario, make_observations, scenario_poses
from calibration.verdict import Thresholds, judge
from hardware.transforms import make_transform


@pytest.fixture(scope="module")
def solved() -> tuple[HandEyeScenario, HandEyeResult]:
    scenario = eye_in_hand_scenario()
    observations = make_observations(
        scenario,
        scenario_poses(scenario, n_poses=8),
        corner_noise_px=0.3,
        translation_sigma=1e-4,
        rotation_sigma=np.radians(0.01),
        rng=np.random.default_rng(0),
    )
    result = solve_hand_eye(
        observations,
        mode="eye_in_hand",
        board=scenario.board,
        intrinsics=scenario.intrinsics,
        settings=SolverSettings(bootstrap_resamples=6),
    )
    return scenario, result


def test_against_the_true_mount_the_error_is_judged_with_its_uncertainty(
    solved: tuple[HandEyeScenario, HandEyeResult],
) -> None:
    scenario, result = solved
    verdict = judge(result, Thresholds(), true_mount=scenario.X)
    assert verdict.passed, verdict.lines()
    names = [f.name for f in verdict.figures]
    assert names == [
        "reprojection RMS",
        "translation error",
        "rotation error",
        "held-out translation",
        "held-out rotation",
    ]
    translation = verdict.figures[1]
    assert translation.threshold == 2.0 and translation.unit == "mm"
    assert result.confidence is not None and translation.uncertainty == result.confidence.translation_mm
    line = translation.text()
    assert line.startswith("translation error ") and " +/- " in line
    assert line.endswith("(threshold 2 mm): PASS")
    assert verdict.lines()[-1] == "verdict: PASS"


def test_a_mount_off_the_truth_fails_on_the_figure_that_is_off(
    solved: tuple[HandEyeScenario, HandEyeResult],
) -> None:
    scenario, result = solved
    truth = scenario.X @ make_transform(translation=[0.003, 0.0, 0.0])  # 3 mm from what was solved
    verdict = judge(result, Thresholds(), true_mount=truth)
    failed = [f.name for f in verdict.figures if not f.passed]
    assert failed == ["translation error"]
    assert not verdict.passed and verdict.lines()[-1] == "verdict: FAIL"
    assert verdict.to_dict()["figures"][1]["passed"] is False


def test_without_a_ground_truth_the_bootstrap_radius_is_judged(
    solved: tuple[HandEyeScenario, HandEyeResult],
) -> None:
    _, result = solved
    assert result.confidence is not None
    radius = result.confidence.translation_mm
    verdict = judge(result, Thresholds(max_translation_mm=radius * 0.5))
    translation = verdict.figures[1]
    assert translation.name == "translation uncertainty" and translation.value == radius
    assert translation.uncertainty is None and "no ground truth" in translation.text()
    assert not verdict.passed
    assert judge(result, Thresholds(max_translation_mm=radius * 2)).passed


def test_no_confidence_interval_fails_and_the_solve_s_own_failures_count(
    solved: tuple[HandEyeScenario, HandEyeResult],
) -> None:
    _, result = solved
    bare = dataclasses.replace(result, confidence=None, failures=("no bootstrap confidence interval",))
    verdict = judge(bare, Thresholds())
    assert math.isinf(verdict.figures[1].value) and not verdict.figures[1].passed
    assert verdict.to_dict()["figures"][1]["value"] is None  # JSON has no infinity
    assert "quality check failed: no bootstrap confidence interval" in verdict.lines()
    assert not verdict.passed


def test_thresholds_must_be_positive() -> None:
    with pytest.raises(ValueError):
        Thresholds(max_rotation_deg=0.0)
