"""Lens distortion: OpenCV's 5 coefficients and the D435's inverse Brown-Conrady, inverted exactly, and a
distorted camera calibrated as well as a pinhole one on the same noise draws."""

from __future__ import annotations

import numpy as np
import pytest

from calibration.lens import LensDistortion, distort, undistort
from calibration.pipeline import SolverSettings, solve_hand_eye
from calibration.synthetic import d435_intrinsics, eye_in_hand_scenario, make_observations, scenario_poses
from calibration.uncertainty import deviation

# A wide-angle lens's size of distortion: corners at the image edge move by about 10 px.
LENS = (0.12, -0.25, 0.001, -0.0015, 0.1)
FAST = SolverSettings(bootstrap_resamples=0, leave_one_out=False)


@pytest.mark.parametrize("model", ["opencv", "inverse_brown_conrady"])
def test_undistort_inverts_distort(model: str) -> None:
    k = d435_intrinsics()
    lens = LensDistortion(model=model, coefficients=LENS)  # type: ignore[arg-type]
    uv = np.random.default_rng(0).uniform([0, 0], [k.width, k.height], (200, 2))
    moved = distort(uv, k, lens)
    assert np.abs(moved - uv).max() > 5.0  # the lens really moves points
    np.testing.assert_allclose(undistort(moved, k, lens), uv, atol=1e-6)


@pytest.mark.parametrize("model", ["opencv", "inverse_brown_conrady"])
def test_a_distorted_camera_calibrates_as_well_as_an_undistorted_one(model: str) -> None:
    scenario = eye_in_hand_scenario()
    poses = scenario_poses(scenario, n_poses=15)
    lens = LensDistortion(model=model, coefficients=LENS)  # type: ignore[arg-type]
    errors: dict[str, list[tuple[float, float]]] = {"pinhole": [], "distorted": [], "ignored": []}
    for seed in range(4):
        for name, through, told in (
            ("pinhole", None, None),
            ("distorted", lens, lens),
            ("ignored", lens, None),
        ):
            observations = make_observations(
                scenario,
                poses,
                corner_noise_px=0.3,
                translation_sigma=1e-4,
                rotation_sigma=float(np.radians(0.01)),
                rng=np.random.default_rng(seed),
                distortion=through,
            )
            settings = FAST if name != "ignored" else FAST.model_copy(update={"max_view_rms_px": 50.0})
            result = solve_hand_eye(
                observations,
                mode="eye_in_hand",
                board=scenario.board,
                intrinsics=scenario.intrinsics,
                settings=settings,
                distortion=told,
            )
            assert result.distortion == told  # the file says which lens the corners were solved through
            e = deviation(result.X, scenario.X)
            errors[name].append((e.translation_mm, e.rotation_deg))
            if name == "distorted":
                assert result.rms_px is not None and result.rms_px < 0.5
    rms = {name: np.sqrt(np.mean(np.square(v), axis=0)) for name, v in errors.items()}
    # Same noise draws: the distorted camera's error is within 25 % (plus 0.05 mm / 0.005 deg) of the
    # pinhole camera's; ignoring the distortion is far worse, so the comparison can fail.
    assert rms["distorted"][0] <= 1.25 * rms["pinhole"][0] + 0.05, rms
    assert rms["distorted"][1] <= 1.25 * rms["pinhole"][1] + 0.005, rms
    assert rms["ignored"][0] > 3 * rms["distorted"][0], rms
