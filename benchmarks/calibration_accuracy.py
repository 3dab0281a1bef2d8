"""Hand-eye accuracy against ground truth: our solve versus every OpenCV closed form on identical data,
and how often our reported 95 % interval covers the true error.

Synthetic cell (D435 640 x 480 intrinsics, the default ChArUco board, robot pose noise 0.1 mm / 0.01 deg
per axis), corners projected from poses of ``calibration.poses.generate_poses``. Two noise models:

- ``corner``: 0.3 px Gaussian corner noise only;
- ``target``: the same plus per-view target-pose noise of 0.15 deg / 1.0 mm per axis about the board
  centre (a detection at distance, blur, a slightly bent board: an error all corners of a view share).

Rows: 10 / 20 / 40 poses; 1 outlier in 10 and 2 in 20 (a view whose board pose is off by 5 deg about its
centre); narrow motion (20 poses, tilts and rolls under 4 deg), which our solve refuses before solving
(column ``refused``) and is then solved with the design screen off so its error can be compared. Each
row: median translation / rotation error of ours and of the best OpenCV method for that figure (its raw
answer, whatever our pipeline made of it), and the share of seeds in which our reported 95 % radius
(``HandEyeResult.confidence``) covers the true error, in translation and rotation. A final line times one
20-view solve with leave-one-out and 100 bootstrap resamples against all seven closed forms.

Run: ``python benchmarks/calibration_accuracy.py [--seeds 20] [--jobs 2] [--seed-offset 0] [--noise target]``
(not part of the test suite); ``--seed-offset`` draws other seeds for the same rows, to check a figure
on data it was not looked at on.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import NamedTuple

import numpy as np

from calibration import CalibrationError, DegenerateMotionError
from calibration.pipeline import SolverSettings, calibrate, solve_hand_eye
from calibration.samples import BoardObservation, detect_samples
from calibration.solvers import closed_form_estimates
from calibration.synthetic import (
    HandEyeScenario,
    exp_se3,
    eye_in_hand_scenario,
    eye_to_hand_scenario,
    make_observations,
    make_samples,
    project_board,
    scenario_poses,
)
from calibration.uncertainty import deviation
from hardware.transforms import pose_to_matrix

NOISE = {"corner": (0.0, 0.0), "target": (float(np.radians(0.15)), 0.001)}
SETTINGS = SolverSettings(bootstrap_resamples=100, leave_one_out=False)


class Row(NamedTuple):
    """One condition of the table."""

    mode: str
    noise: str
    poses: int
    outliers: int = 0
    narrow: bool = False


class Seed(NamedTuple):
    """One seed of a row: our error and interval (the headline and the model's and the bootstrap's radii
    it is chosen from), every OpenCV method's error, whether we refused."""

    ours: tuple[float, float]
    radius: tuple[float, float]
    opencv: dict[str, tuple[float, float]]
    refused: bool
    model_radius: tuple[float, float] = (np.nan, np.nan)
    bootstrap_radius: tuple[float, float] = (np.nan, np.nan)


def scenario_of(mode: str) -> HandEyeScenario:
    return eye_in_hand_scenario() if mode == "eye_in_hand" else eye_to_hand_scenario()


def observations(row: Row, scenario: HandEyeScenario, seed: int) -> list[BoardObservation]:
    """The row's views for one seed; outlier views see the board 5 deg off about its centre."""
    poses = scenario_poses(scenario, n_poses=row.poses, max_angle_deg=4.0 if row.narrow else None)
    rng = np.random.default_rng(10_000 * row.poses + seed)
    views = make_observations(
        scenario,
        poses,
        corner_noise_px=0.3,
        translation_sigma=1e-4,
        rotation_sigma=float(np.radians(0.01)),
        rng=rng,
        target_sigma=NOISE[row.noise],
    )
    for k in rng.choice(row.poses, size=row.outliers, replace=False):
        axis = rng.normal(size=3)
        twist = np.concatenate([axis / np.linalg.norm(axis) * np.radians(5.0), np.zeros(3)])
        centre = np.eye(4)
        centre[:3, 3] = scenario.board.center
        B = scenario.T_cam_board(poses[k]) @ centre @ exp_se3(twist) @ np.linalg.inv(centre)
        detection = project_board(scenario.board, B, scenario.intrinsics, noise_px=0.3, rng=rng)
        views[k] = BoardObservation(views[k].T_base_flange, detection, views[k].stamp)
    return views


