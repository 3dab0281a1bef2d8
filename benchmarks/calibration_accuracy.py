"""Hand-eye accuracy against ground truth: the joint refinement versus every OpenCV closed form.

Synthetic cell (D435 640 x 480 intrinsics, the default ChArUco board, robot pose noise 0.1 mm / 0.01 deg
per axis), projected corners with Gaussian noise, poses from ``calibration.poses.generate_poses``. Prints
one markdown table: median translation error (mm) / median rotation error (deg) over the trials, versus
the number of poses at 0.3 px corner noise and versus the corner noise at 20 poses.

Run: ``python benchmarks/calibration_accuracy.py [--trials 10]`` (not part of the test suite).
"""

from __future__ import annotations

import argparse
from typing import NamedTuple

import numpy as np

from calibration.pipeline import SolverSettings, solve_hand_eye
from calibration.solvers import HAND_EYE_METHODS, ROBOT_WORLD_METHODS
from calibration.synthetic import (
    HandEyeScenario,
    eye_in_hand_scenario,
    eye_to_hand_scenario,
    make_observations,
    scenario_poses,
)
from calibration.uncertainty import deviation
from hardware.transforms import pose_to_matrix


class Trial(NamedTuple):
    """One method's error in one noise draw."""

    translation_mm: float
    rotation_deg: float
    flagged: bool


METHODS = ["ours", *HAND_EYE_METHODS, *ROBOT_WORLD_METHODS]
# Views are kept whatever their RMS so that the noise sweep measures the solvers, not the view filter.
SETTINGS = SolverSettings(
    bootstrap_resamples=0, leave_one_out=False, reject_outliers=False, max_view_rms_px=10.0
)


def errors(scenario: HandEyeScenario, n_poses: int, noise_px: float, trials: int) -> dict[str, list[Trial]]:
    """Per-method errors over ``trials`` noise draws."""
    poses = scenario_poses(scenario, n_poses=n_poses)
    out: dict[str, list[Trial]] = {m: [] for m in METHODS}
    for trial in range(trials):
        observations = make_observations(
            scenario,
            poses,
            corner_noise_px=noise_px,
            translation_sigma=1e-4,
            rotation_sigma=np.radians(0.01),
            rng=np.random.default_rng(1000 * n_poses + trial),
        )
        result = solve_hand_eye(
            observations,
            mode=scenario.mode,
            board=scenario.board,
            intrinsics=scenario.intrinsics,
            settings=SETTINGS,
        )
        error = deviation(result.X, scenario.X)
        out["ours"].append(Trial(error.translation_mm, error.rotation_deg, flagged=False))
        for report in result.closed_form:
            if report.position is None or report.quat_xyzw is None:
                out[report.method].append(Trial(float("inf"), float("inf"), flagged=True))
                continue
            error = deviation(pose_to_matrix(report.position, report.quat_xyzw), scenario.X)
            out[report.method].append(
                Trial(error.translation_mm, error.rotation_deg, flagged=not report.valid)
            )
    return out


def cell(values: list[Trial]) -> str:
    """Median translation / rotation error; a star counts the trials in which the pipeline flagged the
    method's output as unusable (its raw OpenCV answer is still scored)."""
    flagged = sum(v.flagged for v in values)
    mark = f" *{flagged}" if flagged else ""
    translation = np.median([v.translation_mm for v in values])
    rotation = np.median([v.rotation_deg for v in values])
    return f"{translation:.3f} / {rotation:.4f}{mark}"


def main() -> None:
    """Print the accuracy table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=10)
    args = parser.parse_args()
    conditions = [(n, 0.3) for n in (5, 10, 20, 40)] + [(20, s) for s in (0.1, 0.5, 1.0)]
    print(
        f"Median error, translation mm / rotation deg, over {args.trials} trials per row "
        "(*k: output flagged as inconsistent in k trials and not used by the pipeline).\n"
    )
    print("| mode | poses | corner noise (px) | " + " | ".join(METHODS) + " |")
    print("|" + "---|" * (3 + len(METHODS)))
    for scenario in (eye_in_hand_scenario(), eye_to_hand_scenario()):
        for n_poses, noise in conditions:
            results = errors(scenario, n_poses, noise, args.trials)
            row = " | ".join(cell(results[m]) for m in METHODS)
            print(f"| {scenario.mode} | {n_poses} | {noise} | {row} |", flush=True)


if __name__ == "__main__":
    main()