def run_seed(row: Row, seed: int) -> Seed:
    """Our solve (design screen on, then off if it refused) and the raw OpenCV answers on its views."""
    scenario = scenario_of(row.mode)
    views = observations(row, scenario, seed)
    solve = {"mode": scenario.mode, "board": scenario.board, "intrinsics": scenario.intrinsics}
    refused = False
    try:
        result = solve_hand_eye(views, settings=SETTINGS.model_copy(update={"seed": seed}), **solve)  # type: ignore[arg-type]
    except DegenerateMotionError:
        refused = True
        unscreened = SETTINGS.model_copy(update={"seed": seed, "screen_design": False})
        result = solve_hand_eye(views, settings=unscreened, **solve)  # type: ignore[arg-type]
    except CalibrationError:  # any other refusal counts as an infinite error, never silently skipped
        return Seed((np.inf, np.inf), (np.nan, np.nan), {}, refused=False)
    error = deviation(result.X, scenario.X)
    ci = result.confidence
    nan = (np.nan, np.nan)
    radius = (ci.translation_mm, ci.rotation_deg) if ci is not None else nan
    model = (ci.gauss_newton_translation_mm, ci.gauss_newton_rotation_deg) if ci is not None else nan
    boot = (ci.bootstrap_translation_mm, ci.bootstrap_rotation_deg) if ci is not None else nan
    opencv = {}
    for report in result.closed_form:
        if report.position is None or report.quat_xyzw is None:
            opencv[report.method] = (np.inf, np.inf)
            continue
        e = deviation(pose_to_matrix(report.position, report.quat_xyzw), scenario.X)
        opencv[report.method] = (e.translation_mm, e.rotation_deg)
    return Seed((error.translation_mm, error.rotation_deg), radius, opencv, refused, model, boot)


def run_row(args: tuple[Row, range]) -> tuple[Row, list[Seed]]:
    row, seeds = args
    return row, [run_seed(row, seed) for seed in seeds]


def coverage_summary(results: list[tuple[Row, list[Seed]]]) -> list[str]:
    """Pooled coverage (translation / rotation) of the headline, the model's and the bootstrap's radius
    per noise model, over the rows without outliers or narrow motion and over all rows."""
    out = []
    for noise in NOISE:
        for label, keep in (("plain rows", True), ("all rows", False)):
            seeds = [
                s
                for row, row_seeds in results
                if row.noise == noise and (not keep or (row.outliers == 0 and not row.narrow))
                for s in row_seeds
            ]
            if not seeds:
                continue
            error = np.asarray([s.ours for s in seeds])
            cells = []
            for name, field in (
                ("headline", "radius"),
                ("model", "model_radius"),
                ("bootstrap", "bootstrap_radius"),
            ):
                covered = np.mean(error <= np.asarray([getattr(s, field) for s in seeds]), axis=0)
                cells.append(f"{name} {covered[0]:.1%} / {covered[1]:.1%}")
            out.append(f"- {noise} noise, {label} ({len(seeds)} seeds): coverage t / r: " + ", ".join(cells))
    return out


def line(row: Row, seeds: list[Seed]) -> str:
    """One markdown row of the table."""
    ours = np.median([s.ours for s in seeds], axis=0)
    methods = sorted({m for s in seeds for m in s.opencv})
    medians = {m: np.median([s.opencv.get(m, (np.inf, np.inf)) for s in seeds], axis=0) for m in methods}
    best_t = min(methods, key=lambda m: medians[m][0])
    best_r = min(methods, key=lambda m: medians[m][1])
    covered = np.mean([np.asarray(s.ours) <= np.asarray(s.radius) for s in seeds], axis=0)
    ok = "yes" if ours[0] <= medians[best_t][0] and ours[1] <= medians[best_r][1] else "**no**"
    refused = sum(s.refused for s in seeds)
    kind = "narrow (< 4 deg)" if row.narrow else (f"{row.outliers} outlier(s)" if row.outliers else "-")
    return (
        f"| {row.mode} | {row.noise} | {row.poses} | {kind} | {ours[0]:.3f} / {ours[1]:.4f} | "
        f"{medians[best_t][0]:.3f} ({best_t}) | {medians[best_r][1]:.4f} ({best_r}) | {ok} | "
        f"{covered[0]:.0%} / {covered[1]:.0%} | {refused}/{len(seeds)} |"
    )


def rows() -> list[Row]:
    out = []
    for mode in ("eye_in_hand", "eye_to_hand"):
        for noise in NOISE:
            out += [Row(mode, noise, n) for n in (10, 20, 40)]
            out += [Row(mode, noise, 10, outliers=1), Row(mode, noise, 20, outliers=2)]
            out.append(Row(mode, noise, 20, narrow=True))
    return out


def _best_of_3(run: Callable[[], object]) -> float:
    times = []
    for _ in range(3):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return min(times)


def speed() -> str:
    """One 20-view solve with its uncertainty (from rendered images, and from their corners) against all
    seven OpenCV closed forms on the same views."""
    scenario = scenario_of("eye_in_hand")
    poses = scenario_poses(scenario, n_poses=20)
    samples = make_samples(
        scenario,
        poses,
        translation_sigma=1e-4,
        rotation_sigma=float(np.radians(0.01)),
        rng=np.random.default_rng(0),
    )
    settings = SolverSettings(bootstrap_resamples=100, leave_one_out=True)
    solve = {"mode": "eye_in_hand", "board": scenario.board, "intrinsics": scenario.intrinsics}
    images = _best_of_3(lambda: calibrate(samples, settings=settings, **solve))  # type: ignore[arg-type]
    observations = detect_samples(samples, scenario.board)
    corners = _best_of_3(lambda: solve_hand_eye(observations, settings=settings, **solve))  # type: ignore[arg-type]
    P = [np.asarray(s.T_base_flange) for s in samples]
    B = [scenario.T_cam_board(T) for T in P]
    closed = _best_of_3(lambda: closed_form_estimates(P, B))
    return (
        f"One 20-view solve with leave-one-out and 100 bootstrap resamples (best of 3): {images:.2f} s from "
        f"rendered 640 x 480 images (detection included), {corners:.2f} s from their corners; all seven "
        f"OpenCV closed forms on the same views: {closed * 1000:.1f} ms (our corner solve takes "
        f"{corners / closed:.0f}x as long)."
    )


def main() -> None:
    """Print the accuracy table and the speed line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--seed-offset", type=int, default=0, help="first seed (other seeds, same rows)")
    parser.add_argument("--noise", choices=sorted(NOISE), default=None, help="only this noise model's rows")
    parser.add_argument("--speed-only", action="store_true", help="only the timing line")
    args = parser.parse_args()
    if args.speed_only:
        print(speed())
        return
    print(
        f"Median error (translation mm / rotation deg) over {args.seeds} seeds per row; best OpenCV "
        "method per figure; coverage of our reported 95 % radius; designs refused before solving.\n"
    )
    print(
        "| mode | noise | poses | condition | ours mm / deg | best OpenCV mm | best OpenCV deg "
        "| ours <= best | 95 % coverage t / r | refused |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    seeds = range(args.seed_offset, args.seed_offset + args.seeds)
    chosen = [row for row in rows() if args.noise in (None, row.noise)]
    results = []
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for row, row_seeds in pool.map(run_row, [(row, seeds) for row in chosen]):
            print(line(row, row_seeds), flush=True)
            results.append((row, row_seeds))
    print()
    print("\n".join(coverage_summary(results)))
    print()
    print(speed())


if __name__ == "__main__":
    main()
